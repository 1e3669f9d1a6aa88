"""Issue 28, outputs and recordings: the files made beside an output in the preflight, the
space check when several outputs share a file system, and the room kept for the footer of
a long recording. Each against a hand computation or a measured file, not the code's
own formula."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io import outputs as O
from clfadapt.io.outputs import OutputError, check_output, check_space


# ------------------------------------------------------------------ links beside an output
@pytest.mark.parametrize("aux", [".partial", ".lock"])
@pytest.mark.parametrize("target", ["regular", "dangling", "folder"])
def test_a_link_beside_an_output_is_refused_whatever_it_names(
        tmp_path: Path, aux: str, target: str) -> None:
    """A link is refused as a link, whether it names a regular file (following it would
    see a regular file), nothing, or a folder; and the file it names is untouched."""
    out = tmp_path / "x.rrd"
    named = tmp_path / "named"
    if target == "regular":
        named.write_text("keep\n")
    elif target == "folder":
        named.mkdir()
    (tmp_path / f"x.rrd{aux}").symlink_to(named)
    with pytest.raises(OutputError, match=rf"x\.rrd{aux}.* is a symbolic link"):
        check_output(out, "--out", ".rrd")
    if target == "regular":
        assert named.read_text() == "keep\n"


@pytest.mark.parametrize("aux", [".partial", ".lock"])
def test_a_folder_or_fifo_beside_an_output_is_refused(tmp_path: Path, aux: str) -> None:
    out = tmp_path / "x.rrd"
    side = tmp_path / f"x.rrd{aux}"
    side.mkdir()
    with pytest.raises(OutputError, match=rf"x\.rrd{aux} is a directory"):
        check_output(out, "--out", ".rrd")
    side.rmdir()
    os.mkfifo(side)
    with pytest.raises(OutputError, match=rf"x\.rrd{aux} is not a regular file"):
        check_output(out, "--out", ".rrd")


@pytest.mark.parametrize("aux", [".partial", ".lock"])
def test_a_stale_regular_file_beside_an_output_passes(tmp_path: Path, aux: str) -> None:
    """A killed run leaves a plain ``.partial`` or ``.lock``: that is taken over, not refused."""
    (tmp_path / f"x.rrd{aux}").write_text("12345\n")
    check_output(tmp_path / "x.rrd", "--out", ".rrd")


# ------------------------------------------------------------------ the space check
def _fs_pair(tmp_path: Path) -> tuple[Path, Path]:
    """Two folders on two file systems: tmp_path's and /proc's (only stat-ed here)."""
    other = Path("/proc")
    assert os.stat(other).st_dev != os.stat(tmp_path).st_dev
    return tmp_path, other


def test_outputs_on_one_file_system_add_up(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """600 + 600 bytes where 1000 are free: each fits, both do not. The message names both
    and the sum (1.2 kB)."""
    monkeypatch.setattr(O, "free_bytes", lambda p: 1000)
    check_space([("the recording", tmp_path / "a.rrd", 600.0)])
    check_space([("the npz", tmp_path / "a.npz", 600.0)])
    with pytest.raises(OutputError, match=r"^the recording and the npz need about 1\.2 kB on"):
        check_space([("the recording", tmp_path / "a.rrd", 600.0),
                     ("the npz", tmp_path / "sub" / "a.npz", 600.0)])


def test_outputs_on_two_file_systems_are_checked_apart(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The same two outputs on two file systems of 1000 bytes each fit; one of 1100 bytes
    on either is refused alone, with the singular verb."""
    a, b = _fs_pair(tmp_path)
    monkeypatch.setattr(O, "free_bytes", lambda p: 1000)
    check_space([("the recording", a / "a.rrd", 600.0), ("the npz", b / "a.npz", 600.0)])
    with pytest.raises(OutputError, match=r"^the npz needs about 1\.1 kB on /proc, which has"):
        check_space([("the recording", a / "a.rrd", 600.0), ("the npz", b / "a.npz", 1100.0)])


def test_the_space_check_reads_each_file_systems_own_free_space(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Free space is asked of the file system each output is on, not of the first one."""
    a, b = _fs_pair(tmp_path)
    free = {os.stat(a).st_dev: 10_000, os.stat(b).st_dev: 100}
    monkeypatch.setattr(O, "free_bytes", lambda p: free[os.stat(p).st_dev])
    check_space([("the recording", a / "a.rrd", 5000.0), ("the npz", b / "a.npz", 50.0)])
    with pytest.raises(OutputError, match=r"^the npz needs about 200 B on /proc"):
        check_space([("the recording", a / "a.rrd", 5000.0), ("the npz", b / "a.npz", 200.0)])


# ------------------------------------------------------------------ the footer's reserve
def test_footer_reserve_by_hand() -> None:
    """256 KiB and 8 KiB a chunk (the docstring's rule: twice the measured 80 kB + 2.5 kB)."""
    from clfadapt.io.recording import footer_reserve

    assert footer_reserve(0) == 262144
    assert footer_reserve(1) == 270336
    assert footer_reserve(60) == 262144 + 60 * 8192
    assert footer_reserve(-3) == 262144


def test_the_reserve_of_a_long_recording_grows_and_holds_its_footer(tmp_path: Path) -> None:
    """60 chunks: the room held after chunk k is 256 KiB + 8 KiB k (by hand), and the footer
    that closing writes (the file's growth at close, measured) fits in what was held."""
    from clfadapt.io.recording import Recorder

    rec = Recorder(tmp_path / "r.rrd", recording_name="x", c_true=np.eye(2), n_act=3)
    n = 200
    held = []
    for c in range(60):
        t = (np.arange(n) + c * n) * 1e-3
        rec.log_columns(t, np.ones((n, 4)), np.ones((n, 2, 2)), np.ones((n, 3)),
                        *(np.ones(n) for _ in range(4)))
        assert rec._reserve is not None
        held.append(rec._reserve.size)
    assert held == [262144 + 8192 * k for k in range(1, 61)]
    before = (tmp_path / "r.rrd").stat().st_size
    rec.close()
    footer = (tmp_path / "r.rrd").stat().st_size - before
    assert 0 < footer <= held[-1]
