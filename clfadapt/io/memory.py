"""Memory: what is available, per-sample tables that cost only the rows in use.

- :func:`available_bytes`: MemAvailable, capped by the cgroup limit (a cluster job's share).
- :func:`lazy_zeros`: a zeroed array whose pages are taken only when written. Large ones are
  an anonymous ``MAP_NORESERVE`` mapping, so even a table of 1e10 rows can be set up (it is
  address space, not memory) as long as the run streams it (:func:`release_rows`).
- :func:`release_rows`: hand the pages of rows already streamed back to the kernel
  (``madvise(MADV_DONTNEED)``); they read as zeros afterwards. This keeps a streamed run in
  bounded memory however long it is, without changing how the loops index their tables.
"""

from __future__ import annotations

import contextlib
import ctypes
import mmap
import sys
from pathlib import Path

import numpy as np

__all__ = ["available_bytes", "lazy_zeros", "release_rows", "rss_bytes"]

_PAGE = mmap.PAGESIZE
_MAP_NORESERVE = getattr(mmap, "MAP_NORESERVE", 0x4000 if sys.platform == "linux" else 0)
_MADV_DONTNEED = getattr(mmap, "MADV_DONTNEED", 4)
_LAZY_MIN = 1 << 20  # below 1 MiB plain numpy; above, always a mapping of its own: glibc may
# serve a large calloc from the heap (its mmap threshold grows up to 32 MiB) and zero it all

_libc = None
if sys.platform == "linux":
    with contextlib.suppress(OSError):
        _libc = ctypes.CDLL(None, use_errno=True)
        _libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
        _libc.madvise.restype = ctypes.c_int


def _meminfo(key: str) -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_left() -> int | None:
    """memory.max - memory.current of this process's cgroup (v2), None if unlimited."""
    try:
        rel = Path("/proc/self/cgroup").read_text().strip().split("::", 1)[1]
        base = Path("/sys/fs/cgroup") / rel.lstrip("/")
        limit = (base / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return int(limit) - int((base / "memory.current").read_text().strip())
    except (OSError, ValueError, IndexError):
        return None


def available_bytes() -> int | None:
    """Memory a new allocation can get without swapping or the OOM killer; None if unknown."""
    avail = [v for v in (_meminfo("MemAvailable"), _cgroup_left()) if v is not None]
    return min(avail) if avail else None


def rss_bytes() -> int:
    """Resident set size of this process now."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError):  # pragma: no cover
        pass
    import resource  # pragma: no cover

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # pragma: no cover


def lazy_zeros(shape: tuple[int, ...] | int, dtype: type = np.float64) -> np.ndarray:
    """``np.zeros(shape, dtype)`` whose memory is taken page by page as it is written."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    dt = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
    if nbytes < _LAZY_MIN or not _MAP_NORESERVE:
        return np.zeros(shape, dt)
    try:
        mm = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | _MAP_NORESERVE)
    except OSError:
        return np.zeros(shape, dt)
    return np.frombuffer(mm, dtype=dt).reshape(shape)


def release_rows(arr: np.ndarray, lo: int, hi: int) -> int:
    """Give back the whole pages of rows lo..hi-1 of a C-contiguous ``arr`` (axis 0): they
    read as zeros from now on. Returns the bytes released (0 where madvise is missing)."""
    if _libc is None or hi <= lo or arr.size == 0 or not arr.flags.c_contiguous:
        return 0
    row = arr.strides[0] if arr.ndim else arr.itemsize
    start = arr.ctypes.data + max(0, lo) * row
    end = arr.ctypes.data + min(hi, arr.shape[0]) * row
    a = -(-start // _PAGE) * _PAGE
    b = end // _PAGE * _PAGE
    if b <= a:
        return 0
    if _libc.madvise(a, b - a, _MADV_DONTNEED) != 0:  # pragma: no cover
        return 0
    return b - a


def page_size() -> int:
    return _PAGE

