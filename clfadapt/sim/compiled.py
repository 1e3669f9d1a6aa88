"""The engine loop's step, compiled: one loop in machine code that calls MuJoCo's ``mj_step1``
and ``mj_step2`` through their C addresses and does everything between them itself.

It is :func:`clfadapt.sim.engine_loop._steps` for the runs it supports (:func:`unsupported`
says which), step for step and in the same order::

    mj_step1 -> the manipulator's task-space state (ManipulatorView._update's arithmetic)
    -> cond(J) and divergence checks -> [the sensor: noise, encoders] -> [the estimator:
    the fast filter, the controller's] -> [the controller's model: its mj_step1, its state]
    -> [tracking: X = x - x_d] -> the law (clfadapt.taskspace.law_compiled; xdot_d, xddot_d
    when tracking; d^, M d^ from the estimator) -> W -> [the detector's probe: + p n,
    clfadapt.taskspace.preload_compiled] -> [the estimator's prediction]
    -> [the actuator stage] -> the geometry probe's rows -> one row of the Buffers table
    -> [chunk: back to Python] -> non-finite tau check -> [the payload's pick-up: back to
    Python] -> the hidden force (C, delta(t), NaN fault) -> ctrl, qfrc_applied -> mj_step2
    -> MuJoCo's warning counters -> Chat += dt Chat'

It returns to Python at every chunk boundary of the table (where the Python loop commits:
the probe's loop-closure check, the sink, the signals; a reference's rows for the next chunk,
evaluated by its own ``full(t)`` as in the Python loop) and at every stop; the stop's message
is then worded by the same Python code as in the Python loop (a singular configuration is
raised by ``view.state()`` itself on the same engine state), so the statuses, the times and
the messages are the Python loop's. Why this mechanism and what it measures:
``docs/compiled.md``.

Building and loading. numba compiles the loop (:mod:`clfadapt.sim.compiled_kernel`, several
seconds) into object code, which is kept in the user's cache folder (:func:`cache_dir`),
keyed by the sources, the versions and the CPU. A run loads it with llvmlite alone (tens of
milliseconds; numba is not imported) and calls it through ctypes. Where there is no built
kernel yet, a run takes the Python step and starts the build in a background process
(:func:`warm_up_in_background`), so the first run is not slower than the Python loop; the
next runs are compiled. ``compiled="wait"`` builds it in the calling process instead.
Where numba or llvmlite cannot be imported, the engine loop runs the Python step and says
why in ``meta["loop"]``.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import platform
import stat
import subprocess
import sys
import sysconfig
import time
from itertools import chain
from typing import Any, NamedTuple

import numpy as np

from clfadapt.sim.compiled_abi import (
    COMMIT,
    DECLARE,
    DIVERGED,
    DONE,
    ENGINE_BAD,
    EV_CAP,
    FLUSH,
    FP,
    GROW,
    IP,
    KF_FAST,
    KF_MAIN,
    KF_N,
    KF_W,
    KP,
    LAW_FAIL,
    MODEL_FAIL,
    PAYLOAD,
    PP,
    SENSE_FAIL,
    STATE_FAIL,
    TAU_BAD,
    TOLD,
)

__all__ = ["ControllerW", "KernelSpec", "NoW", "Prepared", "available", "build", "cache_dir",
           "prepare", "ready",
           "run_steps", "unsupported", "warm_up", "warm_up_in_background"]

KERNEL_SOURCES = ("compiled_abi.py", "compiled_kernel.py", "../taskspace/law_compiled.py",
                  "../taskspace/detect_compiled.py", "governor_compiled.py",
                  "hidden_compiled.py", "../taskspace/peers_compiled.py",
                  "../taskspace/preload_compiled.py")
_LOADED: list[Any] = []  # [the ctypes function, the llvmlite engine that holds its code]


class KernelSpec(NamedTuple):
    """Another compiled kernel kept by the same cache machinery (the arm's,
    :mod:`clfadapt.sim.arm_compiled`): its files ``PREFIX-KEY.o`` / ``.json``, its build lock
    and log in :func:`cache_dir`, the sources its key hashes (relative to this folder), the
    module whose ``build()`` compiles it, the ``module:function`` of its warm-up, and its own
    loaded/damage lists. ``spec=None`` in the functions below is the manipulator's kernel."""

    prefix: str
    sources: tuple[str, ...]
    builder: str
    lock: str
    log: str
    warm: str
    loaded: list[Any]
    damage: list[str]


def _sources(spec: KernelSpec | None) -> tuple[str, ...]:
    return KERNEL_SOURCES if spec is None else spec.sources


def _loaded(spec: KernelSpec | None) -> list[Any]:
    return _LOADED if spec is None else spec.loaded


def _damage(spec: KernelSpec | None) -> list[str]:
    return _DAMAGE if spec is None else spec.damage


def _sp(spec: KernelSpec | None) -> tuple[KernelSpec, ...]:
    """The extra argument of a call that may be patched in the tests (none for spec=None)."""
    return () if spec is None else (spec,)


def cache_dir() -> str:
    """Where built kernels are kept: ``$CLFADAPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/clfadapt``,
    else ``~/.cache/clfadapt`` (a read-only package folder needs nothing written next to it)."""
    env = os.environ.get("CLFADAPT_CACHE_DIR")
    if env:
        return env
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "clfadapt")


CACHE_FORMAT = 3  # of kernel-KEY.json: 2 records the object's size and sha256 digest; 3 keys
# the sources by the digests their modules took at import (:func:`_source_sha256`)


def _module_of(rel: str) -> str:
    """The module name of a kernel source given relative to this folder."""
    here = os.path.dirname(os.path.abspath(__file__))
    pkg = os.path.dirname(here)  # clfadapt/
    path = os.path.relpath(os.path.normpath(os.path.join(here, rel)), pkg)
    return "clfadapt." + path[:-3].replace(os.sep, ".")


def _source_sha256(rel: str) -> str:
    """A kernel source's digest as this process holds it: the one its module took of its own
    file at import (``SOURCE_SHA256``) where the module is imported, else the file's now (a
    build imports it first, so the two agree; see :func:`build`)."""
    from clfadapt.sim.compiled_abi import source_digest

    mod = sys.modules.get(_module_of(rel))
    held = getattr(mod, "SOURCE_SHA256", None)
    if isinstance(held, str):
        return held
    here = os.path.dirname(os.path.abspath(__file__))
    return source_digest(os.path.normpath(os.path.join(here, rel)))


def _fingerprint(spec: KernelSpec | None = None) -> dict[str, str]:
    """What a built kernel is bound to: its sources' digest (as imported), llvmlite's and
    numba's versions,
    the CPU and its features, the target triple and platform, the Python version and ABI (the
    key hashes it; the .json repeats it, and a load compares each)."""
    import hashlib
    from importlib import metadata

    import llvmlite.binding as llvm

    h = hashlib.sha256()
    for rel in _sources(spec):
        h.update(_source_sha256(rel).encode())
    fp = {"sources": h.hexdigest()}
    for dist in ("numba", "llvmlite"):
        try:
            fp[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            fp[dist] = "?"
    fp["cpu"] = llvm.get_host_cpu_name()
    fp["features"] = llvm.get_host_cpu_features().flatten()
    fp["triple"] = llvm.get_process_triple()
    fp["platform"] = f"{sys.platform} {platform.machine()} {sys.byteorder}"
    fp["python"] = sys.version
    fp["abi"] = f"{sys.implementation.cache_tag} {sysconfig.get_config_var('SOABI')}"
    return fp


def _key(fp: dict[str, str] | None = None, spec: KernelSpec | None = None) -> str:
    """The cache key: a digest of :func:`_fingerprint` and the cache's format."""
    import hashlib
    import json

    text = json.dumps({"format": CACHE_FORMAT, **(fp or _fingerprint(spec))}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _paths(key: str | None = None, spec: KernelSpec | None = None) -> tuple[str, str]:
    key = key or _key(None, spec)
    d = cache_dir()
    pre = "kernel" if spec is None else spec.prefix
    return os.path.join(d, f"{pre}-{key}.o"), os.path.join(d, f"{pre}-{key}.json")


# symbols the kernel's object code may use: libm's, and those of numba's cfunc wrapper on
# its exception path, the CPython API's (resolved) and numba's own (stubbed: no-ops). The
# path is dead: the kernel raises nothing (no raise, numpy's error model: IEEE division, no
# bounds checks, no allocation), so its status is always OK.
_LIBM = ("sin", "cos", "tanh", "fma", "sqrt", "pow", "acos")  # acos: arm_kernel._cond3
_STUBS = ("numba_gil_ensure", "numba_gil_release", "numba_do_raise", "numba_unpickle",
          "numba_runtime_build_excinfo_struct", "NRT_Free")
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_READ = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | _O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
           | getattr(os, "O_BINARY", 0))
_O_WRITE = (os.O_WRONLY | os.O_CREAT | os.O_TRUNC | _O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
            | getattr(os, "O_BINARY", 0))
_MAX_META = 1 << 20  # bytes: a kernel's .json is under 1 kB
_MAX_OBJ = 64 << 20  # bytes: its object code is about 22 kB


def _fsync_dir(folder: str) -> None:
    """Make the renames in ``folder`` durable (where directories can be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - Windows opens no directory
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - a file system without directory fsync
        pass
    finally:
        os.close(fd)


def _write_durably(path: str, data: bytes) -> str:
    """``data`` into ``path.PID.tmp``, fsynced; returns that name (renamed by the caller)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    fd = os.open(tmp, _O_WRITE, 0o644)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    return tmp


def build(write: bool = True, spec: KernelSpec | None = None) -> tuple[bytes, str, list[str]]:
    """Compile the kernel with numba (seconds) and keep it in :func:`cache_dir`: the object
    code and a .json with its symbols, its size and sha256 digest and what it was built for,
    each written to a temporary file, fsynced, renamed (the .json last) and the folder fsynced."""
    import hashlib
    import importlib
    import json

    builder = importlib.import_module("clfadapt.sim.compiled_kernel" if spec is None
                                      else spec.builder)
    for rel in _sources(spec):  # every source in memory: the key is then of the code compiled
        importlib.import_module(_module_of(rel))
    obj, name, declared = builder.build()
    bad = [s for s in declared
           if s not in _LIBM and s not in _STUBS and not s.startswith(("Py", "_Py"))]
    if bad:
        raise LookupError(f"the kernel needs symbols a loaded kernel lacks: {bad}")
    if write:
        fp = _fingerprint(spec)
        key = _key(fp, spec)
        obj_path, meta_path = _paths(key, spec)
        folder = os.path.dirname(obj_path)
        os.makedirs(folder, exist_ok=True)
        meta = {"format": CACHE_FORMAT, "key": key, **fp, "name": name, "declared": declared,
                "size": len(obj), "sha256": hashlib.sha256(obj).hexdigest()}
        tmps: list[str] = []
        try:
            tmps.append(_write_durably(obj_path, obj))
            tmps.append(_write_durably(meta_path, json.dumps(meta).encode()))
            os.replace(tmps[0], obj_path)  # atomic: a reader sees all or nothing, and the
            os.replace(tmps[1], meta_path)  # .json that vouches for it only after the .o
            tmps.clear()
            _fsync_dir(folder)
        finally:
            for tmp in tmps:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
    return obj, name, declared


class _Damaged(Exception):
    """A cached kernel that fails a check (the message says which)."""


def _kind(mode: int) -> str:
    """What a file that is not a regular one is, in words."""
    for test, words in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
                        (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                        (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device")):
        if test(mode):
            return words
    return "a special file"  # pragma: no cover


def _read_untrusted(path: str, limit: int, what: str) -> bytes | None:
    """The bytes of ``path``, None where it does not exist; _Damaged unless it is a regular
    file (not followed where it is a link, not blocked on where it is a FIFO) of at most
    ``limit`` bytes."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):  # none there (nor a folder for it)
        return None
    except OSError as exc:
        raise _Damaged(f"{what} cannot be inspected: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _Damaged(f"{what} is {_kind(st.st_mode)}, not a regular file")
    try:
        fd = os.open(path, _O_READ)
    except FileNotFoundError:
        return None
    except OSError as exc:  # ELOOP: a link put in its place since the lstat
        raise _Damaged(f"{what} cannot be opened: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise _Damaged(f"{what} is {_kind(st.st_mode)}, not a regular file")
        if st.st_size > limit:
            raise _Damaged(f"{what} is {st.st_size} bytes, more than {limit}")
        chunks, left = [], limit + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise _Damaged(f"{what} cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise _Damaged(f"{what} is more than {limit} bytes")
    return data


def _checked_meta(raw: bytes, fp: dict[str, str], key: str) -> dict[str, Any]:
    """The kernel's .json, parsed and checked field by field, else _Damaged."""
    import json

    try:
        meta = json.loads(raw)
    except (ValueError, RecursionError):
        raise _Damaged("its .json is not valid JSON") from None
    if not isinstance(meta, dict):
        raise _Damaged(f"its .json is a {type(meta).__name__}, not an object")
    fields: dict[str, type] = {"format": int, "key": str, **{k: str for k in fp},
                               "name": str, "declared": list, "size": int, "sha256": str}
    for field, kind in fields.items():
        value = meta.get(field)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise _Damaged(f"its .json has no valid {field!r}")
    if not all(isinstance(s, str) and (s in _LIBM or s in _STUBS or s.startswith(("Py", "_Py")))
               for s in meta["declared"]):  # a symbol that build() would refuse
        raise _Damaged("its .json has no valid 'declared'")
    if meta["format"] != CACHE_FORMAT:
        raise _Damaged(f"its .json is of format {meta['format']}, not {CACHE_FORMAT}")
    for field, want in (("key", key), *fp.items()):
        if meta[field] != want:
            raise _Damaged(f"its .json was written for another {field}")
    return meta


def _verified(spec: KernelSpec | None = None) -> tuple[dict[str, Any], bytes] | None:
    """The cached kernel's checked .json and object code; None where none is built; else
    _Damaged, with the files it names in ``args[1]``."""
    import hashlib

    fp = _fingerprint(spec)
    key = _key(fp, spec)
    obj_path, meta_path = _paths(key, spec)
    try:
        raw = _read_untrusted(meta_path, _MAX_META, "its .json")
        if raw is None:  # not built (or a build between its two renames): built anew
            return None
        meta = _checked_meta(raw, fp, key)
        obj = _read_untrusted(obj_path, _MAX_OBJ, "the kernel")
        if obj is None:
            raise _Damaged("the kernel is missing")
        if len(obj) != meta["size"]:
            raise _Damaged(f"size mismatch: {len(obj)} bytes, {meta['size']} written")
        if hashlib.sha256(obj).hexdigest() != meta["sha256"]:
            raise _Damaged("digest mismatch")
    except _Damaged as exc:
        raise _Damaged(str(exc), (obj_path, meta_path)) from None
    return meta, obj


def _discard(paths: tuple[str, ...]) -> str | None:
    """Remove the damaged cache files (a link, not what it names; an empty directory); None
    when none is left, else why not."""
    for path in paths:
        try:
            try:
                os.unlink(path)
            except IsADirectoryError:
                os.rmdir(path)
            except PermissionError:  # what unlink says of a directory on macOS
                if not (os.path.isdir(path) and not os.path.islink(path)):
                    raise
                os.rmdir(path)
        except FileNotFoundError:
            pass
        except OSError as exc:
            return f"{path} cannot be removed ({exc.strerror or exc})"
    return None


def _link(meta: dict[str, Any], obj: bytes) -> tuple[int, Any]:
    """(the kernel's address, the llvmlite engine that holds its code) for a checked
    :func:`_verified` kernel; _Damaged where it does not link here."""
    import llvmlite.binding as llvm

    for sym in meta["declared"]:  # every symbol resolves here, or the kernel is not loaded
        if sym in _STUBS:
            continue
        lib = ctypes.pythonapi if sym.startswith(("Py", "_Py")) else ctypes.CDLL(None)
        try:
            llvm.add_symbol(sym, ctypes.cast(getattr(lib, sym), ctypes.c_void_p).value)
        except AttributeError:  # pragma: no cover - libm and the CPython API have them all
            raise _Damaged(f"its symbol {sym} does not resolve here") from None
    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    tm = llvm.Target.from_default_triple().create_target_machine()
    # opaque pointers from LLVM 15 on (typed ones are gone from 17), typed ones before (the
    # llvmlite 0.43 of numba 0.60 is LLVM 14, which warns on "ptr" on stderr)
    ptr = "ptr" if int(llvm.llvm_version_info[0]) >= 15 else "i8*"
    stubs = "".join(f"define void @{s}({ptr} %p) {{\n  ret void\n}}\n" for s in _STUBS)
    try:
        engine = llvm.create_mcjit_compiler(llvm.parse_assembly(stubs), tm)
        engine.add_object_file(llvm.ObjectFileRef.from_data(obj))
        engine.finalize_object()
        addr = engine.get_function_address(meta["name"])
    except RuntimeError as exc:  # pragma: no cover - the digest vouches for the object
        raise _Damaged(f"it does not link ({exc})") from None
    if not addr:
        raise _Damaged(f"its object code has no function {meta['name']!r}")
    return addr, engine


_DAMAGE: list[str] = []  # [why the cached kernel was refused, why it stays] after _load()


def _load(spec: KernelSpec | None = None) -> Any:
    """The built kernel as a ctypes function, from the cache; None where none is built, or
    where the cached one fails a check (:func:`_verified`; it is then removed and ``_DAMAGE``
    says why)."""
    loaded, damage = _loaded(spec), _damage(spec)
    if loaded:
        return loaded[0]
    damage.clear()
    try:
        try:
            found = _verified(spec)
        except _Damaged:  # a build may have renamed its .o, not yet its .json: once more
            time.sleep(0.05)
            found = _verified(spec)
        if found is None:
            return None
        addr, engine = _link(*found)
    except _Damaged as exc:
        paths = exc.args[1] if len(exc.args) > 1 else _paths(None, spec)
        damage[:] = [exc.args[0], _discard(paths) or ""]
        return None
    # PYFUNCTYPE keeps the GIL: MuJoCo's warning callback is a Python function
    fn = ctypes.PYFUNCTYPE(ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64)(addr)
    loaded[:] = [fn, engine]
    return fn


def available() -> str | None:
    """None when the compiled step can run here (built or not), else why not."""
    try:
        import llvmlite.binding  # noqa: F401
    except ImportError as exc:  # pragma: no cover - llvmlite has wheels where numba has
        return f"llvmlite cannot be imported ({exc})"
    try:
        _engine()
    except (OSError, LookupError) as exc:
        return f"libmujoco is not usable from ctypes ({exc})"
    return None


_ENGINE: tuple[int, int] | None = None
_EFC_OFFSET: dict[int, int] = {}


def c_address(name: str) -> int:
    """The address of MuJoCo's C function ``name`` in the libmujoco the bindings use (looked
    up once per process)."""
    if name in _ADDRESS:
        return _ADDRESS[name]
    _ADDRESS[name] = _c_address(name)
    return _ADDRESS[name]


_ADDRESS: dict[str, int] = {}


def _c_address(name: str) -> int:
    import mujoco

    folder = os.path.dirname(mujoco.__file__)
    names = sorted(n for n in os.listdir(folder) if n.startswith("libmujoco.so"))
    if not names:
        raise LookupError(f"no libmujoco.so in {folder}")
    lib = ctypes.CDLL(os.path.join(folder, names[-1]))
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0


def _engine() -> tuple[int, int]:
    """(address of mj_step1, of mj_step2) in the libmujoco the bindings use."""
    global _ENGINE
    if _ENGINE is None:
        _ENGINE = (c_address("mj_step1"), c_address("mj_step2"))
    return _ENGINE


def _efc_offset(d: Any) -> int:
    """Offset [bytes] of the ``efc_J`` pointer inside the ``mjData`` struct.

    The constraint arrays live in the arena, placed anew by each step, so the kernel reads
    the pointer every step. Its place in the struct is the first word that holds the address
    of ``d.efc_J``'s memory and is followed by that of ``d.efc_pos`` (their order in
    ``mjData``), read front to back in small blocks (the ``efc_`` pointers are followed by
    more fields, so nothing past the struct is read); once per process.
    """
    key = id(type(d))
    if key not in _EFC_OFFSET:
        if d.nefc == 0 or d.efc_J.size == 0 or d.efc_pos.size == 0:
            raise LookupError("no constraint rows yet (mj_forward first)")
        p = np.uint64(d.efc_J.ctypes.data)
        after = np.uint64(d.efc_pos.ctypes.data)
        block = 256
        for start in range(0, 1 << 19, block):
            words = np.frombuffer(ctypes.string_at(d._address + start, block), dtype=np.uint64)
            for h in np.flatnonzero(words == p).tolist():
                at = start + 8 * h
                pair = np.frombuffer(ctypes.string_at(d._address + at, 16), dtype=np.uint64)
                if pair[1] == after:
                    _EFC_OFFSET[key] = at
                    return at
        raise LookupError("efc_J's pointer is not in mjData")  # pragma: no cover
    return _EFC_OFFSET[key]


def unsupported(view: Any, controller: Any, stages: Any, W_fn: Any, probe: Any,
                c_hat: np.ndarray) -> str | None:
    """None when :func:`run_steps` reproduces this run, else what it does not take yet
    (the words of ``meta["loop"]``'s note)."""
    from clfadapt.robots.planar_pm import ManipulatorView, PlanarPMProbe
    from clfadapt.sim import hidden_compiled
    from clfadapt.sim.faults import MotorStage
    from clfadapt.sim.payload import Payload
    from clfadapt.sim.references import Trajectory
    from clfadapt.sim.sensors import EncoderSensor, GaussianNoise
    from clfadapt.sim.stages import HiddenForce
    from clfadapt.taskspace.law_compiled import Unsupported, pack_law
    from clfadapt.taskspace.tracking import tracking_kernel

    why = available()
    if why is not None:
        return why
    if type(view) is not ManipulatorView:
        return f"the {type(view).__name__} view"
    if type(probe) is not PlanarPMProbe:
        return "this geometry probe"
    ref = stages.reference
    if ref is not None and not isinstance(ref, Trajectory):
        return f"the reference {type(ref).__name__} (a Trajectory is taken)"
    if ref is not None and hasattr(ref, "bind_log"):  # its rows follow the run: the kernel's
        from clfadapt.sim.governor_compiled import unsupported as governed
        why = governed(ref, stages.actuator)
        if why is not None:
            return why
    if ref is not None and tracking_kernel(controller) is None:
        return "a reference without the feedforward form"
    sensor = stages.sensor
    if sensor is not None and type(sensor) not in (GaussianNoise, EncoderSensor):
        return f"the sensor stage {type(sensor).__name__}"
    if type(sensor) is EncoderSensor and sensor.view is not view:
        return "encoders reading another view's joints"
    est = stages.estimator
    if est is not None:
        why = _estimator_unsupported(est, sensor)
        if why is not None:
            return why
    model = stages.model
    if model is not None:
        why = _model_unsupported(model, view)
        if why is not None:
            return why
    act = stages.actuator
    if act is not None and type(act) is not MotorStage:
        return f"the actuator stage {type(act).__name__}"
    if act is not None and act.k != view.k:
        return f"an actuator stage of {act.k} motors for {view.k}"
    plant = stages.plant
    if type(plant) is Payload:
        if plant.model is not view.model or plant.body != int(
                view.model.dof_bodyid[view.ee_dofs[0]]):
            return "a payload on another model or body than the end effector's"
        plant = plant.inner
    if type(plant) is not HiddenForce:
        return f"the plant stage {type(plant).__name__}"
    why = hidden_compiled.unsupported(plant.delta)
    if why is not None:
        return why
    if c_hat.shape != (2, 2):
        return f"an estimate of shape {c_hat.shape}"
    if W_fn is not None and not isinstance(W_fn, NoW) and not (
            isinstance(W_fn, ControllerW) and W_fn.ctrl is controller):
        return "this W function"
    from clfadapt.taskspace import peers_compiled

    if peers_compiled.is_peer(controller):  # a peer instead of the one law
        return peers_compiled.unsupported(controller, view.k, isinstance(W_fn, ControllerW),
                                          view)
    detect = _detects(controller)
    if detect:
        why = _detector_unsupported(controller, est, view.k)
        if why is not None:
            return why
    try:
        pack_law(controller, view.k, *_estimates(est), _cover_gate(sensor), detect=detect)
    except Unsupported as exc:
        return str(exc)
    return None


def _detects(controller: Any) -> bool:
    """Whether the law is a fault-aware supervisor with a residual detector."""
    from clfadapt.taskspace.fault_aware import FaultAwareController

    return type(controller) is FaultAwareController and controller.detector is not None


def _detector_unsupported(sup: Any, est: Any, k: int) -> str | None:
    """None where the kernel runs this supervisor's detector (:mod:`clfadapt.taskspace.
    detect_compiled`) and Python its decisions, else what it does not take."""
    from clfadapt.sim.faults import FaultMode
    from clfadapt.taskspace import detect_compiled

    if sup.mode is not FaultMode.DETECT:
        return "a detector beside told faults"
    why = detect_compiled.unsupported(sup.detector, k)
    if why is not None:
        return why
    src = sup.residual_source
    if src is not None and (est is None or src is not est):
        return "a supervisor reading another residual than the estimator's"
    if (src is None) != (sup.detector.noise is None):  # the pairs the run layer builds
        return ("a detector whose noise terms are not its residual's (the difference "
                "quotient's exact bounds, the estimator's noisy ones)")
    return None


def _estimates(est: Any) -> tuple[Any, Any]:
    """What the law may read of the estimator stage the kernel runs: the residual filter's
    d^ (the disturbance feedforward) and the stage's M d^ (the composite adaptation)."""
    if est is None:
        return None, None
    return est.residual_filter().disturbance, est.residual


def _cover_gate(sensor: Any) -> Any:
    """The encoders' ``at_target_cell`` the kernel computes (the quantized friction's gate),
    else None."""
    from clfadapt.sim.sensors import EncoderSensor

    return sensor.at_target_cell if type(sensor) is EncoderSensor else None


def _estimator_unsupported(est: Any, sensor: Any) -> str | None:
    """None where the kernel runs this estimator stage, else what it does not take."""
    from clfadapt.sim.estimator_stage import EstimatorStage
    from clfadapt.taskspace.estimator import TaskSpaceKalman

    if type(est) is not EstimatorStage:
        return f"the estimator stage {type(est).__name__}"
    if sensor is None:  # pragma: no cover - simulate_engine refuses it first
        return "an estimator without a sensor"
    for kf in (est.kalman, est.detect_kalman):
        if kf is not None and type(kf) is not TaskSpaceKalman:
            return f"the filter {type(kf).__name__}"
    return None


def _model_unsupported(model: Any, view: Any) -> str | None:
    """None where the kernel runs this controller model, else what it does not take."""
    from clfadapt.robots.planar_pm import ManipulatorView
    from clfadapt.sim.controller_model import NominalModel

    if type(model) is not NominalModel:
        return f"the controller model {type(model).__name__}"
    if model.plant is not view:
        return "a controller model of another view"
    if type(model.nominal) is not ManipulatorView:
        return f"a controller model on the {type(model.nominal).__name__} view"
    pm, nm = view.model, model.nominal.model
    if (pm.nq, pm.nv) != (nm.nq, nm.nv) or model.nominal.k != view.k:
        return "a controller model of another structure"  # pragma: no cover - refused
    return None


MODEL_STAGES = ("mj_kinematics", "mj_comPos", "mj_makeM", "mj_collision", "mj_makeConstraint",
                "mj_comVel")
"""The engine stages the kernel runs on the controller's model each step, then ``mj_rne`` without
acceleration into qfrc_bias: what its M (``mj_makeM``: the composite rigid bodies and the
armature), constraint Jacobian (``mj_makeConstraint``, after ``mj_collision`` has reset the
arena and the contacts) and bias (``mj_comVel``, ``mj_rne``) need of ``mj_step1``, in
``mj_step1``'s order. ``mj_step1`` runs more that nothing here reads: the position and
velocity checks (the plant's ``mj_step1`` checked the same qpos and qvel just before), the
cameras and lights, ``mj_factorM``, the islands, the projection of the constraints and their
references, the transmission, the passive forces, sensors and energy. The Python loop's
``NominalModel`` runs ``mj_step1``; the M, efc_J and qfrc_bias are the same bits (tests/
test_compiled_estimator.py compares the runs, tests/test_compiled_model.py the stages on random
states); 2.75 -> 1.74 us a step, measured at a load of 3 (the stages called from Python, each
less a call's overhead; docs/compiled.md). A model with tendons or flexes (their stages feed
M and the bias) or sleeping bodies gets ``mj_step1`` itself."""


def _model_stages(nview: Any) -> np.ndarray:
    """The kernel's ``PP.nfwd`` for the controller's model ``nview`` (int64): [n, the n stages'
    addresses, mj_rne's (0: none)]: :data:`MODEL_STAGES` and mj_rne, or mj_step1 alone for a
    model they do not cover."""
    import mujoco

    m = nview.model
    whole = (m.ntendon > 0 or m.nflex > 0
             or bool(m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP))
    names = ("mj_step1",) if whole else MODEL_STAGES
    rne = [0] if whole else [c_address("mj_rne")]
    return np.array([len(names), *(c_address(n) for n in names), *rne], dtype=np.int64)


MODEL_STAGES_ON_COPY = ("mj_comPos", "mj_makeM", "mj_comVel")
"""The stages of :data:`MODEL_STAGES` the kernel runs where :func:`_model_plan` copies the
plant's kinematics and computes the connects' rows itself (``mj_kinematics``, ``mj_collision``
and ``mj_makeConstraint`` left out)."""

_KINEMATICS = ("xpos", "xquat", "xmat", "xipos", "ximat", "xanchor", "xaxis", "geom_xpos",
               "geom_xmat", "site_xpos", "site_xmat")
"""What ``mj_kinematics`` writes (MuJoCo's engine_core_smooth.c, kinematics1 and 2)."""

_GEOMETRY = ("body_parentid", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_jntadr",
             "body_jntnum", "body_mocapid", "body_sameframe", "body_weldid", "jnt_type",
             "jnt_qposadr", "jnt_pos", "jnt_axis", "qpos0", "geom_bodyid", "geom_pos",
             "geom_quat", "geom_sameframe", "site_bodyid", "site_pos", "site_quat",
             "site_sameframe")
"""What ``mj_kinematics`` reads of the model, besides qpos (the same source)."""


def _same_bytes(a: Any, b: Any, names: tuple[str, ...]) -> bool:
    return all(np.asarray(getattr(a, n)).tobytes() == np.asarray(getattr(b, n)).tobytes()
               for n in names)


def _connect_plan(nview: Any) -> tuple[list[int], np.ndarray, np.ndarray] | None:
    """[count, mj_jac, the rows' buffer, a scratch, then (point 1, body 1, point 2, body 2)
    per connect] (and the two buffers) where the controller model's constraint rows that its
    view reads are its connects' alone, dense, each mj_jac(site 1) - mj_jac(site 2) (as
    ``mj_instantiateEquality`` computes them); None where not (checked against
    ``mj_step1``'s efc_J on the model's present state)."""
    import mujoco

    m, d = nview.model, nview.data
    neq, nv = m.neq, m.nv
    off = mujoco.mjtDisableBit
    if (neq == 0 or mujoco.mj_isSparse(m)
            or m.opt.disableflags & (off.mjDSBL_CONSTRAINT | off.mjDSBL_EQUALITY)
            or not np.all(m.eq_type == mujoco.mjtEq.mjEQ_CONNECT)
            or not np.all(m.eq_objtype == mujoco.mjtObj.mjOBJ_SITE)
            or not np.all(m.eq_active0) or not np.all(d.eq_active)):
        return None
    gi = np.asarray(nview._gidx)
    if gi.size == 0 or gi.min() < 0 or gi.max() >= 3 * neq * nv:
        return None  # the view reads rows beyond the connects'
    rows, scr = np.zeros(3 * neq * nv), np.zeros(3 * nv)
    plan = [neq, c_address("mj_jac"), rows.ctypes.data, scr.ctypes.data]
    for e in range(neq):
        s1, s2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        plan += [d.site_xpos[s1].ctypes.data, int(m.site_bodyid[s1]),
                 d.site_xpos[s2].ctypes.data, int(m.site_bodyid[s2])]
    probe = d  # the check: its present state, mj_step1 against the connects' rows (the
    mujoco.mj_step1(m, probe)  # kernel's first step rewrites all it reads: harmless)
    a, b = np.zeros((3, nv)), np.zeros((3, nv))
    want = np.zeros((3 * neq, nv))
    for e in range(neq):
        s1, s2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        mujoco.mj_jac(m, probe, a, None, probe.site_xpos[s1], int(m.site_bodyid[s1]))
        mujoco.mj_jac(m, probe, b, None, probe.site_xpos[s2], int(m.site_bodyid[s2]))
        want[3 * e:3 * e + 3] = a - b
    if probe.nefc < 3 * neq or want.tobytes() != probe.efc_J[:3 * neq * nv].tobytes():
        return None
    return plan, rows, scr


def _model_plan(nview: Any, view: Any) -> tuple[np.ndarray, tuple[Any, ...]]:
    """The kernel's ``PP.nfwd`` for the controller's model ``nview`` of the plant ``view``
    (int64; and the buffers it points into, to keep): :func:`_model_stages`, then [the copies'
    count, (dst, src, n doubles) each, then :func:`_connect_plan`'s list or 0].

    Where the model has the plant's geometry (the same bytes of everything ``mj_kinematics``
    reads: ``--model-error`` and ``--payload`` change masses and inertias only) the kernel
    copies the plant's kinematics of the same qpos (``_KINEMATICS``, just computed by the
    plant's ``mj_step1``) instead of running ``mj_kinematics``, and where the model's view
    reads only its connects' rows it computes them with ``mj_jac`` instead of
    ``mj_collision`` + ``mj_makeConstraint`` (:data:`MODEL_STAGES_ON_COPY`); the same bits
    of M, the rows and the bias (tests/test_compiled_model.py). Else the stages of
    :func:`_model_stages` and no copy."""
    import mujoco

    m, pm = nview.model, view.model
    base = _model_stages(nview)
    if (base[0] == 1 or m.nmocap or pm.nmocap
            or m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
            or pm.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
            or (m.nbody, m.njnt, m.ngeom, m.nsite) != (pm.nbody, pm.njnt, pm.ngeom, pm.nsite)
            or not _same_bytes(m, pm, _GEOMETRY)):
        return np.array([*base, 0, 0], dtype=np.int64), ()
    nd, pd = nview.data, view.data
    copies: list[int] = []
    for name in _KINEMATICS:
        dst, src = getattr(nd, name), getattr(pd, name)
        if dst.size:
            copies += [dst.ctypes.data, src.ctypes.data, dst.size]
    jac = _connect_plan(nview)
    names = MODEL_STAGES_ON_COPY if jac is not None else tuple(
        n for n in MODEL_STAGES if n != "mj_kinematics")
    stages = [len(names), *(c_address(n) for n in names), c_address("mj_rne")]
    tail = [0] if jac is None else jac[0]
    keep = () if jac is None else jac[1:]
    return np.array([*stages, len(copies) // 3, *copies, *tail], dtype=np.int64), keep


class NoW:
    """``(V, Chat) -> NaN``: the W of a controller that has none (a peer without a Lyapunov
    function); the compiled step writes NaN itself."""

    __slots__ = ()

    def __call__(self, V: float, c_hat: np.ndarray) -> float:
        return float("nan")


class ControllerW:
    """``(V, Chat) -> ctrl.W(V, Chat, C)``: a W the compiled step can compute itself."""

    __slots__ = ("C", "ctrl")

    def __init__(self, ctrl: Any, C: np.ndarray) -> None:
        self.ctrl, self.C = ctrl, C

    def __call__(self, V: float, c_hat: np.ndarray) -> float:
        return float(self.ctrl.W(V, c_hat, self.C))


def _hidden_params(plant: Any) -> np.ndarray:
    """The hidden force's vector (:func:`clfadapt.sim.hidden_compiled.pack`)."""
    from clfadapt.sim import hidden_compiled

    return hidden_compiled.pack(plant)


def _geometry(view: Any) -> tuple[np.ndarray, np.ndarray]:
    """The view's hot-path indices (int64) and constants (float64) for the kernel."""
    gi = np.zeros(42, dtype=np.int64)
    gf = np.zeros(8)
    gi[0:12] = view._gidx
    for c, (o, ia, ip, ka, kb, kc, sg) in enumerate(view._chains):
        gi[12 + 6 * c:18 + 6 * c] = (o, ia, ip, ka, kb, kc)
        gf[c] = sg
    gi[30:37] = view._ee_idx
    gi[37:40] = view._actuator_ids
    gi[40:42] = view._ee_dofs
    gf[3:5] = view._off
    gf[5], gf[6] = view._tx, view._ty
    gf[7] = view.cond_max
    return gi, gf


class Prepared(NamedTuple):
    """A run's arguments for the kernel: its three argument arrays and what they point to
    (kept alive with them)."""

    pp: np.ndarray  # int64 addresses (PP)
    ip: np.ndarray  # int64 integers (IP); ip[IP.i] is the sample the kernel stopped at
    fp: np.ndarray  # float64 (FP)
    st: np.ndarray  # carried: [Chat (4), x (4), cond, Chat' (4), tau (k), J (2 k)]
    wl: np.ndarray  # the warning counters last seen
    masks: np.ndarray  # [bad, bad in mj_step1] over the counters
    keep: tuple[Any, ...]  # the arrays the addresses point into
    track: Any  # tracking: the Trajectory, else None
    ref_rows: list[np.ndarray]  # tracking: [the reference's rows the kernel reads now]
    act: Any  # the actuator stage (a MotorStage), else None
    sup: Any  # the fault-aware supervisor (a FaultAwareController told of the faults), else None
    lp: np.ndarray  # the law's parameters (the supervisor's health is packed anew when told)
    sv: np.ndarray  # the supervisor's state (compiled_abi.PP.sv)
    ev: np.ndarray  # its cond(D J) events since the last return (EV_CAP, 2)
    sensor: Any  # a GaussianNoise sensor stage, else None
    nz: list[Any]  # [its noise rows the kernel reads now (n, 4), the last sample drawn]
    keep_enc_st: Any  # the encoders' state (compiled_abi.PP.enc_st), else None
    act_st: np.ndarray  # its state: delivered (k), per fault active (nf), held (nf)
    cmd: np.ndarray  # the commands (steps + 1, k) [N m] it delivered
    over: np.ndarray  # per command, 1.0 where it asked a motor beyond the limit (steps + 1,)
    est: Any = None  # the estimator stage (an EstimatorStage), else None
    kf: Any = None  # its floats (compiled_abi.KF_N: the stage's, then each filter's)
    model: Any = None  # the controller's own model (a NominalModel), else None
    payload: Any = None  # the payload plant stage (a Payload), else None
    ds: Any = None  # [the supervisor's detector's state, its parameters] (detect_compiled:
    # the state is replaced where it grows), else None
    dl: Any = None  # its log for the reports (steps + 1, ip[IP.dlog]), else None
    gov: Any = None  # a governed reference: (the TimeScaled, its gs, its gl), else None
    pr: Any = None  # the supervisor's probe (preload_compiled.pack), else None


def prepare(view: Any, controller: Any, stages: Any, buf: Any, probe: Any, steps: int,
            dt: float, limit: float, c_hat0: np.ndarray | None, W_fn: Any,
            bad_idx: tuple[int, ...], step1_bad: tuple[int, ...]) -> Prepared:
    """The kernel's arguments for a run :func:`unsupported` accepts (before its loop)."""
    from clfadapt.sim import governor_compiled
    from clfadapt.sim.payload import Payload
    from clfadapt.taskspace import detect_compiled
    from clfadapt.taskspace.law_compiled import pack_law

    m, d = view.model, view.data
    c_hat = np.zeros((2, 2)) if c_hat0 is None else np.array(c_hat0, dtype=float)
    k = view.k
    est = stages.estimator
    detect = _detects(controller)
    from clfadapt.taskspace import peers_compiled

    peer = peers_compiled.is_peer(controller)
    lp = (peers_compiled.pack(controller, k) if peer else
          pack_law(controller, k, *_estimates(est), _cover_gate(stages.sensor), detect=detect))
    has_w = isinstance(W_fn, ControllerW)
    Cw = (np.asarray(W_fn.C, dtype=float).reshape(4).copy() if has_w else np.zeros(4))
    hp = _hidden_params(stages.plant)
    gi, gf = _geometry(view)
    fn1, fn2 = _engine()
    st = np.zeros(13 + 3 * k)
    st[0:4] = c_hat.reshape(-1)
    warnings = d.warning.number  # live view of the counters (int32, strided)
    wl = warnings.astype(np.int64)
    masks = np.zeros((2, wl.size), dtype=np.int64)
    masks[0, list(bad_idx)] = 1
    masks[1, list(step1_bad)] = 1
    act = stages.actuator
    ap, act_st, cmd, over = _actuator_params(act, k, steps)
    sup, sv = _supervisor(controller, k)
    ev = np.zeros((EV_CAP, 2))
    sensor = stages.sensor
    xm = buf.extras["x_meas"] if sensor is not None else np.zeros((1, 4))
    enc, enc_st = _encoder_params(sensor)
    if sensor is not None and xm.shape != (steps + 1, 4):
        raise ValueError("compiled step: x_meas is not a row per sample")
    kf, pf = _estimator_params(est, controller)
    xe = buf.extras["x_est"] if est is not None else np.zeros((1, 4))
    if est is not None and xe.shape != (steps + 1, 4):
        raise ValueError("compiled step: x_est is not a row per sample")
    model = stages.model
    nview = model.nominal if model is not None else None
    model_keep: tuple[Any, ...] = ()
    ngi, ngf = _geometry(nview) if nview is not None else (np.zeros(1, dtype=np.int64),
                                                            np.zeros(1))
    jt = np.zeros(2 * k)
    xo = np.zeros(7 + k)
    dp, ds, dl, dlog = np.zeros(1), np.zeros(1), np.zeros(1), 0
    if detect:
        dp, ds = detect_compiled.pack(controller.detector, controller.limit, k)
        if controller._cross or controller._watch:  # its reports replay the kernel's log
            dlog = 2 + 8 * k
            dl = np.zeros((steps + 1) * dlog)
    payload = stages.plant if type(stages.plant) is Payload else None
    gov = stages.reference if hasattr(stages.reference, "bind_log") else None
    gx = buf.extras["x_ref"] if gov is not None else np.zeros((1, 4))
    gp, gs, gl = (governor_compiled.pack(gov, gx, steps) if gov is not None else
                  (np.zeros(1), np.zeros(1), np.zeros(1)))
    own_path = gov is None and _own_path(stages.reference)
    pr = _probe_params(sup)  # the supervisor's probe (amplitude 0: none)
    if own_path:  # the kernel evaluates the path's full(i dt) itself (no rows from Python)
        gp = governor_compiled.path_params(stages.reference)
    snap_rows, snap_src = probe.snapshot
    draw = probe.step is not None
    anchor_rows = probe.anchor_rows if draw else np.zeros((1, 1))
    anchor_src = probe.anchor_src if draw else np.zeros(1)
    arrays = {"M": d.M, "qvel": d.qvel, "qpos": d.qpos, "bias": d.qfrc_bias, "ctrl": d.ctrl,
              "qfrc": d.qfrc_applied, "wl": wl, "masks": masks, "gi": gi, "gf": gf,
              "lp": lp, "hp": hp, "Cw": Cw, "table": buf.table, "st": st,
              "snap_rows": snap_rows, "snap_src": snap_src, "anchor_rows": anchor_rows,
              "anchor_src": anchor_src, "act": ap, "act_st": act_st, "cmd": cmd, "over": over,
              "sv": sv, "ev": ev, "xm": xm, "enc": enc, "enc_st": enc_st, "kf": kf, "xe": xe,
              "xo": xo, "jt": jt, "ngi": ngi, "ngf": ngf, "dp": dp, "ds": ds, "dl": dl,
              "gp": gp, "gs": gs, "gl": gl, "gx": gx, "pr": pr}
    if nview is not None:
        nd = nview.data
        nfwd, model_keep = _model_plan(nview, view)
        arrays.update(nM=nd.M, nqvel=nd.qvel, nqpos=nd.qpos, nbias=nd.qfrc_bias, nfwd=nfwd)
    cor = peer and type(controller).__name__ in ("AugmentedPD", "TrackingSlotineLi")  # C_cor
    if cor:
        cd = controller._probe._data
        arrays.update(cM=cd.M, cqvel=cd.qvel, cqpos=cd.qpos, cbias=cd.qfrc_bias,
                      cJ=np.zeros(2 * k))
    for name, arr in arrays.items():
        want = np.int64 if name in ("wl", "masks", "gi", "ngi", "nfwd") else np.float64
        if arr.dtype != want or not arr.flags.c_contiguous or not arr.flags.writeable:
            raise ValueError(f"compiled step: {name} is not a writable C {want.__name__} array")
    if warnings.dtype != np.int32 or warnings.strides[0] % 4:
        raise ValueError("compiled step: unexpected layout of mjData.warning")
    pp = np.zeros(len(PP), dtype=np.int64)
    pp[PP.step1], pp[PP.step2], pp[PP.model], pp[PP.data] = fn1, fn2, m._address, d._address
    pp[PP.efc] = _efc_offset(d)
    if nview is not None:
        if _efc_offset(nview.data) != pp[PP.efc]:  # pragma: no cover - one mjData type
            raise ValueError("compiled step: the model's mjData is laid out otherwise")
        pp[PP.nmodel], pp[PP.ndata] = nview.model._address, nview.data._address
    if cor:
        if _efc_offset(cd) != pp[PP.efc]:  # pragma: no cover - one mjData type
            raise ValueError("compiled step: the probe's mjData is laid out otherwise")
        pp[PP.cfp], pp[PP.cfv] = c_address("mj_fwdPosition"), c_address("mj_fwdVelocity")
        pp[PP.cdata] = cd._address
    pp[PP.warn] = warnings.ctypes.data
    for name, arr in arrays.items():
        pp[getattr(PP, name)] = arr.ctypes.data
    ip = np.zeros(len(IP), dtype=np.int64)
    ip[IP.steps] = steps
    ip[IP.warn0] = int(np.sum(wl * masks[0]))
    ip[IP.has_w] = has_w
    ip[IP.every] = probe.every if draw else 0
    ip[IP.nw] = wl.size
    ip[IP.wstride] = warnings.strides[0] // 4
    ip[IP.ncols] = buf.table.shape[1]
    ip[IP.snap_w] = snap_src.size
    ip[IP.anchor_w] = anchor_src.size
    if snap_rows.shape[1:] != (snap_src.size,) or (draw and anchor_rows.shape[1:] != (
            anchor_src.size,)):
        raise ValueError("compiled step: the probe's rows do not match its sources")
    fp = np.array([dt, limit * limit * (1.0 - 1e-9) if limit > 0.0 else -1.0, float(limit),
                   math.inf if payload is None else float(payload.t_on)])
    track = stages.reference
    ref_rows = [np.zeros((1, 6))]
    pp[PP.ref] = ref_rows[0].ctypes.data
    ip[IP.track] = track is not None
    ip[IP.has_act] = act is not None
    ip[IP.sup] = sup is not None
    ip[IP.sensed] = 0 if sensor is None else (2 if enc.size > 1 else 1)
    nz = [np.zeros((1, 4)), -1]
    pp[PP.nz] = nz[0].ctypes.data
    ip[IP.est] = 0 if est is None else (2 if est.detect_kalman is not None else 1)
    ip[IP.pf] = pf
    ip[IP.dob] = est is not None and est.detect_kalman is not None
    ip[IP.model] = model is not None
    ip[IP.nq], ip[IP.nv] = m.nq, m.nv
    ip[IP.payload] = payload is not None  # its hot() closure starts with the pick-up due
    ip[IP.det] = 0 if not detect else (2 if controller.residual_source is not None else 1)
    ip[IP.dlog] = dlog
    ip[IP.gov] = 1 if gov is not None else (2 if own_path else 0)
    ip[IP.peer] = peer
    ip[IP.cor] = cor
    return Prepared(pp, ip, fp, st, wl, masks, (d, warnings, *arrays.values(), nview,
                                                 model_keep), track,
                    ref_rows, act=act, act_st=act_st, cmd=cmd, over=over, sup=sup, lp=lp,
                    sv=sv, ev=ev, sensor=sensor, nz=nz,
                    keep_enc_st=enc_st if enc.size > 1 else None, est=est, kf=kf,
                    model=model, payload=payload, ds=[ds, dp] if detect else None,
                    dl=dl if dlog else None, gov=None if gov is None else (gov, gs, gl),
                    pr=pr)


def _model_data(prep: Prepared) -> None:
    """The controller model's mjData as its ``mj_step1`` leaves it at its present state (the
    kernel's :func:`_model_plan` may have skipped its kinematics and constraint stages), for
    its view to raise in its own words."""
    if prep.model is not None:
        import mujoco

        nview = prep.model.nominal
        mujoco.mj_step1(nview.model, nview.data)


def _own_path(ref: Any) -> bool:
    """Whether the kernel evaluates the (ungoverned) reference ``ref`` itself: a Circle,
    Lissajous or MinJerk, whose ``full(t)`` is :func:`clfadapt.sim.governor_compiled.path`
    term by term (the same floats: tests/test_compiled_governor.py); any other Trajectory's
    rows come from its own ``full`` in Python, a chunk ahead (:func:`_fill_reference`)."""
    from clfadapt.sim.references import Circle, Lissajous, MinJerk

    return type(ref) in (Circle, Lissajous, MinJerk)


def _pick_up(prep: Prepared) -> None:
    """The payload's pick-up, as :meth:`clfadapt.sim.payload.Payload.hot` does it: the EE
    body's mass and ``mj_setConst`` on a scratch MjData."""
    import mujoco

    pay = prep.payload
    model = pay.model
    model.body_mass[pay.body] = pay._m0 + pay.mass
    mujoco.mj_setConst(model, mujoco.MjData(model))
    prep.ip[IP.payload] = 0


def _filter_block(kf: np.ndarray, b: int, kal: Any) -> None:
    """A TaskSpaceKalman's gains and state into ``kf[b:b + KF_W]``."""
    kf[b:b + KF_W] = (kal.dt, kal.velocity_measured, kal._k00, kal._k01, kal._k10, kal._k11,
                      kal._k20, kal._k21, kal._started, kal._px, kal._py, kal._vx, kal._vy,
                      kal._dx, kal._dy)


def _estimator_params(est: Any, controller: Any) -> tuple[np.ndarray, bool]:
    """The estimator stage's floats for the kernel (compiled_abi.KF_N) and whether it predicts
    with the law's ``predicted_force`` (resolved as its ``predict`` resolves it, and kept in
    the stage as that would leave it); zeros and False without one."""
    kf = np.zeros(KF_N)
    if est is None:
        return kf, False
    pf = getattr(controller, "predicted_force", None)
    pf = pf if pf is not None and getattr(controller, "keep_mismatch", False) else None
    est._ctrl, est._pf = controller, pf
    kf[KP.dt] = est.kalman.dt
    kf[KP.has_lim] = est.limit is not None
    kf[KP.lim] = 0.0 if est.limit is None else est.limit
    kf[KP.ax], kf[KP.ay] = est.ax, est.ay
    (m11, m12), (m21, m22) = est.M
    kf[KP.M:KP.M + 4] = (m11, m12, m21, m22)
    _filter_block(kf, KF_MAIN, est.kalman)
    if est.detect_kalman is not None:
        _filter_block(kf, KF_FAST, est.detect_kalman)
    return kf, pf is not None


def _sync_estimator(prep: Prepared) -> None:
    """The kernel's filter states back into the Python stage (as its own calls leave them)."""
    est, kf = prep.est, prep.kf
    if est is None:
        return
    est.ax, est.ay = float(kf[KP.ax]), float(kf[KP.ay])
    m11, m12, m21, m22 = kf[KP.M:KP.M + 4].tolist()
    est.M = [[m11, m12], [m21, m22]]
    for b, kal in ((KF_MAIN, est.kalman), (KF_FAST, est.detect_kalman)):
        if kal is None:
            continue
        row = kf[b:b + KF_W].tolist()
        kal._started = row[8] != 0.0
        kal._px, kal._py, kal._vx, kal._vy, kal._dx, kal._dy = row[9:15]


def _encoder_params(sensor: Any) -> tuple[np.ndarray, np.ndarray]:
    """An EncoderSensor for the kernel: [dq [rad], tau [s], target (2), home (2) [m], the
    active joints' qpos addresses (3), their offsets (3) [rad], the bases (3 x 2), l1 (3),
    l2 (3) [m]] and its state [has a last estimate, p (2) [m], its t [s], v (2) [m/s]]
    (zeros(1) for any other sensor)."""
    from clfadapt.sim.sensors import EncoderSensor

    if type(sensor) is not EncoderSensor:
        return np.zeros(1), np.zeros(1)
    bases, l1, l2 = sensor._geom
    ep = np.array([sensor.dq, sensor.tau, *sensor._target, *sensor._home, *sensor._qadr,
                   *sensor._off, *(v for b in bases for v in b), *l1, *l2, *sensor._nt],
                  dtype=np.float64)
    if ep.size != 27:
        raise ValueError("compiled step: the encoders are not three chains")
    return ep, _encoder_state(sensor)


def _encoder_state(sensor: Any) -> np.ndarray:
    p = sensor._p
    return np.array([p is not None, *(p or (0.0, 0.0)), sensor._t, *sensor._v,
                     sensor._in_cell], dtype=np.float64)


def _sync_encoders(prep: Prepared) -> None:
    """The kernel's encoder state back into the Python sensor (its warm start and filter)."""
    es = prep.keep_enc_st
    if es is None:
        return
    sen = prep.sensor
    sen._p = None if es[0] == 0.0 else (float(es[1]), float(es[2]))
    sen._t = float(es[3])
    sen._v = (float(es[4]), float(es[5]))
    sen._in_cell = es[6] != 0.0


def _fill_noise(prep: Prepared, lo: int, hi: int) -> None:
    """The sensor's noise rows of samples lo..hi for the kernel: the rows its own
    ``measure`` would take, drawn from its stream in its blocks (``_refill``), each sample's
    once, in order; the rows from lo on already drawn are kept."""
    sen = prep.sensor
    old, last = prep.nz
    if hi <= last:
        return
    base = last + 1 - old.shape[0]  # the sample of old's first row
    new = sen.take(hi - last)
    arr = np.concatenate((old[max(lo - base, 0):], new)) if last >= lo else new
    prep.nz[:] = [arr, hi]
    prep.pp[PP.nz] = arr.ctypes.data
    prep.ip[IP.nz0] = hi + 1 - arr.shape[0]


def _supervisor(controller: Any, k: int) -> tuple[Any, np.ndarray]:
    """(the FaultAwareController, else None; its state for the kernel: [the time T of the
    next fault it is told of (inf: none), its dt [s], cond_warn, warned, has a last command,
    its last command (k) [N m]])."""
    from clfadapt.taskspace.fault_aware import FaultAwareController

    sv = np.zeros(5 + k)
    if type(controller) is not FaultAwareController:
        return None, sv
    sv[0] = _next_told(controller)
    sv[1] = float(controller.dt)
    sv[2] = float(controller.cond_warn)
    sv[3] = float(controller._warned)
    return controller, sv


def _probe_params(sup: Any) -> np.ndarray:
    """The supervisor's probe for the kernel (:func:`clfadapt.taskspace.preload_compiled.
    pack`; its amplitude 0 without one)."""
    from clfadapt.taskspace import preload_compiled

    return preload_compiled.pack(sup)


def _next_told(sup: Any) -> float:
    return float(sup._pending[0].t) if sup._pending else math.inf


def _flush_events(prep: Prepared) -> None:
    """The supervisor's cond(D J) events the kernel found, handed to its own
    ``_cond_event`` (the same words, times and hysteresis)."""
    n = int(prep.ip[IP.nev])
    if n == 0 or prep.sup is None:
        return
    cdt = float(prep.sv[1])
    for i, c in prep.ev[:n].tolist():
        prep.sup._cond_event(int(i) * cdt, c)
    prep.ip[IP.nev] = 0


def _told(prep: Prepared, i: int) -> None:
    """Sample i, before its law: the supervisor told of its faults by its own ``_told``
    (its clock and last command set as its own calls would have left them), its new health
    packed for the kernel."""
    from clfadapt.taskspace.law_compiled import pack_health

    sup, sv = prep.sup, prep.sv
    k = sv.size - 5
    sup._n = i
    sup._last_cmd = sv[5:5 + k].tolist() if sv[4] != 0.0 else None
    sup._told(i * float(sv[1]), k)
    sup._n = i  # its call of this sample is the kernel's
    pack_health(sup, prep.lp, k)
    sv[0] = _next_told(sup)


def _absorb_supervisor(prep: Prepared) -> None:
    """The supervisor's clock and last command as its own calls would have left them (and
    its detector's state, its reports replayed from the kernel's log)."""
    sup = prep.sup
    if sup is None:
        return
    _flush_events(prep)
    k = prep.sv.size - 5
    sup._n = int(prep.ip[IP.nlaw])
    _absorb_probe(prep)
    if prep.ds is not None:
        _absorb_detector(prep, k)
    if prep.sv[4] != 0.0:
        sup._last_cmd = prep.sv[5:5 + k].tolist()


def _absorb_probe(prep: Prepared) -> None:
    """The supervisor's ``probe_level`` as its own calls would have left it (the kernel's
    last level; untouched without a probe)."""
    from clfadapt.taskspace import preload_compiled as pc

    pr = prep.pr
    if pr is not None and pr[pc.PR_AMP] > 0.0:
        prep.sup.probe_level = float(pr[pc.PR_LEVEL])


def _excluded(sup: Any, k: int) -> list[bool]:
    eff = sup._eff
    return [False] * k if eff is None else [e == 0.0 for e in eff]


def _declare(prep: Prepared, i: int) -> None:
    """Sample i, before its law: the kernel's detector declared a motor. The detector's
    list gets it, and the supervisor decides with its own ``_decide`` (isolate, swap or
    refuse: its events, words and times), its clock, last command and residual set as its
    own calls would have left them; a swap restarts the kernel's detector windows as it
    restarts the Python one's; the new health is packed for the law."""
    from clfadapt.taskspace import detect_compiled as dc
    from clfadapt.taskspace.law_compiled import pack_health

    sup, sv, ds = prep.sup, prep.sv, prep.ds[0]
    k = sv.size - 5
    t = i * float(sv[1])
    j = int(ds[dc.DS_DECL])
    sup.detector.declared.append((t, j))
    sup._n = i + 1
    sup._last_cmd = None if sv[4] == 0.0 else sv[5:5 + k].tolist()
    if sup.residual_source is not None:
        sup._last_r = (float(ds[dc.DS_RES]), float(ds[dc.DS_RES + 1]))
    J = prep.st[13 + k:13 + 3 * k].reshape(k, 2).tolist()
    swaps = sum(1 for e in sup.events if e.kind == "reversed")
    sup._decide(t, j, J, _excluded(sup, k))
    if sum(1 for e in sup.events if e.kind == "reversed") != swaps:
        dc.restart(ds)
    pack_health(prep.sup, prep.lp, k)


def _grow(prep: Prepared) -> None:
    """The kernel's detector returned before its check: a polygon of its identified set
    might outgrow its slot this sample (:func:`~clfadapt.taskspace.detect_compiled.grow`).
    Its state moves to wider slots, and the kernel reads it there."""
    from clfadapt.taskspace import detect_compiled as dc

    ds, dp = prep.ds
    new = dc.grow(dp, ds, prep.sv.size - 5)
    prep.ds[0] = new
    prep.pp[PP.ds] = new.ctypes.data


def _absorb_detector(prep: Prepared, k: int) -> None:
    """The kernel's detector into the Python one (:func:`~clfadapt.taskspace.
    detect_compiled.sync`), and the supervisor's reports (``loss_crossing``,
    ``detectability``) computed by its own code from the kernel's log of each sample's
    thresholds, J, beliefs and command, in the order of its calls."""
    from clfadapt.taskspace import detect_compiled as dc

    sup, ds = prep.sup, prep.ds[0]
    det = sup.detector
    dc.sync(det, ds, k)
    n = int(prep.ip[IP.nlaw])
    if sup.residual_source is not None and n > 0:
        sup._last_r = (float(ds[dc.DS_RES]), float(ds[dc.DS_RES + 1]))
    t0 = dc.DS_J + 3 * k
    if ds[dc.DS_TESTED] != 0.0 or n > 1:
        det.last_static_thr = ds[t0:t0 + k].tolist()
        det.last_change_thr = ds[t0 + k:t0 + 2 * k].tolist() if ds[dc.DS_THR1] else []
    if prep.dl is None or n == 0:
        return
    w = int(prep.ip[IP.dlog])
    arr = prep.dl.reshape(-1, w)[:n]
    cdt = float(prep.sv[1])
    need = _report_samples(sup, arr, k, n, cdt)
    det.last_static_thr, det.last_change_thr, det._last_J = [], [], []
    for i in np.flatnonzero(need).tolist():  # where the reports may change (elsewhere they
        if not (sup._cross or sup._watch):  # keep what they have)
            break
        row = arr[i].tolist()
        t = i * cdt
        if row[0] != 0.0:
            det.last_static_thr = row[2:2 + k]
            det.last_change_thr = row[2 + k:2 + 2 * k] if row[1] else []
            det._last_J = [row[2 + 2 * k + 2 * j:4 + 2 * k + 2 * j] for j in range(k)]
        if sup._cross:
            sup._last_cmd = arr[i - 1, 2 + 5 * k:2 + 6 * k].tolist() if i > 0 else None
            sup._crossing(t, det, [v != 0.0 for v in row[2 + 4 * k:2 + 5 * k]])
        if sup._watch and t >= sup._watch[0].t:
            sup._detectability(t, row[2 + 5 * k:2 + 6 * k],
                               [row[2 + 6 * k + 2 * j:4 + 6 * k + 2 * j] for j in range(k)],
                               det)
    row = arr[n - 1].tolist()
    det.last_static_thr = row[2:2 + k]
    det.last_change_thr = row[2 + k:2 + 2 * k] if row[1] else []
    det._last_J = [row[2 + 2 * k + 2 * j:4 + 2 * k + 2 * j] for j in range(k)]


def _report_samples(sup: Any, arr: np.ndarray, k: int, n: int, cdt: float) -> np.ndarray:
    """The samples (n,) at which the supervisor's ``_crossing`` or ``_detectability`` may do
    more than wait, from the kernel's log ``arr`` (n, dlog): each fault's sample at its time
    T and the two after it, the first at which its motor is believed off, and the runs of
    samples at which its loss may exceed every other row's static threshold (within a
    relative 1e-6: the exact test is the supervisor's own) that are long enough to cross
    or end the log, with the sample after each (where a run ends, its count starts again:
    :func:`_need_runs`, :func:`_need_resets`). At any other sample ``_crossing`` keeps what
    it has and a count that is at 0 again by the next sample it sees, so calling it there
    changes nothing that is read."""
    need = np.zeros(n, dtype=bool)
    need[0] = True
    short: list[np.ndarray] = []
    lim = sup.limit
    tau = arr[:, 2 + 5 * k:2 + 6 * k]
    thr = arr[:, 2:2 + k]
    for f in sup.faults:
        j = f.index
        ti = max(0, int(f.t / cdt) - 2)  # the first sample with t >= T (its own test)
        while ti < n and not ti * cdt >= f.t - 1e-9:
            ti += 1
        need[ti:ti + 3] = True
        if ti + 1 >= n:
            continue
        if not ti * cdt - cdt < f.t - 1e-9:  # pragma: no cover - not its own pre-step:
            need[ti:] = True  # every sample in Python
            continue
        u = tau[ti:n - 1, j]  # the command of the sample before each of ti + 1 .. n - 1
        if lim is not None:
            u = np.clip(u, -lim, lim)
        if f.kind.value == "stuck":  # less what it holds: its command before T, clamped
            held = 0.0 if ti == 0 else float(tau[ti - 1, j])
            u = u - (held if lim is None else max(-lim, min(lim, held)))
            g = 0.0
        else:
            g = 0.0 if f.kind.value == "off" else f.gain
        jp = arr[ti + 1:n, 2 + 2 * k:2 + 4 * k]
        lx, ly = (1.0 - g) * u * jp[:, 2 * j], (1.0 - g) * u * jp[:, 2 * j + 1]
        over = np.ones(n - ti - 1, dtype=bool)
        for i in range(k):
            if i != j:
                ix, iy = jp[:, 2 * i], jp[:, 2 * i + 1]
                val = np.abs(lx * iy - ly * ix) / np.hypot(ix, iy)
                over &= val > thr[ti + 1:n, i] * (1.0 - 1e-6)
        off = np.flatnonzero(arr[ti + 1:n, 2 + 4 * k + j] != 0.0)
        if off.size:
            need[ti + 1 + off[0]] = True
        _need_runs(need, over, ti + 1, int(sup.detector.persist), short)
    _need_resets(need, short)
    return need


def _need_runs(need: np.ndarray, over: np.ndarray, a0: int, persist: int,
               short: list[np.ndarray]) -> None:
    """Mark in ``need`` (n,) the samples of the runs of ``over`` (samples a0.. n - 1) that
    ``_crossing`` must see: a run of at least ``persist`` samples, or the last run (its
    count is left as its calls leave it), whole and the sample after it. A shorter run
    adds its (first sample, sample after it) to ``short``: its calls would raise the count
    short of ``persist`` and the sample after it (``over`` False: that loss below a
    threshold by a relative 1e-6) set it back to 0, so skipped whole it changes nothing
    that is read (:func:`_need_resets`)."""
    n = need.size
    edge = np.diff(np.concatenate(([False], over, [False])).astype(np.int8))
    lo, hi = a0 + np.flatnonzero(edge == 1), a0 + np.flatnonzero(edge == -1)
    whole = (hi - lo >= persist) | (hi >= n)  # run samples lo .. hi - 1
    for a, b in zip(lo[whole].tolist(), hi[whole].tolist(), strict=True):
        need[a:b + 1] = True
    short.append(np.stack((lo[~whole], hi[~whole])))


def _need_resets(need: np.ndarray, short: list[np.ndarray]) -> None:
    """A short run (``short``: :func:`_need_runs`) with a sample ``need`` has anyway (a
    fault's own samples, another fault's run) is not skipped: the sample after it is
    needed too, which sets the count that sample raised back to 0."""
    lo, hi = np.concatenate(short, axis=1) if short else np.zeros((2, 0), dtype=np.int64)
    while lo.size:
        cs = np.concatenate(([0], np.cumsum(need)))
        add = hi[(cs[hi] > cs[lo]) & ~need[hi]]
        if add.size == 0:
            return
        need[add] = True


_FAULT_CODE = {"off": 0.0, "stuck": 1.0, "gain": 2.0}


def _actuator_params(act: Any, k: int, steps: int,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's MotorStage: its parameters [has limit, limit B [N m], nf, then per fault
    (0-based motor, kind: 0 off, 1 stuck, 2 gain, T [s], G)] in the order of its pending
    faults; its state [delivered over the last step (k), per fault active (nf), held (nf)];
    the commands' rows (steps + 1, k) and the over-limit flags (steps + 1,)."""
    if act is None:
        return np.zeros(3), np.zeros(1), np.zeros(1), np.zeros(1)
    pending = list(act._pending)
    if act._active or act.n_commands:  # a stage that has delivered: its state is Python's
        raise ValueError("the actuator stage has delivered commands before this run")
    ap = np.zeros(3 + 4 * len(pending))
    ap[0] = act.limit is not None
    ap[1] = 0.0 if act.limit is None else float(act.limit)
    ap[2] = len(pending)
    for f, fault in enumerate(pending):
        ap[3 + 4 * f:7 + 4 * f] = (fault.index, _FAULT_CODE[fault.kind.value], float(fault.t),
                                   float(fault.gain))
    act_st = np.zeros(k + 2 * len(pending))
    act_st[:k] = act._last
    return ap, act_st, np.zeros((steps + 1, k)), np.zeros(steps + 1)


def _absorb_actuator(prep: Prepared) -> None:
    """Hand the commands the kernel delivered to the Python stage (its commands, flags,
    last torques and active faults, as its own ``deliver`` calls would have left them)."""
    act = prep.act
    if act is None:
        return
    n = int(prep.ip[IP.ndel])
    k, nf = act.k, len(act._pending)
    st = prep.act_st
    act.absorb(prep.cmd[:n], prep.over[:n] != 0.0, st[:k].tolist(),
               [(f, float(st[k + nf + f])) for f in range(nf) if st[k + f] != 0.0])


def _fill_reference(prep: Prepared, lo: int, hi: int, dt: float) -> None:
    """The reference's rows (x_d, xdot_d, xddot_d) of samples lo..hi for the kernel: the
    same ``full(i dt)`` floats the Python loop takes, one chunk at a time (bounded memory)."""
    n = hi - lo + 1
    times = [i * dt for i in range(lo, hi + 1)]
    rows = np.fromiter(chain.from_iterable(map(prep.track.full, times)), np.float64,
                       count=6 * n).reshape(n, 6)  # raises unless 6 floats a sample
    prep.ref_rows[0] = rows
    prep.pp[PP.ref] = rows.ctypes.data
    prep.ip[IP.ref0] = lo


def _say(note: str) -> None:
    """One line on stderr: what a damaged cache made this process do (printed once: the bad
    files are gone after it)."""
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.write(f"clfadapt: note: {note}\n")
        sys.stderr.flush()


def ready(wait: bool, spec: KernelSpec | None = None) -> str | None:
    """None when the built kernel is loaded (from the cache; with ``wait``, built now if
    need be), else why not (the words of ``meta["loop"]``'s note); a warm-up process then
    builds it for the next runs, where one can (:func:`warm_up_in_background`). A damaged
    cached kernel is removed, and said in one line on stderr too. ``spec``: another kernel
    (:class:`KernelSpec`; None: the manipulator's)."""
    damage: list[str] = []
    sp = _sp(spec)
    try:
        if _load(*sp) is not None:
            return None
        damage = list(_damage(spec))
        if wait and not (damage and damage[1]):
            if _await_build(spec) and _load(*sp) is not None:  # another process built it
                return None
            _build_here(spec)
            if _load(*sp) is not None:
                if damage:
                    _say(f"compiled kernel cache damaged ({damage[0]}): removed and rebuilt")
                return None
            return "the built kernel could not be loaded"  # pragma: no cover
    except ImportError as exc:  # pragma: no cover - numba has wheels where the package runs
        return f"numba cannot be imported ({exc})"
    except (OSError, LookupError, RuntimeError) as exc:  # pragma: no cover
        note = f"the kernel could not be built or loaded ({exc})"
        if damage:
            note = f"compiled kernel cache damaged ({damage[0]}): removed; {note}"
            _say(f"{note}; this run takes the Python loop")
        return note
    if damage:
        why, stays = damage
        if stays:  # a build could not replace it either: none is started
            note = f"compiled kernel cache damaged ({why}): {stays}; remove it to rebuild"
        else:
            note = (f"compiled kernel cache damaged ({why}): removed; "
                    f"{warm_up_in_background(*sp)}")
        _say(f"{note}; this run takes the Python loop")
        return note
    return warm_up_in_background(*sp)


_IN_BACKGROUND_BUILD = False  # this process is a background build (its lock is its own)
AWAIT_POLL_S = 0.25  # [s] how often a waiting run looks at another process's build lock


def _await_build(spec: KernelSpec | None = None) -> bool:
    """With ``wait``, where another live process holds this kernel's build lock (it builds
    it): say so once on stderr, then wait until the lock is gone (done, failed or killed; at
    most ``WARM_LOCK_S``). True where it waited; False where no other build runs."""
    if _IN_BACKGROUND_BUILD:
        return False
    lock = build_lock(spec)
    try:
        state, pid = _lock_state(lock)
    except OSError:
        return False
    if state != "building" or pid == os.getpid():
        return False
    who = f"another process ({pid})" if pid else "another process"
    _say(f"{who} is building the compiled step; waiting ({_log_words(spec)})")
    deadline = time.monotonic() + WARM_LOCK_S
    while state == "building" and time.monotonic() < deadline:
        time.sleep(AWAIT_POLL_S)
        try:
            state, _ = _lock_state(lock)
        except OSError:
            break
    return True


def _build_here(spec: KernelSpec | None = None) -> None:
    """With ``wait``: build the kernel in this process, saying so on stderr, holding its build
    lock meanwhile where it is free (other runs then say "another process is building" and,
    with ``wait``, wait for this one instead of building it too)."""
    lock = build_lock(spec)
    held = False
    if not _IN_BACKGROUND_BUILD:  # a background build's lock names it already
        with contextlib.suppress(OSError):
            os.makedirs(cache_dir(), exist_ok=True)
            held = _take_lock(lock)[0] == "taken"
        _say("building the compiled step in this process (once for this version of its "
             "code: about a minute)")
    try:
        build(True, *_sp(spec))
    finally:
        if held:
            with contextlib.suppress(OSError, _Damaged):
                words = (_read_untrusted(lock, 256, "the build lock") or b"").split()
                if words[:1] == [str(os.getpid()).encode()]:
                    os.unlink(lock)


def run_steps(prep: Prepared, view: Any, controller: Any, buf: Any, probe: Any, end: Any,
              engine_said: list[str]) -> None:
    """:func:`clfadapt.sim.engine_loop._steps` compiled (for a run :func:`unsupported`
    accepts and :func:`ready` found ready): the same rows, commits, stops and messages, and
    an actuator stage left as its own ``deliver`` would have left it."""
    steps, dt, limit = int(prep.ip[IP.steps]), float(prep.fp[FP.dt]), float(prep.fp[FP.limit])
    ip = prep.ip
    run = _load()
    ip[IP.stop_at] = buf.commit(0)
    ip[IP.i] = ip[IP.resume] = 0
    ip[IP.ndel] = 0
    try:
        _run(prep, view, controller, buf, probe, end, engine_said, run, steps, dt, limit)
    finally:  # however the run ends: the actuator stage holds what it delivered
        _absorb_actuator(prep)
        _absorb_supervisor(prep)
        _sync_encoders(prep)
        _sync_estimator(prep)
        _absorb_governor(prep)


def _absorb_governor(prep: Prepared) -> None:
    """The governed reference left as its own calls would have left it (its timing, its
    history and events: governor_compiled.absorb)."""
    if prep.gov is not None:
        from clfadapt.sim.governor_compiled import absorb

        absorb(*prep.gov)


def _run(prep: Prepared, view: Any, controller: Any, buf: Any, probe: Any, end: Any,
         engine_said: list[str], run: Any, steps: int, dt: float, limit: float) -> None:
    """:func:`run_steps`' loop over the kernel's returns."""
    from clfadapt.sim.buffers import divergence_message

    warnings = view.data.warning.number
    st, wl, masks, ip = prep.st, prep.wl, prep.masks, prep.ip
    pp_a, ip_a, fp_a = prep.pp.ctypes.data, ip.ctypes.data, prep.fp.ctypes.data
    track = prep.track
    while True:
        if track is not None and ip[IP.gov] == 0:  # the rows the kernel reads up to its
            i, stop = int(ip[IP.i]), int(ip[IP.stop_at])  # next stop (a commit due at or
            ahead = stop > i or (stop == i and ip[IP.resume] != 1)  # before a resumed row
            # is none: to the end; a governed reference's the kernel evaluates itself)
            _fill_reference(prep, i, min(stop, steps) if ahead else steps, dt)
        if ip[IP.sensed] == 1:  # likewise the noise (drawn once a sample, in order)
            i, stop = int(ip[IP.i]), int(ip[IP.stop_at])
            ahead = stop > i or (stop == i and ip[IP.resume] != 1)
            _fill_noise(prep, i, min(stop, steps) if ahead else steps)
        code = run(pp_a, ip_a, fp_a)
        i = int(ip[IP.i])
        t = end.t = i * dt
        view.last_cond = float(st[8])
        _flush_events(prep)
        if code == TOLD:
            _told(prep, i)
            ip[IP.resume] = 2
            continue
        if code == DECLARE:  # the supervisor's decision, in its own code; then the law
            _declare(prep, i)
            ip[IP.resume] = 2
            continue
        if code == GROW:  # the detector's polygons in wider slots; its check again
            _grow(prep)
            ip[IP.resume] = 3
            continue
        if code == FLUSH:
            ip[IP.resume] = 1
            continue
        if code == PAYLOAD:  # after the sample's row, before its hidden force
            _pick_up(prep)
            ip[IP.resume] = 1
            continue
        if code == COMMIT:
            end.samples = i + 1
            probe.sync(i + 1)
            if probe.cut(end, dt):
                return
            ip[IP.stop_at] = buf.commit(i + 1)
            ip[IP.resume] = 1
            continue
        if code == DONE:
            end.samples = steps + 1
            return
        if code == SENSE_FAIL:  # the encoders' kinematics raises it, in its own words
            end.samples = i
            _sync_encoders(prep)
            prep.sensor.measure(t, *st[4:8].tolist())
            raise RuntimeError(f"compiled step: the encoders at t = {t:.4f} s did not fail")
        if code == STATE_FAIL:  # the view raises it itself, in its own words
            end.samples = i
            view.state()
            raise RuntimeError(f"compiled step: state() at t = {t:.4f} s did not fail")
        if code == MODEL_FAIL:  # the controller model's view raises it, in its own words
            end.samples = i
            _sync_encoders(prep)
            _sync_estimator(prep)
            _model_data(prep)
            prep.model.nominal.state()
            raise RuntimeError(f"compiled step: the model at t = {t:.4f} s did not fail")
        x = st[4:8].copy()
        if code == DIVERGED:
            end.samples = i
            msg = divergence_message(x, t, limit) or (
                f"state diverged: |x| = {float(np.sqrt(x @ x)):.3g} > {limit:.3g} at "
                f"t = {t:.4f} s")
            end.stop("diverged", msg)
            return
        if code == LAW_FAIL:  # the reference raises it (det M = 0)
            end.samples = i
            _sync_encoders(prep)
            _sync_estimator(prep)
            _absorb_governor(prep)
            _model_data(prep)
            s = view.state() if prep.model is None else prep.model.nominal.state()
            r = (0.0,) * 6 if track is None else track.full(t)
            if not hasattr(controller, "track_floats"):  # a regulation peer: its singular
                controller(s, st[0:4].reshape(2, 2).copy())  # J^T J or M raises alike
            controller.track_floats(x[0] - r[0], x[1] - r[1], x[2] - r[2], x[3] - r[3],
                                    *r[2:], s.M.tolist(), s.J.tolist(), s.bias.tolist(),
                                    *st[0:4].tolist())
            raise RuntimeError(f"compiled step: the law at t = {t:.4f} s did not fail")
        if code == TAU_BAD:
            end.samples = i + 1
            end.stop("diverged", f"controller returned non-finite tau at t = {t:.4f} s")
            return
        if code == ENGINE_BAD:
            end.samples = i + 1
            new = warnings.astype(np.int64)
            t_bad = t
            if np.any((new != wl) * masks[1]):
                end.samples = i  # sample i is MuJoCo's reset state, not the run's
                t_bad = max(i - 1, 0) * dt  # the previous step made it (engine_loop.py)
            said = f" ({engine_said[-1]})" if engine_said else ""
            end.stop("diverged", f"MuJoCo found a bad state (NaN/Inf or huge qpos, qvel or "
                     f"qacc) in the step from t = {t_bad:.4f} s and reset it; stopped "
                     f"there{said}")
            return
        raise RuntimeError(f"compiled step: unknown code {code}")  # pragma: no cover


WARM_LOCK_S = 600.0  # a failed build is tried again after this; an older lock holds nothing
_LOCK_YOUNG_S = 10.0  # a lock without its pid yet (being written) holds for this long


def warm_up() -> float:
    """Compile the kernel into numba's cache now (a short run of the manipulator, compiled);
    returns the seconds it took."""
    from clfadapt.run.scenarios import Scenario, run_engine

    t0 = time.perf_counter()
    res = run_engine(Scenario(plant="manipulator", duration=0.002), compiled="wait")
    if res.meta.get("loop") != "compiled":
        raise RuntimeError(f"warm-up did not run compiled: {res.meta.get('loop')}")
    return time.perf_counter() - t0


def build_lock(spec: KernelSpec | None = None) -> str:
    """The background build's lock, one per cache folder: ``PID building`` while process PID
    builds (removed when it is done), ``PID failed`` after it failed (tried again after
    ``WARM_LOCK_S``)."""
    return os.path.join(cache_dir(), "build.lock" if spec is None else spec.lock)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    if os.name == "nt":  # pragma: no cover - os.kill(pid, 0) would send it CTRL_C_EVENT
        return True  # the lock's age decides there
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except OSError:  # pragma: no cover
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[-1].split()[:1] != [b"Z"]
    except (OSError, IndexError):  # no /proc (macOS): kill's answer
        return True


def _lock_state(lock: str) -> tuple[str, int]:
    """(state, pid) of the lock: ("free", 0) where there is none or it holds nothing any more
    (its process is gone, it is older than ``WARM_LOCK_S``, unreadable and not young), else
    ("building", pid) or ("failed", pid); OSError where something not a regular file is in
    its place."""
    try:
        st = os.lstat(lock)
    except FileNotFoundError:
        return "free", 0
    if not stat.S_ISREG(st.st_mode):
        raise IsADirectoryError(f"{lock} is {_kind(st.st_mode)}, not a lock file")
    age = time.time() - st.st_mtime
    try:
        raw = _read_untrusted(lock, 256, "the build lock") or b""
    except _Damaged:
        raw = b""
    words = raw.decode("ascii", "replace").split()
    if len(words) != 2 or not words[0].isdigit() or words[1] not in ("building", "failed"):
        return ("building", 0) if 0 <= age < _LOCK_YOUNG_S else ("free", 0)
    pid, state = int(words[0]), words[1]
    if not 0 <= age < WARM_LOCK_S:
        return "free", 0
    if state == "building" and not _alive(pid):  # killed: its lock holds nothing
        return "free", 0
    return state, pid


def _write_lock(lock: str, pid: int, state: str, *, exclusive: bool) -> bool:
    """``PID STATE`` into the lock: created only where there is none (``exclusive``; False
    where one is there), else replaced atomically."""
    data = f"{pid} {state}\n".encode()
    if exclusive:
        try:
            fd = os.open(lock, _O_WRITE | os.O_EXCL, 0o644)
        except FileExistsError:
            return False
        try:
            os.write(fd, data)
        finally:
            os.close(fd)
        return True
    tmp = _write_durably(lock, data)
    try:
        os.replace(tmp, lock)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return True


def _take_lock(lock: str) -> tuple[str, int]:
    """("taken", 0) where this process now holds the lock, else the state that holds it."""
    for _ in range(3):
        if _write_lock(lock, os.getpid(), "building", exclusive=True):
            return "taken", 0
        state, pid = _lock_state(lock)
        if state != "free":
            return state, pid
        with contextlib.suppress(FileNotFoundError):  # a stale lock: taken over
            os.unlink(lock)
    return "building", 0  # pragma: no cover - three others took it in between


def _log_name(spec: KernelSpec | None) -> str:
    return "build.log" if spec is None else spec.log


def _open_log(spec: KernelSpec | None = None) -> int | None:
    """build.log, truncated, for the build's stderr (never through a link, never a FIFO);
    None where it cannot be written."""
    path = os.path.join(cache_dir(), _log_name(spec))
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            return None
    except FileNotFoundError:
        pass
    except OSError:
        return None
    try:
        return os.open(path, _O_WRITE | getattr(os, "O_NONBLOCK", 0), 0o644)
    except OSError:
        return None


def _log_words(spec: KernelSpec | None = None) -> str:
    path = os.path.join(cache_dir(), _log_name(spec))
    try:
        return f"log {path}" if stat.S_ISREG(os.lstat(path).st_mode) else "no log"
    except OSError:
        return "no log"


def warm_up_in_background(spec: KernelSpec | None = None) -> str:
    """Start :func:`warm_up` in a detached process where no build holds this cache folder's
    :func:`build_lock`, ``$CLFADAPT_NO_BUILD`` is unset and the folder can be written;
    returns what happens, in the words of ``meta["loop"]``'s note: "being built" only where
    a build runs."""
    if os.environ.get("CLFADAPT_NO_BUILD"):
        return ("the compiled step is disabled: no kernel is built here and "
                "CLFADAPT_NO_BUILD is set")
    folder = cache_dir()
    lock = build_lock(spec)
    try:
        os.makedirs(folder, exist_ok=True)
        state, pid = _take_lock(lock)
    except OSError as exc:
        return (f"the compiled step cannot be built: the cache folder {folder} cannot be "
                f"written ({exc.strerror or exc})")
    if state == "building":  # not by this process: "being built" is said by the one that is
        who = f"another process ({pid})" if pid else "another process"
        return (f"{who} is building the compiled step for the next runs; this run takes the "
                f"Python loop; {_log_words(spec)}")
    if state == "failed":
        return (f"the compiled step's last build failed ({_log_words(spec)}); it is tried again "
                f"{WARM_LOCK_S / 60:.0f} min after")
    log = _open_log(spec)
    code = ("import sys; from clfadapt.sim.compiled import _build_in_background; "
            "sys.exit(_build_in_background(*sys.argv[1:2], int(sys.argv[2]), *sys.argv[3:]))")
    extra = [] if spec is None else [spec.warm]
    try:
        child = _spawn([sys.executable, "-c", code, lock, str(os.getpid()), *extra], log)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        return f"the compiled step cannot be built: its build did not start ({exc})"
    finally:
        if log is not None:
            os.close(log)
    try:  # the lock now names the build, which outlives this process
        _write_lock(lock, child.pid, "building", exclusive=False)
    except OSError:  # pragma: no cover - written a moment ago
        pass
    where = (f"log {os.path.join(folder, _log_name(spec))}" if log is not None
             else "its log cannot be written")
    return f"the compiled step is being built for the next runs; {where}"


def _spawn(argv: list[str], log: int | None) -> Any:
    """The build's detached process (its stderr into ``log``), in the cache folder: it
    outlives the run that starts it, and that run's folder may be removed before the build
    ends (a test's temporary folder); numba's compiler calls ``os.getcwd()`` (``relpath``),
    which then fails, and the build with it."""
    folder = cache_dir()
    # the package this process runs, first on the child's path (its cwd no longer supplies
    # it), unless it is installed in a site folder (on the path anyway, after the stdlib)
    import site

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sites = {os.path.realpath(p) for p in (*site.getsitepackages(), site.getusersitepackages())}
    env = dict(os.environ)
    if os.path.realpath(root) not in sites:
        path = env.get("PYTHONPATH")
        env["PYTHONPATH"] = root if not path else root + os.pathsep + path
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL if log is None else log,
                            start_new_session=True, close_fds=True, env=env,
                            cwd=folder if os.path.isdir(folder) else os.sep)


def _build_in_background(lock: str, parent: int, warm: str = "") -> int:
    """The background build's process: :func:`warm_up`, then its lock removed; where it
    fails, the traceback on stderr (build.log) and the lock marked failed. The lock is only
    touched while it is this build's (this pid, or the parent's before it wrote this one)."""
    import traceback

    def ours() -> bool:
        try:
            words = (_read_untrusted(lock, 256, "the build lock") or b"").split()
        except _Damaged:
            return False
        return bool(words) and words[0] in (str(os.getpid()).encode(), str(parent).encode())

    global _IN_BACKGROUND_BUILD
    was, _IN_BACKGROUND_BUILD = _IN_BACKGROUND_BUILD, True
    try:
        if warm:  # another kernel's warm-up, "module:function"
            import importlib

            mod, fn = warm.split(":")
            getattr(importlib.import_module(mod), fn)()
        else:
            warm_up()
    except BaseException:
        traceback.print_exc()
        if ours():
            with contextlib.suppress(OSError):
                _write_lock(lock, os.getpid(), "failed", exclusive=False)
        return 1
    finally:  # called in a process that goes on (a test): its later builds wait again
        _IN_BACKGROUND_BUILD = was
    if ours():
        with contextlib.suppress(OSError):
            os.unlink(lock)
    return 0


def build_log() -> str:
    """Where the background build writes what went wrong (empty when it went well)."""
    d = cache_dir()
    os.makedirs(d, exist_ok=True)
    return os.path.join(d, "build.log")
