"""The closed loops: the shared per-sample buffers, the RK4 loop on the exact ODE, the engine
loop as named stages (:mod:`.stages`), and the one epilogue every run ends through."""
