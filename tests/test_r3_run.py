"""Issue 28, the run layer: default names of long scenarios, the preflight's sample and memory
estimates for runs that keep every sample, the exit code when one of several runs stops
early, and when a run streams and when it must keep its arrays.

References:

- names: the rule of :mod:`clfadapt.run.names`' docstring applied by hand (an exact name
  longer than 80 characters is written ``paper_<case>_<plant>``, its readable tokens, and
  ``_h`` + 10 hex digits of the SHA-256 of the whole exact name), on names whose length is
  set exactly by a seed with many digits;
- samples: the indices a ``--log-every N`` log keeps, listed by a set comprehension, and
  the sample count of a real run;
- memory: the bytes a real kept run holds, counted from its own arrays (the loop's table,
  one float64 per scalar of a sample; the extras; the geometry probe's rows; the result's
  copy): the estimate must not be below them and not far above;
- exit codes: a real pair of runs, one that stops early on the manipulator and one that
  completes on the ode plant, in both orders, and ``--case all`` with run_case scripted;
- streaming: the same run kept in memory (its sample count, its printed summary).
"""

from __future__ import annotations

import hashlib
import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.run import cli
from clfadapt.run import preflight as P
from clfadapt.run.names import default_recording
from clfadapt.run.scenarios import Scenario, count_steps, prepare_view, run_engine, run_ode

# -- names ---------------------------------------------------------------------------------

BASE = "paper_C1_manipulator_seed"  # + digits + ".rrd"


def _long(total: int, last: str = "1") -> Scenario:
    """The manipulator with a seed of as many digits as make the exact name ``total``
    characters long (the seed is the only option, so the name is BASE + digits + .rrd)."""
    digits = total - len(BASE) - len(".rrd")
    return Scenario(plant="manipulator", seed=int("9" * (digits - 1) + last))


@pytest.mark.parametrize("total", [79, 80])
def test_a_name_of_up_to_80_characters_is_kept_whole(total: int) -> None:
    sc = _long(total)
    name = default_recording(sc).name
    assert name == f"{BASE}{sc.seed}.rrd"
    assert len(name) == total


@pytest.mark.parametrize("total", [81, 100, 101, 260, 900])
def test_a_longer_name_is_its_readable_head_and_the_digest_of_the_whole(total: int) -> None:
    """The seed's token (longer than 12 characters) is left to the digest: the name is
    paper_<case>_<plant>_h + 10 hex digits of the SHA-256 of the whole exact name."""
    sc = _long(total)
    whole = f"{BASE}{sc.seed}.rrd"
    assert len(whole) == total
    name = default_recording(sc).name
    want = "paper_C1_manipulator_h" + hashlib.sha256(whole.encode()).hexdigest()[:10] + ".rrd"
    assert name == want
    assert len(name) == 36 <= 80


def test_long_names_that_differ_only_past_the_cut_differ() -> None:
    """Two seeds equal in their first 600 digits: the readable heads agree, the digest of the
    whole tells them apart."""
    a, b = _long(700, "1"), _long(700, "2")
    na, nb = default_recording(a).name, default_recording(b).name
    assert na[:-15] == nb[:-15] and na != nb
    assert default_recording(a).parent.name == "runs"


# -- samples and memory ----------------------------------------------------------------------

@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(1, 3000), st.integers(1, 60))
def test_logged_samples_count_the_kept_indices(n: int, every: int) -> None:
    kept = {i for i in range(n) if i % every == 0} | {n - 1}
    assert P.logged_samples(n, every) == len(kept)


@pytest.mark.parametrize("every", [1, 3, 7, 10])
def test_logged_samples_of_a_real_run(every: int) -> None:
    sc = Scenario(plant="ode", duration=0.1, dt=1e-3)
    n = count_steps(sc.duration, sc.dt) + 1
    res = run_ode(sc, keep=True, log_every=every)
    assert res.t.size == P.logged_samples(n, every)
    assert res.t[-1] == pytest.approx(sc.duration)


_CORE = ("t", "x", "c_hat", "tau", "V", "W", "a", "beta", "saturated")


def _held(res) -> tuple[float, float, float]:
    """Per sample [B]: the loop's table row (a float64 per scalar of the core arrays), the
    extras, and the result's own copy of everything."""
    n = res.t.size
    scalars = sum(int(np.prod(getattr(res, k).shape[1:], dtype=int)) for k in _CORE)
    extras = sum(v.nbytes for v in res.extras.values()) / n
    copy = sum(getattr(res, k).nbytes for k in _CORE) / n + extras
    return 8.0 * scalars, extras, copy


_EXTRA = {"": {}, "faults": {"faults": ("motor1:off@0.1",), "fault_mode": "known"},
          "limit": {"torque_limit": 0.5}, "bounded": {"law": "prop1-bounded",
                                                      "torque_limit": 0.5}}


@pytest.mark.parametrize(("plant", "draw", "extra"),
                         [("ode", False, ""), ("manipulator", False, ""),
                          ("manipulator", True, ""), ("manipulator", False, "faults"),
                          ("manipulator", True, "faults"), ("manipulator", False, "limit"),
                          ("manipulator", False, "bounded")])
def test_memory_estimate_of_a_run_that_keeps_every_sample(plant: str, draw: bool,
                                                          extra: str) -> None:
    """Issue 28's finding: the runs that carry extras (a fault run's commanded torque and
    health, a limit's commanded torque) were underestimated (0.74-0.95 of what they hold)."""
    sc = Scenario(plant=plant, duration=0.3, **_EXTRA[extra])
    n = count_steps(sc.duration, sc.dt) + 1
    if plant == "ode":
        res, probe = run_ode(sc, keep=True), 0.0
    else:
        view = prepare_view(sc)
        res = run_engine(sc, view=view, draw=draw, mechanism_every=P.DRAW_EVERY)
        m = 4 * P.DRAW_EVERY
        probe = sum(a.nbytes for a, _ in prepare_view(sc).geometry_probe(
            m, P.DRAW_EVERY, draw).private()) / m
    assert res.t.size == n
    table, extras, copy = _held(res)
    need = n * (table + extras + probe + copy)
    est = P.memory_bytes(sc, n, 1, draw, probe)
    assert need <= est <= 1.05 * need, (est, need)
    # the npz holds the copy: its estimate covers the file's arrays, and not by much
    npz = P.npz_bytes(sc, n, 1, draw)
    assert n * copy <= npz <= 1.1 * n * copy + 1e4, (npz, n * copy)


def test_the_preflight_refuses_a_kept_run_that_does_not_fit_and_its_hint_fits(
        monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """With 200 MB available, 1000 s of the ode plant kept for --npz (1000001 samples of
    256 B, 256 MB by the estimate) is refused before anything is written; the --log-every it
    suggests brings the estimate under 90% of what is available."""
    import re

    from clfadapt.errors import ConfigurationError
    from clfadapt.run.runner import Outputs

    avail = 2e8
    monkeypatch.setattr(P, "available_bytes", lambda: avail)
    sc = Scenario(plant="ode", duration=1000.0)
    n = count_steps(sc.duration, sc.dt) + 1
    with pytest.raises(ConfigurationError, match=f"keeping {n} samples in memory") as err:
        P.check_runs([(sc, Outputs(npz=tmp_path / "x.npz"))])
    assert not (tmp_path / "x.npz").exists()
    hint = int(re.search(r"--log-every (\d+)", str(err.value)).group(1))
    assert P.memory_bytes(sc, n, hint) <= P.MEMORY_MARGIN * avail
    # and the streamed run (no --npz) is not held to it
    P.check_runs([(sc, Outputs())])
    # but a run with a fault keeps its arrays, --npz or not (the summary annotates them)
    sc = Scenario(plant="manipulator", duration=1000.0, faults=("motor1:off@1",))
    with pytest.raises(ConfigurationError, match="samples in memory"):
        P.check_runs([(sc, Outputs())])
    P.check_runs([(Scenario(plant="manipulator", duration=1000.0), Outputs())])


# -- exit codes ---------------------------------------------------------------------------------

STOPS = ["--x0", "0.05,0,10,0", "--duration", "0.2", "--no-record"]  # the manipulator stops


@pytest.mark.parametrize("plants", ["manipulator,ode", "ode,manipulator"])
def test_several_plants_exit_1_when_one_run_stops_early(plants: str, capsys) -> None:
    """On the manipulator a start at 10 m/s breaks the loop constraint at once; on the ode
    plant the same start completes: exit 1 whichever runs last."""
    assert cli.main(["--plant", plants, *STOPS]) == 1
    err = capsys.readouterr().err
    assert err.count("paper.py: C1: diverged") == 1
    assert cli.main(["--plant", "ode", *STOPS]) == 0


@pytest.mark.parametrize("codes", [(1, 0), (0, 1), (1, 1), (0, 0)])
def test_case_all_exits_with_the_worst_run(monkeypatch: pytest.MonkeyPatch,
                                           codes: tuple[int, int]) -> None:
    """--case all runs C1 then C2; run_case scripted to end each with the given code: the
    command exits 1 if either stopped early."""
    seen: list[str] = []
    script = iter(codes)

    def fake(sc, out, **kw):
        seen.append(sc.case)
        return None, next(script)

    monkeypatch.setattr(cli, "run_case", fake)
    code = cli.main(["--case", "all", "--plant", "ode", "--duration", "0.01", "--no-record"])
    assert seen == ["C1", "C2"]
    assert code == max(codes)


def test_case_all_of_real_runs_exits_1_when_the_first_stops(monkeypatch) -> None:
    """The first of two real runs stops early (a NaN injected into C1 only), the second
    completes: exit 1."""
    real = cli.run_case

    def nan_in_c1(sc, out, **kw):
        if sc.case == "C1":
            from dataclasses import replace

            sc = replace(sc, fault_nan_at=0.005)
        return real(sc, out, stdout=io.StringIO(), stderr=io.StringIO(), **kw)

    monkeypatch.setattr(cli, "run_case", nan_in_c1)
    assert cli.main(["--case", "all", "--plant", "ode", "--duration", "0.02",
                     "--no-record"]) == 1


# -- when a run streams and when it keeps its arrays -----------------------------------------

KEPT_ANYWAY = [{"faults": ("motor2:off@0.05",)}, {"torque_limit": 0.05},
               {"law": "prop1-bounded", "torque_limit": 0.3}, {"fault_mode": "detect"}]


@pytest.mark.parametrize("change", [{}, *KEPT_ANYWAY], ids=["plain", *(
    ",".join(c) for c in KEPT_ANYWAY)])
def test_a_run_streams_unless_its_summary_needs_the_arrays(change: dict) -> None:
    """Asked to stream (no --npz), a plain run keeps only its last sample; a run with faults,
    a fault mode, a torque limit or the bounded law keeps all of them (its rows are read from
    the arrays after the run). Either way it prints what the same run kept in memory prints."""
    from clfadapt.run.runner import Outputs, run_case

    sc = Scenario(plant="manipulator", duration=0.1, **change)
    n = count_steps(sc.duration, sc.dt) + 1
    texts, sizes = [], []
    for keep in (True, False):
        buf = io.StringIO()
        res, code = run_case(sc, Outputs(keep=keep), stdout=buf, stderr=io.StringIO())
        assert code == 0
        texts.append(buf.getvalue())
        sizes.append(res.t.size)
    assert sizes[0] == n
    assert sizes[1] == (1 if not change else n)
    assert texts[1] == texts[0]
