"""The framing check that finds a cut .rrd file, with every supported rerun-sdk."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from clfadapt.io.recording import read_recording
from clfadapt.io.rrd_frames import incomplete_tail


def _hand_built() -> tuple[bytes, list[int]]:
    """A stream header, two messages, an End message and a footer, by hand; the message
    boundaries (where a cut leaves only whole messages) counted by hand."""
    head = b"RRF2" + bytes([0, 46, 1, 0]) + bytes([1, 2, 0, 0])  # 12 bytes
    m1 = struct.pack("<QQ", 1, 5) + b"abcde"  # 16 + 5 = 21 bytes: ends at 33
    m2 = struct.pack("<QQ", 2, 3) + b"xyz"  # 19 bytes: ends at 52
    end = struct.pack("<QQ", 0, 4) + b"null"  # 20 bytes: ends at 72
    footer = bytes(20) + b"RRF2FOOT" + bytes([1, 0, 0, 0])  # 32 bytes: ends at 104
    return head + m1 + m2 + end + footer, [12, 33, 52, 72, 104]


def test_hand_built_file_every_cut(tmp_path: Path) -> None:
    blob, whole = _hand_built()
    assert len(blob) == 104
    f = tmp_path / "x.rrd"
    for n in range(len(blob) + 1):
        f.write_bytes(blob[:n])
        want = None if n in whole or n == 0 else max(b for b in [0, *whole] if b <= n)
        if 0 < n < 12:
            want = 0  # inside the stream header
        assert incomplete_tail(f) == want, n
    f.write_bytes(blob + blob)  # two streams back to back (rrd files concatenate)
    assert incomplete_tail(f) is None
    f.write_bytes(blob + blob[:40])
    assert incomplete_tail(f) == 104 + 33
    f.write_bytes(b"not an rrd file at all")
    assert incomplete_tail(f) is None  # claims nothing about files it does not know


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_real_recording_cut_anywhere(tmp_path: Path) -> None:
    """A file this rerun-sdk wrote: whole, it is not cut; cut at random bytes, the offset found
    leaves a file that is whole again and that rerun itself reads; nothing later is whole."""
    path = tmp_path / "r.rrd"
    rec = rr.RecordingStream("frames")
    rec.save(path)
    t = np.arange(300) * 1e-3
    for lo in range(0, 300, 50):
        rec.send_columns("x", indexes=[rr.TimeColumn("sim_time", duration=t[lo:lo + 50])],
                         columns=rr.Scalars.columns(scalars=np.sin(t[lo:lo + 50])))
    rec.flush()
    rec.disconnect()
    blob = path.read_bytes()
    assert incomplete_tail(path) is None
    cut = tmp_path / "cut.rrd"
    rng = np.random.default_rng(7)
    found = set()
    for n in rng.integers(13, len(blob), 12):
        cut.write_bytes(blob[:n])
        q = incomplete_tail(cut)
        if q is None:
            continue
        found.add(q)
        assert 12 <= q < n
        cut.write_bytes(blob[:q])
        assert incomplete_tail(cut) is None
        rr.chunk.RrdReader(cut).stream().collect()  # rerun reads the whole part
    assert found  # some cut fell inside a message


def test_cut_file_warns_or_refuses(tmp_path: Path) -> None:
    blob, _ = _hand_built()
    f = tmp_path / "c.rrd"
    f.write_bytes(blob[:40])
    with pytest.raises(RuntimeError, match="truncated"):
        read_recording(f, repair=False)
