"""Experiments as importable library code: sweeps, the peer comparison, the paper's claims and
the benchmarks. The scripts in ``scripts/`` are thin command lines over these."""
