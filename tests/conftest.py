"""One Taichi initialisation per test session (ti.cpu), shared by every test."""
import json
import os

import pytest

import taichi_sph
from taichi_sph import simulation as simulation_module

SHARED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared")


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    taichi_sph.init("cpu")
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
