"""The benchmarks behind ``scripts/bench_*.py``: the logic of the benchmark scripts, kept
beside them and out of the installed package (the wheel is the library). The scripts import
it as ``benchlib`` (their own folder is first on ``sys.path``); the tests put ``scripts/``
on the path."""
