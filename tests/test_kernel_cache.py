"""Issue 27, item 1: the compiled kernel's cache is untrusted input.

A damaged ``kernel-KEY.o`` or ``kernel-KEY.json`` (empty, truncated, random bytes, one flipped
byte, a FIFO, a directory, a link, a .json of the wrong shape) is never loaded: the run takes
the Python loop with a one-line note, gives the Python loop's numbers, removes the bad files,
and the next run after the rebuild is compiled again. Each case runs ``sims/paper.py`` in a
subprocess (a bad load would be a segfault, a FIFO a hang) on a copy of a kernel built once
into a temporary ``CLFADAPT_CACHE_DIR``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "sims" / "paper.py"
RUN = ("--plant", "manipulator", "--duration", "0.3", "--no-record")


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("CLFADAPT_NO_BUILD", "CLFADAPT_COMPILED")}
    return {**env, "CLFADAPT_CACHE_DIR": str(cache), **extra}


def _paper(cache: Path, npz: Path, **extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(PAPER), *RUN, "--npz", str(npz)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env=_env(cache, **extra))


def _loop(out: str) -> str:
    rows = [ln.split(None, 1)[1] for ln in out.splitlines() if ln.strip().startswith("loop ")]
    assert len(rows) == 1, out
    return rows[0]


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if k != "meta"}


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """(a cache folder with the kernel built, the Python loop's arrays of RUN)."""
    cache = tmp_path_factory.mktemp("kernel-cache")
    p = subprocess.run([sys.executable, "-c",
                        "from clfadapt.sim import compiled; import sys; "
                        "why = compiled.available() or compiled.ready(wait=True); "
                        "print(why or ''); sys.exit(0 if why is None else 3)"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=_env(cache))
    if p.returncode == 3:
        pytest.skip(f"no compiled step here: {p.stdout.strip()}")
    assert p.returncode == 0, p.stderr
    ref = tmp_path_factory.mktemp("ref") / "ref.npz"
    q = _paper(cache, ref, CLFADAPT_COMPILED="0")
    assert q.returncode == 0, q.stderr
    return cache, _arrays(ref)


def _files(cache: Path) -> tuple[Path, Path]:
    (obj,) = cache.glob("kernel-*.o")
    return obj, obj.with_suffix(".json")


def _flip(p: Path) -> None:
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x01
    p.write_bytes(bytes(b))


def _meta(edit: Callable[[dict], object]) -> Callable[[Path, Path], None]:
    def damage(obj: Path, meta: Path) -> None:
        m = json.loads(meta.read_text())
        edit(m)
        meta.write_text(json.dumps(m))
    return damage


def _to_link(obj: Path, meta: Path) -> None:
    real = obj.with_name("elsewhere.o")
    obj.rename(real)
    obj.symlink_to(real)


DAMAGE: dict[str, tuple[Callable[[Path, Path], None], str]] = {
    "empty": (lambda o, m: o.write_bytes(b""), "size mismatch: 0 bytes"),
    "truncated": (lambda o, m: o.write_bytes(o.read_bytes()[:5000]), "size mismatch: 5000"),
    "random": (lambda o, m: o.write_bytes(os.urandom(o.stat().st_size)), "digest mismatch"),
    "flipped-byte": (lambda o, m: _flip(o), "digest mismatch"),
    "fifo": (lambda o, m: (o.unlink(), os.mkfifo(o)), "the kernel is a FIFO"),
    "directory": (lambda o, m: (o.unlink(), o.mkdir()), "the kernel is a directory"),
    "link": (_to_link, "the kernel is a symbolic link"),
    "missing": (lambda o, m: o.unlink(), "the kernel is missing"),
    "json-fifo": (lambda o, m: (m.unlink(), os.mkfifo(m)), "its .json is a FIFO"),
    "json-garbage": (lambda o, m: m.write_bytes(b"\xff{["), "its .json is not valid JSON"),
    "json-deep": (lambda o, m: m.write_text("[" * 100000), "its .json is not valid JSON"),
    "json-list": (lambda o, m: m.write_text("[1, 2]"), "its .json is a list, not an object"),
    "json-string": (lambda o, m: m.write_text('"kernel"'), "its .json is a str"),
    "json-null-name": (_meta(lambda d: d.update(name=None)), "no valid 'name'"),
    "json-no-digest": (_meta(lambda d: d.pop("sha256")), "no valid 'sha256'"),
    "json-declared-ints": (_meta(lambda d: d.update(declared=[1])), "no valid 'declared'"),
    "json-other-cpu": (_meta(lambda d: d.update(cpu="i386")), "written for another cpu"),
    "json-other-key": (_meta(lambda d: d.update(key="0" * 24)), "written for another key"),
    "json-other-numba": (_meta(lambda d: d.update(numba="0.1")), "for another numba"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_kernel_is_refused_removed_and_the_python_loop_runs(
        built: tuple[Path, dict[str, np.ndarray]], tmp_path: Path, case: str) -> None:
    pristine, ref = built
    cache = tmp_path / "cache"
    shutil.copytree(pristine, cache)
    obj, meta = _files(cache)
    damage, why = DAMAGE[case]
    damage(obj, meta)
    p = _paper(cache, tmp_path / "run.npz", CLFADAPT_NO_BUILD="1")  # a FIFO: timeout=120
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    note = _loop(p.stdout)
    assert note.startswith("python (compiled kernel cache damaged ("), note
    assert why in note and ": removed;" in note, note
    assert _same(_arrays(tmp_path / "run.npz"), ref)  # the Python loop's numbers, exactly
    assert not os.path.lexists(obj) and not os.path.lexists(meta)
    if case == "link":
        assert obj.with_name("elsewhere.o").exists()  # the link goes, not what it names


@pytest.mark.parametrize("case", ["flipped-byte", "fifo"])
def test_the_next_run_after_the_rebuild_is_compiled(
        built: tuple[Path, dict[str, np.ndarray]], tmp_path: Path, case: str) -> None:
    pristine, ref = built
    cache = tmp_path / "cache"
    shutil.copytree(pristine, cache)
    obj, meta = _files(cache)
    DAMAGE[case][0](obj, meta)
    p = _paper(cache, tmp_path / "run.npz")  # the background build starts
    assert p.returncode == 0, p.stderr
    assert "being rebuilt for the next runs" in _loop(p.stdout)
    assert _same(_arrays(tmp_path / "run.npz"), ref)
    deadline = time.time() + 240
    while time.time() < deadline and not (meta.is_file() and obj.is_file()
                                          and not (cache / "build.lock").exists()):
        time.sleep(0.5)
    assert meta.is_file(), (cache / "build.log").read_text()
    q = _paper(cache, tmp_path / "next.npz")
    assert q.returncode == 0, q.stderr
    assert _loop(q.stdout) == "compiled"
    got = _arrays(tmp_path / "next.npz")
    assert got.keys() == ref.keys()
    for k in ref:
        if ref[k].dtype.kind == "f":
            np.testing.assert_allclose(got[k], ref[k], rtol=1e-9, atol=1e-12)
        else:
            assert np.array_equal(got[k], ref[k]), k


def test_a_directory_that_cannot_be_removed_is_named(
        built: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    pristine, ref = built
    cache = tmp_path / "cache"
    shutil.copytree(pristine, cache)
    obj, _ = _files(cache)
    obj.unlink()
    obj.mkdir()
    (obj / "keep").write_text("a user's file\n")
    p = _paper(cache, tmp_path / "run.npz")
    assert p.returncode == 0, p.stderr
    note = _loop(p.stdout)
    assert "the kernel is a directory" in note and "cannot be removed" in note, note
    assert "being" not in note  # no build can replace it: none is said to run
    assert (obj / "keep").exists()
    assert _same(_arrays(tmp_path / "run.npz"), ref)


def test_build_fsyncs_each_file_before_the_rename_and_the_folder_after(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.sim import compiled, compiled_kernel

    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compiled_kernel, "build", lambda: (b"\x7fELF-object", "k", ["sin"]))
    events: list[tuple[str, str]] = []
    fds: dict[int, str] = {}
    real_open, real_fsync, real_replace = os.open, os.fsync, os.replace

    def spy_open(path: str, flags: int, *a: int) -> int:
        fd = real_open(path, flags, *a)
        fds[fd] = os.path.basename(path)
        return fd

    monkeypatch.setattr(os, "open", spy_open)
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append(("fsync", fds.get(fd, "?"))),
                                                 real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append(
        ("replace", os.path.basename(b))), real_replace(a, b))[1])
    compiled.build()
    obj, meta = (os.path.basename(p) for p in compiled._paths())
    kinds = [e for e, _ in events]
    assert kinds == ["fsync", "fsync", "replace", "replace", "fsync"], events
    assert events[0][1].startswith(obj) and events[1][1].startswith(meta)
    assert events[2:4] == [("replace", obj), ("replace", meta)]
    assert events[4][1] == os.path.basename(str(tmp_path))
    m = json.loads((tmp_path / meta).read_text())
    assert m["size"] == len(b"\x7fELF-object") and len(m["sha256"]) == 64
    assert not list(tmp_path.glob("*.tmp"))
