"""A griffe extension for the API pages (mkdocs.yml, ``extensions:``): the docstrings' Sphinx
roles (``:class:`~clfadapt.x.Y```, ``:func:`build```, ``:mod:`...```) become links.

mkdocstrings does not read Sphinx roles: the pages showed 506 of them as raw text. Each role is
rewritten, before the page is rendered, as a mkdocstrings cross-reference ``[Y][clfadapt.x.Y]``
where its target is an object the API pages show (public, documented, in the package), found
as written, then relative to the docstring's class and module; any other (a private helper,
numpy's, a name the package does not have) as code, ``Y``. The docstrings in the source are
not changed.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|data|attr|exc|obj|const):`([^`]+)`")


def _split(body: str) -> tuple[str, str]:
    """(display, target) of a role's body: ``~a.b.C`` shows ``C``, ``title <a.b>`` its title."""
    m = re.fullmatch(r"(.*?)\s*<([^>]+)>", body)
    if m:
        return m.group(1), m.group(2)
    target = body.lstrip("~").rstrip("()") if body.startswith("~") else body.rstrip("()")
    display = body.lstrip("~").split(".")[-1] if body.startswith("~") else body.lstrip("~")
    return display, target


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring's Sphinx roles of the package once it is loaded."""

    def on_package(self, *, pkg: Any, **kwargs: Any) -> None:  # griffe >= 1
        self._rewrite(pkg, pkg)

    on_package_loaded = on_package  # griffe < 1

    def _lookup(self, pkg: Any, path: str) -> Any:
        if path != pkg.path and not path.startswith(pkg.path + "."):
            return None
        obj = pkg
        try:
            for part in path.split(".")[1:]:
                obj = obj.members[part]
            while isinstance(obj, griffe.Alias):
                obj = obj.final_target
        except Exception:
            return None
        return obj

    def _shown(self, obj: Any) -> bool:
        """Is ``obj`` on an API page: every part of its path public, documented, in a module
        (a module always has its section)."""
        if any(p.startswith("_") for p in obj.path.split(".")[1:]):
            return False
        if obj.is_module:
            return True
        # a package's page shows its docstring only ("members: false"), not what its
        # __init__ defines
        parent = obj.parent
        while parent is not None and not parent.is_module:
            parent = parent.parent
        return bool(obj.docstring) and not (parent is None or parent.is_init_module)

    def _resolve(self, pkg: Any, here: Any, target: str) -> str | None:
        scopes = []
        node = here
        while node is not None:
            scopes.append(node.path)
            node = node.parent
        for cand in [target, *(f"{s}.{target}" for s in scopes)]:
            obj = self._lookup(pkg, cand)
            if obj is not None and self._shown(obj):
                return obj.path
        return None

    def _rewrite(self, pkg: Any, obj: Any) -> None:
        if obj.docstring is not None:
            scope = obj if (obj.is_class or obj.is_module) else obj.parent

            def link(m: re.Match[str]) -> str:
                display, target = _split(m.group(2))
                where = self._resolve(pkg, scope, target)
                return f"`{display}`" if where is None else f"[`{display}`][{where}]"

            obj.docstring.value = _ROLE.sub(link, obj.docstring.value)
        for member in obj.members.values():
            if not isinstance(member, griffe.Alias):
                self._rewrite(pkg, member)
