"""The run layer: a :class:`~clfadapt.run.scenarios.Scenario` is the frozen description of
one run; the builder (:meth:`Scenario.controller`, :func:`clfadapt.run.imperfections.
engine_stages`, :func:`clfadapt.run.fault_runs.motor_stage`) turns it into the one law's
configuration and the step's stages once; :mod:`clfadapt.run.runner` runs, records and
summarises it; :mod:`clfadapt.run.cli` is ``sims/paper.py``; :mod:`clfadapt.run.preflight`
checks paths, disk and memory before anything is written.

The paper's example itself (constants, deltas, the exact ODE plant, the uncertain system of
eq. (3)) stays in :mod:`clfadapt.paper`, which knows no run."""
