"""Default output names of sims/paper.py: two different scenarios never share one, and none is
longer than 80 characters (issue 26: names of 141 characters with hashes such as
``estimator766db21d_rmswindow9e6e7b99``); a long one reads as what it runs."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clfadapt.run.cli import build_parser, default_paths, main
from clfadapt.run.names import DIGEST, MAX_NAME

# A few values that print alike at low precision (0.1 and 0.1000001, 1e-4 and 1e-04): a name
# that rounded would give two of them one name.
NUM = st.sampled_from([0.5, 0.05, 1.0, 2.0, 1e-4, 0.1, 0.1000001, 3.0, 12.5, 1e-6])
SIGNED = st.sampled_from([0.0, 0.05, -0.05, 0.02, -0.02, 0.1, 1e-3, -1e-3])
FLAGS = ("--no-compensation", "--no-friction")


def _fmt(v: float) -> str:
    return repr(v)


def _fault(draw: Any) -> list[str]:
    motors = draw(st.lists(st.sampled_from([1, 2, 3]), unique=True, max_size=3))
    out = []
    for m in motors:
        kind = draw(st.sampled_from(["off", "stuck", "gain"]))
        what = f"gain={_fmt(draw(st.sampled_from([0.0, 0.25, 0.5, 0.9])))}" if kind == "gain" \
            else kind
        out.append(f"motor{m}:{what}@{_fmt(draw(NUM))}")
    return out


# option -> strategy of its value (a canonical python value); how it is written on the line
OPTIONS: dict[str, Any] = {
    "--case": st.sampled_from(["C1", "C2"]),
    "--plant": st.sampled_from(["ode", "mujoco", "manipulator"]),
    "--law": st.sampled_from(["paper-B", "prop1-bounded"]),
    "--robust": st.sampled_from(["paper", "none"]),
    "--delta": st.one_of(st.sampled_from(["adversarial", "sin"]),
                         st.tuples(st.sampled_from([0.1, -0.1, 0.25, -0.5, 0.5]),
                                   st.sampled_from([0.2, -0.2, 1.0, -1.0, 0.5]))),
    "--reference": st.one_of(
        st.tuples(st.just("circle"), NUM, NUM),
        st.tuples(st.just("lissajous"), NUM, NUM, NUM, NUM),
        st.tuples(st.just("minjerk"), SIGNED, SIGNED, NUM)),
    "--duration": NUM, "--dt": st.sampled_from([1e-4, 2e-3, 5e-4, 5e-3]),
    "--gamma": NUM, "--torque-bound": NUM, "--fault-nan-at": NUM, "--torque-limit": NUM,
    "--x0": st.tuples(SIGNED, SIGNED, SIGNED, SIGNED),
    "--peer": st.sampled_from(["slotine-li", "pd", "computed-torque", "ref10", "ref10-raw"]),
    "--fault-mode": st.sampled_from(["known", "detect"]),
    "--noise": st.tuples(NUM, NUM), "--seed": st.integers(-3, 2**40),
    "--encoder": st.one_of(st.integers(4, 5000), st.tuples(st.integers(4, 5000), NUM)),
    "--adapt-guard": st.sampled_from(["projection", "sigma", "deadzone"]),
    "--chat-bound": NUM, "--sigma": NUM, "--deadzone": NUM, "--payload": st.tuples(NUM, NUM),
    "--model-error": NUM, "--boundary-layer": NUM, "--log-every": st.integers(2, 50),
    "--model": st.sampled_from(["a.xml", "b.xml", "sub/a.xml", "my model.xml", "a.b.xml"]),
}


def _argv(opts: dict[str, Any]) -> list[str]:
    argv: list[str] = []
    for key, v in opts.items():
        if key in FLAGS:
            argv.append(key)
        elif key == "--fault":
            for spec in v:
                argv += ["--fault", spec]
        elif key == "--reference":
            argv += [key, f"{v[0]}:" + ",".join(_fmt(x) for x in v[1:])]
        elif key == "--payload":
            argv += [key, f"{_fmt(v[0])}@{_fmt(v[1])}"]
        elif isinstance(v, tuple):
            argv += [key, ",".join(x if isinstance(x, str) else
                                   (str(x) if isinstance(x, int) else _fmt(x)) for x in v)]
        else:
            argv += [key, v if isinstance(v, str) else (str(v) if isinstance(v, int)
                                                       else _fmt(v))]
    return argv


@st.composite
def scenarios(draw: Any) -> dict[str, Any]:
    keys = draw(st.lists(st.sampled_from([*OPTIONS, *FLAGS, "--fault"]), unique=True,
                         max_size=12))
    opts: dict[str, Any] = {}
    for k in keys:
        if k in FLAGS:
            opts[k] = True
        elif k == "--fault":
            faults = _fault(draw)
            if faults:
                opts[k] = frozenset(faults)
        else:
            opts[k] = draw(OPTIONS[k])
    return opts


def _name(opts: dict[str, Any]) -> Path:
    (path,) = default_paths(_argv(opts), PARSER)
    assert path is not None
    return path


def _identity(opts: dict[str, Any]) -> dict[str, Any]:
    """What the scenario is: the options, a model by its resolved path."""
    out = {k: v for k, v in opts.items() if DEFAULTS.get(k, object()) != v}
    if isinstance(out.get("--encoder"), tuple) and out["--encoder"][1] == 0.05:
        out["--encoder"] = out["--encoder"][0]  # the default filter, written out
    if "--model" in out:
        out["--model"] = Path(out["--model"]).resolve()
    return out


PARSER = build_parser()
DEFAULTS = {"--case": "C1", "--plant": "ode", "--seed": 0, "--sigma": 0.05}  # parser defaults
SAFE = re.compile(r"^paper_[A-Za-z0-9.\-_]+\.rrd$")
SHORTENED = re.compile(rf"_h[0-9a-f]{{{DIGEST}}}\.rrd$")
# options that make any name long: the shortened form (readable head + digest) is then tested
LONG = {"--reference": ("lissajous", 0.1000001, 12.5, 1e-4, 1e-6),
        "--x0": (0.05, -0.05, 0.02, -0.02), "--noise": (1e-4, 0.1000001)}


def test_the_limit_is_80() -> None:
    assert MAX_NAME == 80 and DIGEST >= 10  # 40 bits: no two of 10^5 runs share a digest


@settings(max_examples=200, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), scenarios())
def test_two_different_scenarios_never_share_a_name(a: dict[str, Any],
                                                    b: dict[str, Any]) -> None:
    pa, pb = _name(a), _name(b)
    for p in (pa, pb):
        assert p.parent == Path("runs") and SAFE.match(p.name) and len(p.name) <= MAX_NAME, p
    if _identity(a) != _identity(b):
        assert pa.name.lower() != pb.name.lower(), (a, b)  # also on case-insensitive disks
    else:
        assert pa == pb


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(scenarios(), st.data())
def test_changing_one_option_changes_the_name(a: dict[str, Any], data: Any) -> None:
    """A neighbour of a: one option added, removed or set to another value."""
    key = data.draw(st.sampled_from([*OPTIONS, *FLAGS, "--fault"]))
    b = dict(a)
    if key in b and data.draw(st.booleans()):
        del b[key]
    elif key in FLAGS:
        b[key] = True
    else:
        new = frozenset(_fault(data.draw)) if key == "--fault" else data.draw(OPTIONS[key])
        if not new or new == a.get(key):
            return
        b[key] = new
    if _identity(a) != _identity(b):
        assert _name(a).name.lower() != _name(b).name.lower(), (a, b)


@settings(max_examples=200, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), scenarios())
def test_two_different_long_scenarios_never_share_a_name(a: dict[str, Any],
                                                         b: dict[str, Any]) -> None:
    """Both names shortened (the digest path): still apart, still at most 80 characters."""
    a, b = {**a, **LONG}, {**b, **LONG}
    pa, pb = _name(a), _name(b)
    for p in (pa, pb):
        assert SHORTENED.search(p.name) and SAFE.match(p.name) and len(p.name) <= MAX_NAME, p
    if _identity(a) != _identity(b):
        assert pa.name.lower() != pb.name.lower(), (a, b)
    else:
        assert pa == pb


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(scenarios(), st.data())
def test_changing_one_option_of_a_long_scenario_changes_the_name(a: dict[str, Any],
                                                                 data: Any) -> None:
    a = {**a, **LONG}
    key = data.draw(st.sampled_from([k for k in [*OPTIONS, *FLAGS, "--fault"]
                                     if k not in LONG]))
    b = dict(a)
    if key in b and data.draw(st.booleans()):
        del b[key]
    elif key in FLAGS:
        b[key] = True
    else:
        new = frozenset(_fault(data.draw)) if key == "--fault" else data.draw(OPTIONS[key])
        if not new or new == a.get(key):
            return
        b[key] = new
    if _identity(a) != _identity(b):
        assert _name(a).name.lower() != _name(b).name.lower(), (a, b)


def test_the_whole_robot_reads_as_what_it_runs() -> None:
    """The real-robot page's whole-robot row (docs/real-robot.md, 12 options: 141 characters
    before issue 26): the tokens a reader looks for, in a name of at most 80 characters that
    is the same on every machine (the digest pinned)."""
    whole = ["--plant", "manipulator", "--reference", "circle:0.03,0.5", "--x0", "0,0,0,0",
             "--fault", "motor1:off@5", "--fault-mode", "detect", "--rms-window", "6,20",
             "--encoder", "65536", "--estimator", "kalman", "--model-error", "20", "--seed",
             "3", "--payload", "0.5@3", "--torque-limit", "0.5", "--adapt-guard", "projection"]
    (p,) = default_paths(whole)
    assert len(p.name) <= 80
    assert p.name == ("paper_C1_manipulator_circle_m1off5_detect_kalman_enc65536_gproj_"
                      "h652f446c95.rrd")
    assert default_paths(whole) == [p]  # stable within a process too
    # a peer among them: named first
    (q,) = default_paths([*whole, "--peer", "pd"])
    assert q.name.startswith("paper_C1_manipulator_peer-pd_circle_m1off5_") and len(q.name) <= 80


def test_plain_runs_keep_their_names_and_outputs_do_not_count() -> None:
    plain = default_paths(["--case", "all", "--plant", "ode,manipulator"])
    assert [str(p) for p in plain] == [
        "runs/paper_C1_ode.rrd", "runs/paper_C2_ode.rrd",
        "runs/paper_C1_manipulator.rrd", "runs/paper_C2_manipulator.rrd"]
    # the example, and options that change no run (where the output goes)
    track = ["--plant", "manipulator", "--reference", "circle:0.03,0.5", "--fault",
             "motor1:off@5"]
    (p,) = default_paths(track)
    assert str(p) == "runs/paper_C1_manipulator_circle-0.03-0.5_m1off5.rrd"
    assert default_paths([*track, "--npz", "x.npz", "--spawn"]) == [p]
    assert default_paths([*track, "--no-record"]) == [None]


def test_the_run_writes_and_prints_its_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["--duration", "0.05", "--delta", "0.1,-0.2"]
    (want,) = default_paths(argv)
    assert want == Path("runs/paper_C1_ode_d0.1-m0.2_dur0.05.rrd")
    assert main(argv) == 0
    assert (tmp_path / want).is_file() and not (tmp_path / "runs/paper_C1_ode.rrd").exists()
    assert str(want) in capsys.readouterr().out


def test_an_edited_model_gets_a_new_default_name(tmp_path) -> None:
    """Issue 27 item 7: the name follows the --model file's content, not only its path."""
    from clfadapt.robots.planar_pm import PLANAR_PM_XML
    from clfadapt.run.cli import default_paths
    p = tmp_path / "pm.xml"
    text = PLANAR_PM_XML.parent.joinpath("planar_pm.xml").read_text()
    p.write_text(text)
    a = default_paths(["--plant", "manipulator", "--model", str(p)])
    p.write_text(text.replace('damping="0.02"', 'damping="0.03"', 1))
    b = default_paths(["--plant", "manipulator", "--model", str(p)])
    assert a != b and a[0] is not None and "model-pm" in a[0].name
