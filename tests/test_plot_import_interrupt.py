"""A Ctrl-C while matplotlib loads is an interruption, not "matplotlib is not installed".

numpy's C ``import_array()`` (called by matplotlib's extensions as they load) replaces an
interrupt raised inside it by an ImportError; a CI run of tests/test_reliability_r3.py then
saw ``plot_paper.py`` exit 2 with the missing-matplotlib line instead of 130. The fake
``matplotlib`` below does what numpy does: it catches the KeyboardInterrupt of a SIGINT and
raises ImportError.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import signal
import sys

import pytest

from clfadapt.io.plots import use_agg


class _Fake(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def __init__(self, interrupt: bool) -> None:
        self.interrupt = interrupt

    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib" or name.startswith("matplotlib."):
            return importlib.machinery.ModuleSpec(name, self)
        return None

    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:
        if self.interrupt:
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                raise ImportError("numpy.core.multiarray failed to import") from None
        raise ImportError("No module named 'matplotlib'")


@pytest.fixture
def fake(monkeypatch):
    for name in [n for n in sys.modules if n == "matplotlib" or n.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)

    def install(interrupt: bool) -> None:
        monkeypatch.setattr(sys, "meta_path", [_Fake(interrupt), *sys.meta_path])

    return install


def test_a_ctrl_c_during_the_import_is_a_keyboard_interrupt(fake) -> None:
    before = signal.getsignal(signal.SIGINT)
    fake(interrupt=True)
    with pytest.raises(KeyboardInterrupt):
        use_agg()
    assert signal.getsignal(signal.SIGINT) is before  # the handler is put back


def test_a_missing_matplotlib_is_still_an_import_error(fake) -> None:
    fake(interrupt=False)
    with pytest.raises(ImportError, match="matplotlib"):
        use_agg()


def test_the_sweep_plots_say_it_is_missing(fake) -> None:
    from clfadapt.errors import ConfigurationError
    from clfadapt.experiments.sweep_plots import MISSING_MPL, _pyplot

    fake(interrupt=False)
    with pytest.raises(ConfigurationError, match="matplotlib is not installed"):
        _pyplot()
    assert MISSING_MPL.startswith("matplotlib is not installed")
