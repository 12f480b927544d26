"""One Taichi initialisation per test session (ti.cpu), shared by every test."""
import json
import os

import pytest

import taichi_sph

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
