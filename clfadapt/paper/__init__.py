"""The paper's section-4 example, and only it: its constants, the delta profiles, the exact
ODE plant (eq. (31)) and the example in the form of eq. (3). The run layer (scenarios,
builder, runner, CLI, preflight) is :mod:`clfadapt.run`; plants come from
:mod:`clfadapt.robots`' registry."""
