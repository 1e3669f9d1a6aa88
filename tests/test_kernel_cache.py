"""Issue 27, items 1 and 12: the compiled kernel's cache is untrusted input, and the build's
state is told as it is.

A damaged ``kernel-KEY.o`` or ``kernel-KEY.json`` (empty, truncated, random bytes, one flipped
byte, a FIFO, a directory, a link, a .json of the wrong shape) is never loaded: the run takes
the Python loop with a one-line note, gives the Python loop's numbers, removes the bad files,
and the next run after the rebuild is compiled again. Each case runs ``sims/paper.py`` in a
subprocess (a bad load would be a segfault, a FIFO a hang) on a copy of a kernel built once
into a temporary ``CLFADAPT_CACHE_DIR``.

The background build's lock (one per cache folder, holding the builder's pid): "being built"
only where this run starts the build; "another process is building it" where one runs
(and, waiting for the kernel, waiting for that build rather than building it twice); not
with ``CLFADAPT_NO_BUILD``, not for a lock whose process is gone (taken over), not for
another folder's build, and no ``build.log`` named where the cache cannot be written. These
run in-process with the build's process faked.
"""

from __future__ import annotations

import hashlib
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
    assert "being built" not in note and "CLFADAPT_NO_BUILD is set" in note, note
    said = p.stderr.splitlines()  # one line on stderr, as the summary's loop row
    assert len(said) == 1 and said[0].startswith("clfadapt: note: compiled kernel cache "
                                                 "damaged ("), p.stderr
    assert why in said[0] and said[0].endswith("this run takes the Python loop"), said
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
    assert ": removed; the compiled step is being built for the next runs" in _loop(p.stdout)
    assert len(p.stderr.splitlines()) == 1, p.stderr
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


def test_waiting_for_the_kernel_replaces_a_damaged_one_at_once(
        built: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    """``compiled="wait"`` (the sweep's --batch parent): removed, rebuilt, loaded, said."""
    pristine, _ = built
    cache = tmp_path / "cache"
    shutil.copytree(pristine, cache)
    obj, _ = _files(cache)
    good = obj.read_bytes()
    _flip(obj)
    p = subprocess.run([sys.executable, "-c",
                        "from clfadapt.sim import compiled; print(compiled.ready(wait=True))"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=_env(cache))
    assert p.returncode == 0 and p.stdout == "None\n", p.stdout + p.stderr
    assert p.stderr == ("clfadapt: note: building the compiled step in this process (once for "
                        "this version of its code: about a minute)\n"
                        "clfadapt: note: compiled kernel cache damaged (digest mismatch): "
                        "removed and rebuilt\n")
    # rebuilt: a valid kernel again (numba's objects need not be byte-identical from one
    # build to the next: numba 0.60 embeds a build-specific name), recorded with its digest
    _, meta = _files(cache)
    new = obj.read_bytes()
    m = json.loads(meta.read_text())
    assert new != b"" and hashlib.sha256(new).hexdigest() == m["sha256"]
    assert m["size"] == len(new) and len(good) > 0
    assert not (cache / "build.lock").exists()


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
    assert not (cache / "build.lock").exists()
    assert len(p.stderr.splitlines()) == 1 and "cannot be removed" in p.stderr, p.stderr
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


# == issue 27, item 12: the build's state, told as it is ==========================================


@pytest.fixture
def spawned(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """An empty cache folder in ``tmp_path/cache``, no kernel loaded, and the build's process
    faked (its argv recorded; its pid this live process's parent's)."""
    from clfadapt.sim import compiled

    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("CLFADAPT_NO_BUILD", raising=False)
    monkeypatch.setattr(compiled, "_LOADED", [])
    started: list[list[str]] = []

    class Child:
        def __init__(self, argv: list[str], log: int | None) -> None:
            started.append(argv)
            self.pid = os.getppid()  # alive while the tests run

    monkeypatch.setattr(compiled, "_spawn", Child)
    return started


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _lock_words() -> list[str]:
    from clfadapt.sim import compiled

    return Path(compiled.build_lock()).read_text().split()


def test_no_build_says_the_compiled_step_is_disabled(
        spawned: list[list[str]], monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.sim import compiled

    monkeypatch.setenv("CLFADAPT_NO_BUILD", "1")
    note = compiled.ready(wait=False)
    assert note is not None and "disabled" in note and "CLFADAPT_NO_BUILD" in note, note
    assert "being built" not in note and "build.log" not in note
    assert spawned == [] and not os.path.lexists(compiled.build_lock())


def test_a_build_starts_and_its_lock_names_it(spawned: list[list[str]]) -> None:
    from clfadapt.sim import compiled

    note = compiled.ready(wait=False)
    assert note == ("the compiled step is being built for the next runs; log "
                    + os.path.join(compiled.cache_dir(), "build.log"))
    assert len(spawned) == 1 and os.path.isfile(os.path.join(compiled.cache_dir(), "build.log"))
    assert _lock_words() == [str(os.getppid()), "building"]  # the build's pid, not ours
    assert os.path.dirname(compiled.build_lock()) == compiled.cache_dir()
    again = compiled.ready(wait=False)  # that build still runs: none is started twice
    assert again is not None and again.startswith(  # another process builds it: not "being
        f"another process ({os.getppid()}) is building the compiled step for the next runs; "
        "this run takes the Python loop; log "), again  # built" by this one (issue 25)
    assert "being built" not in again
    assert len(spawned) == 1


def test_a_killed_builds_lock_is_taken_over(spawned: list[list[str]]) -> None:
    from clfadapt.sim import compiled

    os.makedirs(compiled.cache_dir())
    Path(compiled.build_lock()).write_text(f"{_dead_pid()} building\n")  # fresh, its pid gone
    note = compiled.ready(wait=False)
    assert note is not None and note.startswith("the compiled step is being built"), note
    assert len(spawned) == 1 and _lock_words() == [str(os.getppid()), "building"]


def test_waiting_for_the_kernel_waits_for_another_processs_build(
        spawned: list[list[str]], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25: a run that waits for the kernel (a sweep's --batch) while another process
    builds it says so and waits for that build, then loads its kernel: it neither builds it a
    second time nor says "being built" (bug: it built it again, saying nothing)."""
    import threading

    from clfadapt.sim import compiled

    os.makedirs(compiled.cache_dir())
    lock = Path(compiled.build_lock())
    lock.write_text(f"{os.getppid()} building\n")  # a live process's build, and its log
    Path(compiled.cache_dir(), "build.log").write_text("")
    kernel = object()
    built: list[int] = []
    monkeypatch.setattr(compiled, "_load", lambda *a: None if lock.exists() else kernel)
    monkeypatch.setattr(compiled, "build", lambda *a, **k: built.append(1))
    monkeypatch.setattr(compiled, "AWAIT_POLL_S", 0.02)
    t = threading.Timer(0.3, lock.unlink)  # that build ends
    t.start()
    t0 = time.monotonic()
    try:
        assert compiled.ready(wait=True) is None
    finally:
        t.join()
    assert time.monotonic() - t0 >= 0.25 and built == [] and spawned == []
    err = capsys.readouterr().err
    assert err == (f"clfadapt: note: another process ({os.getppid()}) is building the compiled "
                   f"step; waiting (log {os.path.join(compiled.cache_dir(), 'build.log')})\n")


def test_waiting_with_no_build_running_builds_here_and_says_so(
        spawned: list[list[str]], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 25: with nothing built and no build running, a run that waits builds the kernel
    in its own process, says so on stderr, and holds the build lock meanwhile (another run
    then says "another process is building it"), removed after."""
    from clfadapt.sim import compiled

    seen: list[list[str]] = []
    loaded: list[object] = []

    def build(*a: object, **k: object) -> None:
        seen.append(_lock_words())
        loaded.append(object())

    monkeypatch.setattr(compiled, "_load", lambda *a: loaded[0] if loaded else None)
    monkeypatch.setattr(compiled, "build", build)
    assert compiled.ready(wait=True) is None
    assert seen == [[str(os.getpid()), "building"]] and spawned == []
    assert not os.path.lexists(compiled.build_lock())
    err = capsys.readouterr().err
    assert err.startswith("clfadapt: note: building the compiled step in this process"), err
    assert "another process" not in err


def test_a_background_build_does_not_wait_for_its_own_lock(
        spawned: list[list[str]], monkeypatch: pytest.MonkeyPatch) -> None:
    """The background build's own warm-up waits for the kernel while its lock (in its
    parent's name at first) says a build runs: it is that build, and must not wait for
    itself."""
    from clfadapt.sim import compiled

    os.makedirs(compiled.cache_dir())
    Path(compiled.build_lock()).write_text(f"{os.getppid()} building\n")
    loaded: list[object] = []
    monkeypatch.setattr(compiled, "_load", lambda *a: loaded[0] if loaded else None)
    monkeypatch.setattr(compiled, "build", lambda *a, **k: loaded.append(object()))
    monkeypatch.setattr(compiled, "WARM_LOCK_S", 30.0)
    monkeypatch.setattr(compiled, "_IN_BACKGROUND_BUILD", True)
    t0 = time.monotonic()
    assert compiled.ready(wait=True) is None
    assert time.monotonic() - t0 < 5.0 and len(loaded) == 1
    assert _lock_words() == [str(os.getppid()), "building"]  # its lock, left to it


@pytest.mark.parametrize("body, young, held", [
    ("", True, True),  # being written: holds a moment
    ("", False, False),
    ("garbage \xff\n", False, False),
    ("12 building extra\n", False, False),
    ("{live} building\n", False, True),
    ("{live} building\n", None, False),  # older than WARM_LOCK_S: whoever that pid is now
    ("{live} failed\n", False, True),
    ("{live} failed\n", None, False),  # a failed build is tried again after WARM_LOCK_S
])
def test_what_a_lock_holds(spawned: list[list[str]], body: str, young: bool | None,
                           held: bool) -> None:
    from clfadapt.sim import compiled

    os.makedirs(compiled.cache_dir())
    lock = compiled.build_lock()
    Path(lock).write_text(body.format(live=os.getpid()))
    if not young:
        age = compiled.WARM_LOCK_S + 5 if young is None else compiled._LOCK_YOUNG_S + 5
        os.utime(lock, (time.time() - age, time.time() - age))
    note = compiled.ready(wait=False)
    assert note is not None
    assert (spawned == []) is held, note
    if "failed" in body and held:
        assert "last build failed" in note and "being built" not in note, note


def test_the_lock_is_per_cache_folder(spawned: list[list[str]], tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.sim import compiled

    other = tmp_path / "other"
    other.mkdir()
    (other / "build.lock").write_text(f"{os.getpid()} building\n")  # a build there runs
    note = compiled.ready(wait=False)  # does not hold this folder's
    assert note is not None and note.startswith("the compiled step is being built"), note
    assert len(spawned) == 1 and (tmp_path / "cache" / "build.lock").is_file()
    assert (other / "build.lock").read_text() == f"{os.getpid()} building\n"
    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(other))
    assert f"another process ({os.getpid()}) is building" in (compiled.ready(wait=False) or "")
    assert len(spawned) == 1


def test_an_unwritable_cache_names_no_log(spawned: list[list[str]], tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.sim import compiled

    (tmp_path / "file").write_text("not a folder\n")  # root writes any folder: a file's child
    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(tmp_path / "file" / "cache"))
    note = compiled.ready(wait=False)
    assert note is not None and note.startswith("the compiled step cannot be built: the cache "
                                                "folder "), note
    assert "being built" not in note and "build.log" not in note and spawned == []


def test_a_lock_that_is_not_a_file_is_refused(spawned: list[list[str]]) -> None:
    from clfadapt.sim import compiled

    os.makedirs(compiled.build_lock())
    note = compiled.ready(wait=False)
    assert note is not None and "cannot be built" in note and "a directory" in note, note
    assert spawned == []


@pytest.mark.parametrize("fails", [False, True])
def test_the_build_process_clears_its_lock_or_marks_it_failed(
        spawned: list[list[str]], monkeypatch: pytest.MonkeyPatch, fails: bool,
        capsys: pytest.CaptureFixture[str]) -> None:
    from clfadapt.sim import compiled

    def warm_up() -> float:
        if fails:
            raise RuntimeError("no compiler today")
        return 0.0

    monkeypatch.setattr(compiled, "warm_up", warm_up)
    monkeypatch.setattr(compiled, "_IN_BACKGROUND_BUILD", False)
    os.makedirs(compiled.cache_dir())
    lock = Path(compiled.build_lock())
    lock.write_text("1 building\n")  # the parent's (pid 1), before it wrote the build's
    assert compiled._build_in_background(str(lock), 1) == int(fails)
    if fails:
        assert lock.read_text() == f"{os.getpid()} failed\n"
        assert "no compiler today" in capsys.readouterr().err  # into build.log
        note = compiled.ready(wait=False)
        assert note is not None and "last build failed" in note and spawned == [], note
    else:
        assert not lock.exists()
    lock.write_text("7 building\n")  # another build's: left alone
    compiled._build_in_background(str(lock), 1)
    assert lock.read_text() == "7 building\n"
    # the process goes on (here, pytest's): its later runs wait for another build again
    # (left True, the docs' settle-kernel test failed after this one in the same worker)
    assert compiled._IN_BACKGROUND_BUILD is False


_EDITED_AFTER_IMPORT = r"""
import json, os, sys
from clfadapt.sim import compiled, compiled_kernel
kernel = compiled_kernel.__file__
before = compiled._fingerprint()["sources"]
with open(kernel, "a") as fh:  # the file edited after this process imported it
    fh.write("\n# edited\n")
compiled_kernel.build = lambda: (b"object code", "kernel", [])  # the build this process runs
compiled.build(write=True)
(meta,) = [f for f in os.listdir(os.environ["CLFADAPT_CACHE_DIR"]) if f.endswith(".json")]
with open(os.path.join(os.environ["CLFADAPT_CACHE_DIR"], meta)) as fh:
    filed = json.load(fh)["sources"]
print(json.dumps({"before": before, "after": compiled._fingerprint()["sources"],
                  "filed": filed}))
"""


def test_the_key_is_of_the_code_imported_not_of_the_file_edited_since(tmp_path: Path) -> None:
    """Round 3's noticed flaw: a process that imported the kernel's sources, whose files were
    then edited, hashed the edited files and so filed the object code of the old sources under
    the new sources' key (a later process would load code that is not its own). The key is now
    of the digests each source module took of itself at import: the process files its build
    under its own code's key, and a fresh process (which imports the edited file) gets another."""
    pkg = tmp_path / "src"
    shutil.copytree(ROOT / "clfadapt", pkg / "clfadapt",
                    ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    env = {**_env(cache), "PYTHONPATH": str(pkg)}
    # (a fresh copy of the sources: numba compiles the kernel module's eager functions again
    # at import, 27 s of CPU; .ci/run's load once took it past a 120-s limit)
    p = subprocess.run([sys.executable, "-c", _EDITED_AFTER_IMPORT], capture_output=True,
                       text=True, timeout=900, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    seen = json.loads(p.stdout.strip().splitlines()[-1])
    assert seen["after"] == seen["before"] == seen["filed"]
    fresh = subprocess.run([sys.executable, "-c", "from clfadapt.sim import compiled; "
                            "print(compiled._fingerprint()['sources'])"],
                           capture_output=True, text=True, timeout=900, cwd=tmp_path, env=env)
    assert fresh.returncode == 0, fresh.stderr
    assert fresh.stdout.strip() != seen["filed"]  # the edited file is another kernel's key
    mod = pkg / "clfadapt" / "sim" / "compiled_kernel.py"
    assert hashlib.sha256(mod.read_bytes()).hexdigest() != hashlib.sha256(
        (ROOT / "clfadapt" / "sim" / "compiled_kernel.py").read_bytes()).hexdigest()


def test_each_kernel_source_module_holds_the_digest_of_its_file() -> None:
    import importlib

    from clfadapt.sim import arm_compiled, compiled

    for rel in {*compiled.KERNEL_SOURCES, *arm_compiled.SPEC.sources}:
        mod = importlib.import_module(compiled._module_of(rel))
        assert mod.SOURCE_SHA256 == hashlib.sha256(Path(mod.__file__).read_bytes()).hexdigest()
        assert compiled._source_sha256(rel) == mod.SOURCE_SHA256


_FROM_A_REMOVED_FOLDER = r"""
import os, sys, tempfile
d = tempfile.mkdtemp()
os.chdir(d)
from clfadapt.sim import compiled
print(compiled.warm_up_in_background())
os.rmdir(d)  # the run's folder is gone before its build ends (a test's temporary folder)
"""


def test_a_build_started_from_a_folder_removed_since_succeeds(tmp_path: Path) -> None:
    """Found this round: a background build inherited the cwd of the run that started it;
    docs snippets and tests run from a temporary folder removed at once, and numba's compiler
    calls os.getcwd() (relpath), so the build failed ("[Errno 2] No such file or directory")
    and every run said "the compiled step's last build failed" for 10 min. The build runs in
    the cache folder, with the package it was started from first on its path."""
    cache = tmp_path / "cache"
    p = subprocess.run([sys.executable, "-c", _FROM_A_REMOVED_FOLDER], capture_output=True,
                       text=True, timeout=60, cwd=ROOT, env=_env(cache))
    assert p.returncode == 0, p.stderr
    assert "being built" in p.stdout
    lock = cache / "build.lock"
    t0 = time.monotonic()
    while lock.exists() and b"failed" not in lock.read_bytes() and time.monotonic() - t0 < 400:
        time.sleep(0.5)
    log = (cache / "build.log").read_text() if (cache / "build.log").exists() else ""
    assert not lock.exists(), f"{lock.read_text()}: {log[-600:]}"
    assert log == "" and len(list(cache.glob("kernel-*.o"))) == 1
