"""Shared test helpers: a settable clock, a callback that drives it, a loader of the scripts, and
the test markers.

Markers (``pytest -m "not sumo"`` runs the pure-Python tests only):

* ``sumo``: the test starts a real SUMO simulation (libsumo, or sumo over TraCI). The marker is
  enforced: in a test without it, starting SUMO in the test's process fails the test. A test that
  runs SUMO in a subprocess is marked by hand.
* ``slow``: the test takes more than a few seconds (still run by CI).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest
from stable_baselines3.common.callbacks import BaseCallback


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "sumo: the test starts a real SUMO simulation")
    config.addinivalue_line("markers", "slow: the test takes more than a few seconds (CI runs it)")


class FakeTime:
    """A settable time source for :class:`agents.clock.TrainingClock`."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


@pytest.fixture(autouse=True)
def _sumo_only_in_sumo_tests(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch):
    """A test that starts SUMO must say so (``@pytest.mark.sumo``): the marker stays honest."""
    if request.node.get_closest_marker("sumo") is None:
        import libsumo
        import traci

        from sumo_merge import sumo_backend

        def refuse(*args, **kwargs):
            raise AssertionError(f"{request.node.nodeid} starts SUMO but is not marked 'sumo'")

        monkeypatch.setattr(sumo_backend.SumoBackend, "start", refuse)
        monkeypatch.setattr(libsumo, "start", refuse)
        monkeypatch.setattr(traci, "start", refuse)


@pytest.fixture
def fake_time() -> FakeTime:
    """A fresh :class:`FakeTime` at 0 s."""
    return FakeTime()


class Advance(BaseCallback):
    """Advances a :class:`FakeTime` by ``seconds`` at every env step of an SB3 ``learn()``."""

    def __init__(self, fake: FakeTime, seconds: float) -> None:
        super().__init__()
        self.fake, self.seconds = fake, seconds

    def _on_step(self) -> bool:
        self.fake.advance(self.seconds)
        return True


SCRIPTS_DIR = Path(__file__).resolve().parents[1] / "scripts"
"""The repository's ``scripts/`` folder (not a package: its files are loaded by path)."""


def load_script(name: str) -> ModuleType:
    """``scripts/<name>.py`` imported as a module named ``name`` (its ``main`` not run)."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS_DIR / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
