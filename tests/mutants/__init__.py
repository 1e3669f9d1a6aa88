"""The curated mutants and their harness (``scripts/mutation.py``): test tooling, not part
of the installed package. :mod:`.harness` applies and runs them; :mod:`.modules`,
:mod:`.round3`, :mod:`.compiled` and :mod:`.arms` are the lists."""
