"""Neighbour lists of an arbitrary point set (core/point_lists.py: the solver's cell list and
its scan, neighbours.scan_cells), against brute force: every pair closer than
h_i + h_j + skin (boundary points list fluid neighbours only), none twice, with uniform and
variable h, a skin, points on cell borders and at the same place, and more neighbours than
the first slot count (the build is repeated with more slots); and the arch rule of
runtime.ensure."""
import numpy as np
import pytest

from taichi_sph.core import point_lists, runtime
from taichi_sph.core.errors import SceneError


def _brute(x, h, phase, skin):
    d = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1))
    want = d < h[:, None] + h[None] + skin
    np.fill_diagonal(want, False)
    want &= ~((phase[:, None] < 0) & (phase[None] < 0))
    return want


def _listed(pl, n, rows=None):
    I, J = pl.pairs(rows)
    got = np.zeros((n, n), np.int64)
    np.add.at(got, (I, J), 1)
    return I, J, got


@pytest.mark.parametrize("variable", [False, True])
@pytest.mark.parametrize("skin", [0.0, 0.01])
def test_lists_hold_exactly_the_pairs_in_reach(variable, skin):
    rng = np.random.default_rng(3)
    x = rng.random((1500, 2)) * (1.0, 0.6)
    x[:100] = np.round(x[:100] * 32) / 32  # on cell borders, several at one point
    h = np.where(x[:, 0] < 0.5, 0.01, 0.02) if variable else np.full(len(x), 0.015)
    phase = np.where(rng.random(len(x)) < 0.25, -1, rng.integers(0, 2, len(x))).astype(np.int32)
    pl = point_lists.lists_for(x, h, phase, skin)
    assert pl.variable_h == variable
    I, J, got = _listed(pl, len(x))
    np.testing.assert_array_equal(got, _brute(x, h, phase, skin).astype(np.int64))
    # each row lists its fluid neighbours first, then its boundary ones
    k = np.flatnonzero(np.diff(I) == 0)
    assert not np.any((phase[J[k]] < 0) & (phase[J[k + 1]] >= 0))
    rows = np.array([7, 3, 1200])
    Ir, Jr, _ = _listed(pl, len(x), rows)
    assert list(dict.fromkeys(Ir)) == list(rows)
    for r in rows:
        np.testing.assert_array_equal(Jr[Ir == r], J[I == r])


def test_a_crowded_point_set_gets_more_slots():
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.random((400, 2)) * 0.05, rng.random((200, 2))])  # a clump
    h = np.full(len(x), 0.02)
    pl = point_lists.lists_for(x, h)
    assert pl.K > point_lists.SLOTS[0]
    _, _, got = _listed(pl, len(x))
    np.testing.assert_array_equal(got, _brute(x, h, np.zeros(len(x)), 0.0).astype(np.int64))


def test_an_implicit_cpu_start_refuses_another_arch(monkeypatch):
    monkeypatch.setitem(runtime._state, "implicit", True)  # as if runtime.ensure started it
    arch = runtime.initialised_arch()
    assert runtime.ensure() == arch
    assert runtime.init(arch) == arch
    other = "cuda" if arch != "cuda" else "vulkan"
    with pytest.raises(SceneError, match="already runs"):
        runtime.init(other)
