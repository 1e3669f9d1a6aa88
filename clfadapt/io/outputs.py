"""Output files: checked before a run, written atomically, claimed by one writer at a time.

A run's outputs (``.rrd``, npz, json, png, ...) go through three steps:

- **Before the run** (:func:`check_output`, :func:`check_distinct`, :func:`check_space`): the
  path is not a directory and not a device; its folder is (or can be made) a writable
  directory, proved by creating and removing a probe file there; no two outputs share a path;
  the free space covers what the run will write. A bad path raises :class:`OutputError` (a
  :class:`~clfadapt.errors.ConfigurationError`: exit 2, one line) before anything is written.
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

import contextlib
import errno
import fcntl
import os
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
    "npz_path",
    "partial_path",
    "probe_write",
    "save_figure",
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


def check_output(path: str | Path, what: str, suffix: str | None = None) -> Path:
    """The absolute path of an output after checking it can be written; OutputError if not.

    ``what`` names the output in the message (e.g. ``--npz``); with ``suffix`` the name must
    end in it. A symlink is followed (the file it points to is what gets replaced).
    """
    raw = Path(path)
    if str(path) == "" or raw.name in ("", ".", ".."):
        raise OutputError(f"{what} {str(path)!r}: not a file name")
    p = Path(os.path.realpath(raw))
    if suffix is not None and p.suffix != suffix:
        raise OutputError(f"{what} {raw}: the file name must end in {suffix}")
    if p.is_dir():
        raise OutputError(f"{what} {raw}: is a directory")
    if os.path.lexists(p) and not p.is_file():
        raise OutputError(f"{what} {raw}: exists and is not a regular file")
    top = _existing_ancestor(p.parent)
    if not top.is_dir():
        raise OutputError(f"{what} {raw}: {top} is not a directory")
    if top == p.parent:
        err = probe_write(top)
    else:  # the folders will be made: try making one
        err = None
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".clfadapt-probe-", dir=top))
        except OSError as exc:
            err = exc
    if err is not None:
        raise OutputError(f"{what} {raw}: cannot write in {top}: {err.strerror or err}")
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
                raise OutputError(f"{label} and {other} are the same file: {path}"
                                  if not tag else f"{label} {path} collides with {other}{tag}")
        seen[p] = label
        seen[partial_path(p)] = label
        seen[_lock_path(p)] = label


def check_cli(prog: str, outputs: Iterable[tuple[str, Path | None]]) -> bool:
    """For a script: check every output (label, path; None skipped) and that they are
    distinct; on the first problem print ``prog: error: ...`` (one line) and return False."""
    pairs = list(outputs)
    try:
        for label, path in pairs:
            if path is not None:
                check_output(path, label)
        check_distinct(pairs)
    except OutputError as exc:
        import sys

        print(f"{prog}: error: {exc}", file=sys.stderr)
        return False
    return True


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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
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
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip()
                os.close(fd)
                who = f"pid {holder}" if holder.isdigit() else "another process"
                raise OutputInUse(f"{self.path} is in use by {who} (lock {self.lock_path})"
                                  ) from None
            except OSError as exc:
                os.close(fd)
                raise OutputError(f"{self.path}: cannot lock {self.lock_path}: {exc.strerror}"
                                  ) from None
            try:  # the file may have been removed by its last holder after we opened it
                same = os.path.samestat(os.fstat(fd), os.stat(self.lock_path))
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
