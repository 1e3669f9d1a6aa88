"""MuJoCo Menagerie-style checks of every model folder (its ``model_dir_test``).

Every folder under ``clfadapt.robots.MODELS_DIR`` that has a ``scene.xml`` is a model and is
picked up automatically: it must hold ``<folder>.xml``, ``scene.xml``, ``README.md``,
``LICENSE`` and ``CHANGELOG.md``; the scene must load, have a ``home`` keyframe and step from
it with zero control without any MuJoCo warning; and its README must not cite files that are
not in the repository.
"""

from __future__ import annotations

import importlib
import re
import tomllib
import xml.etree.ElementTree as ET
from importlib.resources import files
from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.robots import MODELS_DIR

REPO = Path(__file__).resolve().parents[1]
MODEL_DIRS = sorted(p for p in MODELS_DIR.iterdir() if (p / "scene.xml").is_file())
REQUIRED = ("README.md", "LICENSE", "CHANGELOG.md", "scene.xml")
N_STEPS = 100

_EXT = r"(?:md|txt|xml|py|json|toml|png|jpg|svg|rrd|npz|csv|ya?ml|stl|obj|msh)"
_PATH_PATTERNS = (
    # a file name with an extension, with or without folders: scene.xml, models/x/README.md,
    # /abs/path.md, ~/notes.txt
    re.compile(rf"(?<![\w/.~-])(?:~?/)?(?:\.{{1,2}}/)*[\w-][\w.-]*(?:/[\w.-]+)*\.{_EXT}\b"),
    # a folder-like path inside backticks: `models/planar_pm/`, `../shared/`, `a/b/c`
    # (not an identifier pair such as `ee_x/y`)
    re.compile(r"(?<![\w`])`((?:\.{1,2}/[^`\s]*|[^`\s]+/|[^`\s/]+/[^`\s/]+/[^`\s]*))`"),
    # a parent-folder path anywhere, and the scratch folders of the project's sessions
    re.compile(r"(?<![\w.])\.\./[\w./-]*"),
    re.compile(r"(?<![\w.-])[\w./-]*\b(?:seed|shared)/[\w./-]*"),
)
_MODULE_REF = re.compile(r"\bclfadapt(?:\.[A-Za-z_]\w*)+")


def _ids(dirs: list[Path]) -> list[str]:
    return [d.name for d in dirs]


def cited_paths(text: str) -> set[str]:
    """Path-like strings in a README (file names, backticked paths, ``../`` and ``seed/``)."""
    found: set[str] = set()
    for pattern in _PATH_PATTERNS:
        for m in pattern.finditer(text):
            token = (m.group(1) if m.groups() else m.group(0)).rstrip(".,;:)")
            if token and "://" not in token:
                found.add(token)
    return found


def missing_paths(text: str, readme_dir: Path) -> list[str]:
    """The cited paths that exist neither beside the README nor from the repository root
    (nor inside the models folder), or that point outside them."""
    roots = (REPO.resolve(), MODELS_DIR.resolve())
    missing = []
    for token in sorted(cited_paths(text)):
        ok = False
        for base in (readme_dir, REPO, MODELS_DIR):
            p = (base / token).resolve()
            if p.exists() and any(p.is_relative_to(r) for r in roots):
                ok = True
                break
        if not ok:
            missing.append(token)
    return missing


def unresolved_module_refs(text: str) -> list[str]:
    """``clfadapt.<module>[.<name>]`` references that do not import/resolve."""
    bad = []
    for ref in sorted(set(_MODULE_REF.findall(text))):
        parts = ref.split(".")
        obj = None
        for n in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:n]))
            except ImportError:
                continue
            try:
                for attr in parts[n:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                obj = None
            break
        if obj is None:
            bad.append(ref)
    return bad


# ----- the folder list itself ------------------------------------------------------------
def test_model_folders_are_found() -> None:
    assert {"paper_plant", "planar_pm"} <= {d.name for d in MODEL_DIRS}


def test_shipped_models_dir_is_the_package_data() -> None:
    assert (MODELS_DIR / "planar_pm" / "scene.xml").is_file()
    assert (MODELS_DIR / "paper_plant" / "scene.xml").is_file()
    assert Path(str(files("clfadapt.models"))).resolve() == MODELS_DIR.resolve()


def test_path_scanner_catches_outside_citations(tmp_path: Path) -> None:
    text = (
        "Paper: `seed/000_14d5f0e1b8f4509e.txt`; see `shared/paper-notes.md` and\n"
        "../shared/mujoco-notes.md. Fine: `scene.xml`, models/planar_pm/README.md, 0.5 N s/m,\n"
        "rad/m, 1/sqrt(distance), `data.ten_J`, `ee_x/y`, `A`/`B`, `models/planar_pm/`.\n"
        "Missing: `models/nope/`.\n"
    )
    readme_dir = MODELS_DIR / "planar_pm"
    assert missing_paths(text, readme_dir) == [
        "../shared/mujoco-notes.md",
        "models/nope/",
        "seed/000_14d5f0e1b8f4509e.txt",
        "shared/paper-notes.md",
    ]
    # a path that exists but lies outside the repository is rejected too
    outside = tmp_path / "notes.md"
    outside.write_text("x")
    assert missing_paths(f"see `{outside}`", readme_dir) == [str(outside)]
    assert unresolved_module_refs("`clfadapt.robots.ManipulatorView`, `clfadapt.engine.X`") == [
        "clfadapt.engine.X"
    ]


# ----- one model folder ------------------------------------------------------------------
@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_required_files(model_dir: Path) -> None:
    for name in (*REQUIRED, f"{model_dir.name}.xml"):
        f = model_dir / name
        assert f.is_file(), f"{model_dir.name} lacks {name}"
        assert f.stat().st_size > 0, f"{model_dir.name}/{name} is empty"


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_license_matches_the_project(model_dir: Path) -> None:
    text = (model_dir / "LICENSE").read_text()
    assert text.startswith("MIT License")
    assert "clfadapt authors" in text
    pyproject = REPO / "pyproject.toml"
    if pyproject.is_file():
        license_ = tomllib.loads(pyproject.read_text())["project"]["license"]
        assert (license_["text"] if isinstance(license_, dict) else license_) == "MIT"


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_changelog_has_a_dated_entry(model_dir: Path) -> None:
    text = (model_dir / "CHANGELOG.md").read_text()
    assert re.search(r"^## \[?\d{4}-\d{2}-\d{2}\]?", text, re.MULTILINE), text[:200]


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_robot_xml_uses_default_classes(model_dir: Path) -> None:
    root = ET.parse(model_dir / f"{model_dir.name}.xml").getroot()
    assert root.findall(".//default/default[@class]"), "no default classes"


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_scene_loads_and_steps_from_home_without_warnings(model_dir: Path) -> None:
    m = mujoco.MjModel.from_xml_path(str(model_dir / "scene.xml"))
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert key >= 0, f"{model_dir.name}: no 'home' keyframe"
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key)
    d.ctrl[:] = 0.0
    for _ in range(N_STEPS):
        mujoco.mj_step(m, d)
    warned = {
        mujoco.mjtWarning(i).name: int(d.warning[i].number)
        for i in range(len(d.warning))
        if d.warning[i].number != 0
    }
    assert not warned, f"{model_dir.name}: MuJoCo warnings {warned}"
    for name in ("qpos", "qvel", "qacc", "act"):
        assert np.all(np.isfinite(getattr(d, name))), f"{model_dir.name}: {name} not finite"
    assert d.time == pytest.approx(N_STEPS * m.opt.timestep)


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_readme_cites_only_files_in_the_repo(model_dir: Path) -> None:
    text = (model_dir / "README.md").read_text()
    assert missing_paths(text, model_dir) == []


@pytest.mark.parametrize("model_dir", MODEL_DIRS, ids=_ids(MODEL_DIRS))
def test_readme_module_references_resolve(model_dir: Path) -> None:
    text = (model_dir / "README.md").read_text()
    assert unresolved_module_refs(text) == []
