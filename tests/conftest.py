"""One Taichi initialisation per test session (ti.cpu), shared by every test.  Under
pytest-xdist (pyproject's addopts, one worker process per core) each worker runs Taichi on
one thread, so the workers do not compete for the cores: most scenes here are small, and a
step of a small scene gains less than 2x from a second thread, so one process per core
runs the suite faster than one process on every core (the timings: docs/validation.md, "The
test suite").  A run without xdist (-n 0) runs Taichi on one thread too: with two threads the
order of the particles within a cell varies from run to run, and the tests that compare two
computations bit for bit (test_interface, test_restart, test_zones, ...) would then differ in
the last digits."""

import pytest

import taichi_sph
from taichi_sph import simulation as simulation_module


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    taichi_sph.init("cpu", threads=1)
    yield


@pytest.fixture(scope="session")
def reference():
    """The package's reference data (taichi_sph.data.load)."""
    from taichi_sph.data import load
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
