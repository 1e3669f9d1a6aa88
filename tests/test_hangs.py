"""Nothing hangs (issue 27 items 2, 8 and 13): every exchange with a scheduler has a
deadline, the handshake included; a TLS address or garbage is one line; a model that
includes a FIFO is refused instead of blocking the load."""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time

import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments.engines import check_scheduler, probe_scheduler


def _server(payload: bytes) -> tuple[str, callable]:
    """A server on 127.0.0.1 that sends ``payload`` to each connection and then keeps it
    open, silent (for 20 s at most)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    srv.settimeout(20)
    conns: list[socket.socket] = []

    def serve() -> None:
        with contextlib.suppress(OSError):
            for _ in range(4):
                conn, _ = srv.accept()
                conns.append(conn)
                conn.sendall(payload)

    th = threading.Thread(target=serve, daemon=True)
    th.start()

    def close() -> None:
        srv.close()
        for c in conns:
            c.close()
        th.join(5)
    return f"tcp://127.0.0.1:{srv.getsockname()[1]}", close


def _framed(frames: list[bytes]) -> bytes:
    body = struct.pack("<Q", len(frames)) + struct.pack(f"<{len(frames)}Q",
                                                        *map(len, frames)) + b"".join(frames)
    return struct.pack("<Q", len(body)) + body


def test_a_valid_length_then_nothing_is_refused_within_the_deadline() -> None:
    """The issue's server: an 8-byte length of 200, then silence (Dask's read hung)."""
    addr, close = _server(struct.pack("<Q", 200))
    try:
        t0 = time.perf_counter()
        with pytest.raises(ConfigurationError, match=r"sent the start of a handshake and then "
                                                     r"stopped: 0 of 200 bytes in 0.5 s"):
            probe_scheduler(addr, 0.5)
        assert time.perf_counter() - t0 < 2.0
    finally:
        close()


def test_a_valid_length_then_garbage_is_refused() -> None:
    addr, close = _server(struct.pack("<Q", 24) + b"\xff" * 24)
    try:
        with pytest.raises(ConfigurationError, match="not a Dask handshake"):
            probe_scheduler(addr, 0.5)
    finally:
        close()


def test_a_well_framed_handshake_passes_and_a_short_one_does_not() -> None:
    addr, close = _server(_framed([b"abc", b"defgh"]))
    try:
        probe_scheduler(addr, 0.5)  # accepted: the frame table adds up
    finally:
        close()
    good = _framed([b"abc", b"defgh"])
    bad = good[:8] + good[8:16] + struct.pack("<2Q", 3, 99) + b"abcdefgh"  # lengths lie
    addr, close = _server(bad)
    try:
        with pytest.raises(ConfigurationError, match="not a Dask handshake"):
            probe_scheduler(addr, 0.5)
    finally:
        close()


def test_a_real_scheduler_passes_the_probe() -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                  dashboard_address=":0") as cluster:
        probe_scheduler(cluster.scheduler_address, 3.0)


@pytest.mark.parametrize("spec", ["tls://127.0.0.1:8786", "wss://host:443"])
def test_tls_addresses_are_one_line(spec: str) -> None:
    with pytest.raises(ConfigurationError, match="TLS needs a Dask security configuration"):
        check_scheduler(spec)


def test_an_mjcf_include_of_a_fifo_is_refused_not_hung(tmp_path) -> None:
    """Issue 27 item 13: an <include> of a FIFO hung every load (MuJoCo blocks on it)."""
    import os

    from clfadapt.errors import ModelError
    from clfadapt.robots.base import load_model
    fifo = tmp_path / "part.xml"
    os.mkfifo(fifo)
    main = tmp_path / "robot.xml"
    main.write_text('<mujoco><include file="part.xml"/><worldbody/></mujoco>')
    t0 = time.perf_counter()
    with pytest.raises(ModelError, match="is not a regular file"):
        load_model(main)
    assert time.perf_counter() - t0 < 5.0
    # a regular include still loads
    fifo.unlink()
    fifo.write_text('<mujoco><worldbody><body><geom size="0.1"/></body></worldbody></mujoco>')
    assert load_model(main).ngeom == 1


def test_a_peer_with_the_detector_is_refused(capsys) -> None:
    """Issue 27 item 13: --peer with --fault-mode detect printed the rows of a detector that
    never ran."""
    from clfadapt.run.cli import main
    code = main(["--plant", "manipulator", "--peer", "pd", "--fault", "motor1:off@0.5",
                 "--fault-mode", "detect", "--duration", "1", "--no-record"])
    err = capsys.readouterr().err
    assert code == 2 and "a peer has no detector" in err and err.count("\n") == 1


def test_compare_runs_when_the_default_gains_folder_cannot_be_written(tmp_path) -> None:
    """Issue 27 item 13: its code says only the cache is lost, but an unwritable default
    folder made compare_controllers.py refuse to run; now a note, and the run."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    blocker = tmp_path / "notadir"
    blocker.write_text("a file where the cache folder would be\n")
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker)}
    r = subprocess.run([sys.executable, str(root / "scripts" / "compare_controllers.py"),
                        "--plants", "ode", "--cases", "C1", "--controllers", "prop1",
                        "--duration", "0.5"], capture_output=True, text=True, env=env,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "note:" in r.stderr and "not kept" in r.stderr and "prop1" in r.stdout
