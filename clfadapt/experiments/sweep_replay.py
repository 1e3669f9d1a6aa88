"""One case of a sweep again, recorded to a Rerun ``.rrd`` file (``sweep.py --replay SEED
--out FILE.rrd``): the worst cases of a table, seen step by step in the viewer.

The case runs on the single-run loop, exactly as :func:`clfadapt.experiments.sweep.replay`
runs it (the recorder only watches), so its record is the sweep's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from clfadapt import robots
from clfadapt.experiments import sweep
from clfadapt.io.result import SimulationResult

__all__ = ["replay_recorded"]


def replay_recorded(seed: int, cfg: sweep.Config, out: Path
                    ) -> tuple[dict[str, Any], SimulationResult | None, float]:
    """Run the case with this case seed into the recording ``out`` (written to
    ``out.partial``, renamed onto ``out`` at the end); (record, result or None, wall [s]). A
    run that stopped early gets an error event at its last sample."""
    from clfadapt.io.outputs import commit_partial, fresh_file, partial_path
    from clfadapt.io.recording import Recorder

    if cfg.model is not None:  # your own robot: its 3-D recording, after the run
        from clfadapt.experiments.sweep_arm import load_robot
        from clfadapt.io.arm_recording import write_arm_recording

        record, res, wall = sweep.replay(seed, cfg)
        if res is not None:
            write_arm_recording(out, load_robot(cfg.model, cfg.ee, cfg.axes).model, res,
                                f"sweep case {seed}\n\n" + sweep.replay_command(seed, cfg))
        return record, res, wall
    params = sweep.draw_params(seed, cfg)
    spec = None if cfg.plant == "ode" else robots.get(cfg.plant)
    partial = fresh_file(partial_path(out))  # never through a link; renamed onto out at the end
    rec = Recorder(partial, recording_name=f"sweep case {seed} on {cfg.plant}",
                   c_true=np.array(params["C"]), n_act=2 if spec is None else spec.view.k,
                   position_unit="" if spec is None else spec.position_unit,
                   mechanism=spec is not None and spec.mechanism, mechanism_every=10,
                   plot_position_unit="mm" if spec is not None and spec.position_unit == "m"
                   else None)
    try:
        record, res, wall = sweep.replay(seed, cfg, sink=rec)
        if res is not None and not res.completed and res.t.size:
            rec.log_event(float(res.t[-1]), f"{res.status}: {res.message}", level="error")
    finally:
        rec.close()
        commit_partial(partial, out)
    return record, res, wall
