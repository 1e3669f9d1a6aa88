"""Experiments as importable library code: sweeps, the peer comparison, the paper's claims and
the tables. The scripts in ``scripts/`` are thin command lines over these (the benchmarks'
logic is in ``scripts/benchlib/``, out of the wheel)."""
