"""``python -m clfadapt``: the paper's section-4 example, headless, exactly what
``sims/paper.py`` runs (:mod:`clfadapt.run.cli`; ``python -m clfadapt --help`` lists every
option). The installed console command ``clfadapt`` is the same entry point."""

from clfadapt.run.cli import run_as_script

if __name__ == "__main__":
    run_as_script()
