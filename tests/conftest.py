"""One Taichi initialisation per test session (ti.cpu), shared by every test.  Under
pytest-xdist (pyproject's addopts: two worker processes) each worker runs Taichi on one
thread: most scenes here are small enough that a step is dominated by the per-loop cost of
waking the thread pool, so two one-thread processes finish the suite sooner than one
two-thread process."""
import json
import os

import pytest

import taichi_sph
from taichi_sph import simulation as simulation_module

SHARED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared")


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    taichi_sph.init("cpu", threads=1 if os.environ.get("PYTEST_XDIST_WORKER") else None)
    yield


@pytest.fixture(scope="session")
def reference():
    """Load ../shared/reference/<name>.json."""
    def load(name):
        with open(os.path.join(SHARED, "reference", name + ".json")) as f:
            return json.load(f)
    return load


@pytest.fixture
def no_kernels(monkeypatch):
    """Fail the test if a Simulation gets as far as a solver (and so as any kernel): bad
    input must be caught before."""
    def refuse(*args, **kwargs):
        raise AssertionError("a solver was requested: bad input was not caught first")
    monkeypatch.setattr(simulation_module, "get_solver", refuse)
    monkeypatch.setattr(simulation_module.integrator, "initialise", refuse)
    return refuse
