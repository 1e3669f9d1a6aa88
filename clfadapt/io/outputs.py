"""Output files: checked before a run, written atomically, claimed by one writer at a time.

A run's outputs (``.rrd``, npz, json, png, ...) go through three steps:

- **Before the run** (:func:`check_output`, :func:`check_distinct`, :func:`check_space`): the
  path is not a directory and not a device; its folder is (or can be made) a writable
  directory, proved by creating and removing a probe file there; no two outputs share a path;
  the free space covers what the run will write. A bad path raises :class:`OutputError` (a
  :class:`~clfadapt.errors.ConfigurationError`: exit 2, one line) before anything is written.
- **Names and links**: a name must be UTF-8 and short enough that ``PATH.partial`` fits the
  file system (255 bytes a name); a file that exists and is not what the command writes (a
  ``.json`` that is not JSON, an ``.rrd`` that is not a recording, ``--gains notes.txt``) is
  refused unless ``force``. A link named as the output is followed: the file it points to is
  what gets replaced, and the files made beside it (``.lock``, ``.partial``, the temporary
  file) go into the target's folder. Those files themselves are never followed: they are
  opened with ``O_NOFOLLOW`` or made with ``O_EXCL``, and a link or a directory in their place
  is refused.
- **While it runs**, :class:`PathLock` holds an advisory lock (``fcntl.flock`` on
  ``PATH.lock``): a second writer to the same path gets :class:`OutputInUse` ("in use by pid
  N"). The kernel drops the lock when its process dies, however it dies, so a lock file left by
  a killed run is stale and taken over (and removed at release).
- **At the end**, the file appears in one step: the recording is written to ``PATH.partial``
  and renamed onto ``PATH`` (:func:`partial_path`, :func:`commit_partial`); an npz or json
  through :func:`atomic_write` (a temporary file beside the target, fsync, rename). An existing
  file at ``PATH`` is untouched until then, and stays byte-identical when the run fails before
  it starts.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import json
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from clfadapt.errors import ConfigurationError

__all__ = [
    "OutputError",
    "OutputInUse",
    "PathLock",
    "atomic_write",
    "check_cli",
    "check_distinct",
    "check_output",
    "check_space",
    "claim",
    "commit_partial",
    "fmt_bytes",
    "free_bytes",
    "fresh_file",
    "hold",
    "npz_path",
    "partial_path",
    "probe_write",
    "save_figure",
    "show",
    "view_command",
    "write_error",
    "write_text",
]


class OutputError(ConfigurationError):
    """An output path that cannot be written (exit 2, one line)."""


class OutputInUse(OutputError):
    """Another live process writes this output."""


def fmt_bytes(n: float) -> str:
    """``23.7 GB``: decimal units, three significant digits."""
    n = float(n)
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000.0 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def npz_path(path: str | Path) -> Path:
    """Where ``numpy.savez(path)`` really writes: it appends ``.npz`` to any other name."""
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def partial_path(path: str | Path) -> Path:
    """``PATH.partial``: where a recording is written until the run ends."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


def show(path: str | Path) -> str:
    """``path`` as text that can always be printed (bytes that are not UTF-8 as ``\\xff``)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def view_command(path: str | Path) -> str:
    """The shell command that opens recording ``path`` in the Rerun viewer from a fresh shell:
    this interpreter (``sys.executable``, the one that has rerun-sdk) with ``-m rerun``, so it
    works without the virtual environment activated (a bare ``rerun`` is on the PATH only
    then). Quoted for a POSIX shell."""
    import shlex
    import sys

    return shlex.join([sys.executable or "python", "-m", "rerun", show(path)])


AUX_SUFFIXES = (".partial", ".lock")  # the files made beside an output
_MAGIC = {  # what an existing file must start with to be replaced without --force
    "rrd": ((b"RRF",), "a Rerun recording"),
    "npz": ((b"PK\x03\x04", b"PK\x05\x06"), "an npz archive"),
    "png": ((b"\x89PNG",), "a PNG image"),
    "pdf": ((b"%PDF",), "a PDF"),
    "parquet": ((b"PAR1",), "a Parquet table"),
}
_KINDS = {".rrd": "rrd", ".npz": "npz", ".png": "png", ".pdf": "pdf", ".parquet": "parquet",
          ".json": "json"}


def _is_json(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(1 << 20)
    if not head.strip():
        return True
    if len(head) < (1 << 20):
        try:
            json.loads(head)
        except ValueError:
            return False
        return True
    return head.lstrip()[:1] in (b"{", b"[")  # a big file: its start


def _check_kind(p: Path, raw: Path, what: str, kind: str | None) -> None:
    """OutputError if ``p`` exists, is not empty and is not a ``kind`` file."""
    kind = kind or _KINDS.get(p.suffix.lower())
    if kind is None or not p.is_file() or p.stat().st_size == 0:
        return
    try:
        if kind == "json":
            ok, desc = _is_json(p), "JSON"
        else:
            magics, desc = _MAGIC[kind]
            with open(p, "rb") as f:
                head = f.read(8)
            ok = any(head.startswith(m) for m in magics)
    except OSError:
        return  # unreadable: the probe and the write will tell
    if not ok:
        raise OutputError(f"{what} {show(raw)}: exists and is not {desc}, which is what it "
                          "would be replaced with (use --force to replace it)")


def _check_name(p: Path, raw: Path, what: str) -> None:
    """OutputError for a name the file system cannot hold: not UTF-8 (Rerun and the messages
    need text), or too long once ``.partial`` is appended."""
    try:
        str(p).encode("utf-8")
    except UnicodeEncodeError:
        raise OutputError(f"{what} {show(raw)}: the file name is not valid UTF-8") from None
    top = _existing_ancestor(p.parent)
    try:
        name_max = os.pathconf(top, "PC_NAME_MAX")
        path_max = os.pathconf(top, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    longest = max(len(s) for s in AUX_SUFFIXES)
    for part in p.relative_to(top).parts[:-1]:
        if len(os.fsencode(part)) > name_max:
            raise OutputError(f"{what} {show(raw)}: the folder name {show(part)[:40]}... is "
                              f"longer than the {name_max} bytes the file system allows")
    n = len(os.fsencode(p.name))
    if n + longest > name_max:
        raise OutputError(f"{what} {show(raw)[:60]}...: the file name has {n} bytes; with "
                          f"{AUX_SUFFIXES[0]} it must fit in {name_max} (use a shorter name)")
    if len(os.fsencode(p)) + longest >= path_max:
        raise OutputError(f"{what}: the path is longer than the {path_max} bytes the file "
                          "system allows")


def _check_aux(p: Path, raw: Path, what: str) -> None:
    """OutputError if a file made beside ``p`` (``.partial``, ``.lock``) is a link or not a
    regular file: it is never followed."""
    for q in (p.with_name(p.name + s) for s in AUX_SUFFIXES):
        try:
            st = os.lstat(q)
        except OSError:
            continue
        if stat.S_ISLNK(st.st_mode):
            raise OutputError(f"{what} {show(raw)}: {show(q)} is a symbolic link, and the files "
                              "made beside an output are never followed; remove it")
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise OutputError(f"{what} {show(raw)}: {show(q)} is {kind}; remove it")


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def probe_write(folder: str | Path, size: int = 0) -> OSError | None:
    """Create, fill with ``size`` bytes, fsync and remove a probe file in ``folder``; the
    OSError that raised (ENOSPC, EIO, EROFS, EACCES, ...) or None."""
    fd, name = -1, ""
    try:
        fd, name = tempfile.mkstemp(prefix=".clfadapt-probe-", dir=folder)
        block = b"\0" * min(size, 1 << 16)
        left = size
        while left > 0:
            left -= os.write(fd, block[:left])
        if size:
            os.fsync(fd)
        return None
    except OSError as exc:
        return exc
    finally:
        if fd >= 0:
            os.close(fd)
        if name:
            with contextlib.suppress(OSError):
                os.unlink(name)


def check_output(path: str | Path, what: str, suffix: str | None = None, *,
                 kind: str | None = None, force: bool = False) -> Path:
    """The absolute path of an output after checking it can be written; OutputError if not.

    ``what`` names the output in the message (e.g. ``--npz``); with ``suffix`` the name must
    end in it. A symlink is followed (the file it points to is what gets replaced); the
    ``.partial`` and ``.lock`` beside that file must not be links or directories. The name
    must be UTF-8 and fit the file system with ``.partial`` appended. An existing file that
    is not a ``kind`` file (default: from the suffix, e.g. ``.json``, ``.rrd``, ``.png``) is
    refused unless ``force``.
    """
    raw = Path(path)
    if str(path) == "" or raw.name in ("", ".", ".."):
        raise OutputError(f"{what} {show(path)!r}: not a file name")
    try:
        p = Path(os.path.realpath(raw))
    except (OSError, ValueError) as exc:  # a loop of links, a NUL byte
        raise OutputError(f"{what} {show(raw)}: {getattr(exc, 'strerror', None) or exc}"
                          ) from None
    _check_name(p, raw, what)
    if suffix is not None and p.suffix != suffix:
        raise OutputError(f"{what} {show(raw)}: the file name must end in {suffix}")
    if p.is_dir():
        raise OutputError(f"{what} {show(raw)}: is a directory")
    if os.path.lexists(p) and not p.is_file():
        raise OutputError(f"{what} {show(raw)}: exists and is not a regular file")
    top = _existing_ancestor(p.parent)
    if not top.is_dir():
        raise OutputError(f"{what} {show(raw)}: {show(top)} is not a directory")
    _check_aux(p, raw, what)
    if not force:
        _check_kind(p, raw, what, kind)
    if top == p.parent:
        err = probe_write(top)
    else:  # the folders will be made: try making one
        err = None
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".clfadapt-probe-", dir=top))
        except OSError as exc:
            err = exc
    if err is not None:
        raise OutputError(f"{what} {show(raw)}: cannot write in {show(top)}: "
                          f"{err.strerror or err}")
    return p


def check_distinct(outputs: Mapping[str, Path | None] | Iterable[tuple[str, Path | None]]
                   ) -> None:
    """OutputError if two outputs (``{label: path}`` or (label, path) pairs) are one file,
    counting the ``.partial`` and ``.lock`` files beside them."""
    seen: dict[Path, str] = {}
    pairs = outputs.items() if isinstance(outputs, Mapping) else outputs
    for label, path in pairs:
        if path is None:
            continue
        p = Path(os.path.realpath(path))
        for q, tag in ((p, ""), (partial_path(p), " (its .partial)"),
                       (_lock_path(p), " (its .lock)")):
            if q in seen:
                other = seen[q]
                raise OutputError(f"{label} and {other} are the same file: {show(path)}"
                                  if not tag else
                                  f"{label} {show(path)} collides with {other}{tag}")
        seen[p] = label
        seen[partial_path(p)] = label
        seen[_lock_path(p)] = label


_HELD = contextlib.ExitStack()  # the locks check_cli takes, for the life of the command
atexit.register(_HELD.close)


def check_cli(prog: str, outputs: Iterable[tuple[str, Path | None]], *, force: bool = False,
              lock: bool = True, kinds: Mapping[str, str] | None = None) -> bool:
    """For a script: check every output (label, path; None skipped) and that they are
    distinct, then (``lock``) lock them for the rest of the command (:func:`hold`); on the
    first problem print ``prog: error: ...`` (one line) and return False. ``kinds``: the file
    kind of a label whose suffix does not say it (e.g. ``{"--gains": "json"}``)."""
    pairs = list(outputs)
    kinds = kinds or {}
    try:
        for label, path in pairs:
            if path is not None:
                check_output(path, label, kind=kinds.get(label), force=force)
        check_distinct(pairs)
        if lock:
            hold(p for _, p in pairs)
    except OutputError as exc:
        import sys

        print(f"{prog}: error: {exc}", file=sys.stderr)
        return False
    return True


_HELD_PATHS: set[Path] = set()


def hold(paths: Iterable[Path | None]) -> None:
    """Lock every path (None skipped) until the process exits; OutputInUse when another
    process holds one (a path this process holds already is skipped)."""
    for p in paths:
        if p is None:
            continue
        key = Path(os.path.realpath(p))
        if key not in _HELD_PATHS:
            _HELD.enter_context(PathLock(key))
            _HELD_PATHS.add(key)


def write_text(path: str | Path, text: str) -> None:
    """``Path.write_text``, atomically (:func:`atomic_write`)."""
    with atomic_write(path, "w") as f:
        f.write(text)


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> None:
    """``fig.savefig(path)``, atomically (the format from the suffix; png by default)."""
    path = Path(path)
    with atomic_write(path) as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or "png", **kwargs)


def free_bytes(path: str | Path) -> int:
    """Bytes an unprivileged writer may still use on the filesystem of ``path`` (or of its
    nearest existing folder)."""
    st = os.statvfs(_existing_ancestor(Path(path)))
    return int(st.f_bavail) * int(st.f_frsize)


def check_space(needs: Iterable[tuple[str, Path, float]]) -> None:
    """OutputError if the outputs (label, path, bytes) of one filesystem need more than it has
    free. A file that is replaced frees its space only at the end, so it counts as used."""
    per_fs: dict[int, tuple[list[str], float, Path]] = {}
    for label, path, size in needs:
        top = _existing_ancestor(Path(path).parent)
        dev = os.stat(top).st_dev
        labels, total, _ = per_fs.get(dev, ([], 0.0, top))
        per_fs[dev] = ([*labels, label], total + float(size), top)
    for labels, total, top in per_fs.values():
        free = free_bytes(top)
        if total > free:
            raise OutputError(
                f"{' and '.join(labels)} need{'s' if len(labels) == 1 else ''} about "
                f"{fmt_bytes(total)} on {top}, which has "
                f"{fmt_bytes(free)} free; shorten --duration, use --log-every N, or write "
                "elsewhere"
            )


def write_error(path: str | Path, cause: BaseException | str | None = None) -> OSError:
    """The OSError behind a failed write to ``path``: a probe write beside it finds ENOSPC,
    EDQUOT, EIO, EROFS...; if the probe succeeds, an EIO that quotes ``cause``."""
    path = Path(path)
    folder = _existing_ancestor(path.parent)
    with contextlib.suppress(OSError):
        if free_bytes(folder) < (1 << 16):
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    err = probe_write(folder, 1 << 16)
    if err is not None:
        return OSError(err.errno or errno.EIO, err.strerror or str(err), str(path))
    why = f" ({cause})" if cause else ""
    return OSError(errno.EIO, f"{os.strerror(errno.EIO)}{why}", str(path))


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on a clean exit it is fsynced and renamed onto
    ``path`` (an existing file is replaced in one step), on an exception it is removed."""
    path = Path(path)
    if os.path.islink(path):  # the user named a link: its target is what gets replaced
        path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    # a short name of its own (O_EXCL: never a link): a long output name still fits
    fd, tmp = tempfile.mkstemp(prefix=".clfadapt-", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fresh_file(path: str | Path) -> Path:
    """Make ``path`` an empty regular file of this process, never through a link: a stale
    regular file is removed, then the file is created with ``O_EXCL | O_NOFOLLOW``. A link,
    a directory or another file in its place is an OutputError."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    if st is not None:
        if not stat.S_ISREG(st.st_mode):
            kind = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "not a regular file"
            raise OutputError(f"{show(path)} is {kind}, and it is never followed; remove it")
        os.unlink(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o666)
    except FileExistsError:
        raise OutputError(f"{show(path)} was made by another process meanwhile") from None
    os.close(fd)
    return path


def commit_partial(partial: str | Path, path: str | Path) -> None:
    """Rename a finished (or stopped) recording onto its target; no-op if it is missing."""
    if os.path.lexists(partial):
        os.replace(partial, path)


class PathLock:
    """An advisory, exclusive lock on an output ``path`` (``fcntl.flock`` on ``PATH.lock``).

    :meth:`acquire` raises :class:`OutputInUse` with the holder's pid when a live process holds
    it. A lock file whose process died holds no lock (the kernel drops it) and is taken over;
    :meth:`release` removes the file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.lock_path = _lock_path(self.path)
        self._fd: int | None = None

    def acquire(self) -> PathLock:
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            try:  # never through a link (a link to README.md would be truncated to a pid)
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC
                             | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
            except OSError as exc:
                why = {errno.ELOOP: "is a symbolic link, which is never followed",
                       errno.EISDIR: "is a directory"}.get(exc.errno or 0, exc.strerror)
                raise OutputError(f"{show(self.path)}: cannot lock {show(self.lock_path)}: "
                                  f"{why}; remove it") from None
            if not stat.S_ISREG(os.fstat(fd).st_mode):  # a fifo or a device
                os.close(fd)
                raise OutputError(f"{show(self.path)}: {show(self.lock_path)} is not a regular "
                                  "file; remove it")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip()
                os.close(fd)
                who = f"pid {holder}" if holder.isdigit() else "another process"
                raise OutputInUse(f"{show(self.path)} is in use by {who} (lock "
                                  f"{show(self.lock_path)})") from None
            except OSError as exc:
                os.close(fd)
                raise OutputError(f"{show(self.path)}: cannot lock {show(self.lock_path)}: "
                                  f"{exc.strerror}") from None
            try:  # the file may have been removed by its last holder after we opened it
                same = os.path.samestat(os.fstat(fd), os.lstat(self.lock_path))
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self._fd = fd
                return self
            os.close(fd)
        raise OutputError(f"{self.path}: could not take {self.lock_path}")  # pragma: no cover

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.lock_path)  # while held: nobody else has it
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> PathLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim(paths: Iterable[Path | None], stack: contextlib.ExitStack) -> None:
    """Lock every path (None skipped) for the life of ``stack``; OutputInUse on the first that
    another process holds (the ones already taken are released by the stack)."""
    for p in paths:
        if p is not None:
            stack.enter_context(PathLock(p))
