"""The paper's section-4 example: its constants, the delta profiles, the exact ODE plant, the
example in the form of eq. (3), and the scenarios that name a run. Plants come from
:mod:`clfadapt.robots`' registry."""
