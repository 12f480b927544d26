"""The step's results unchanged to round-off (issue 15: a re-layout or a faster loop must not
change them): two short float64 runs on one thread against their end states stored in
tests/data/golden.npz (tests/golden.py says what they cover and how a change that is meant
to change the results regenerates the file).

The bound, 1e-9 of each field's largest magnitude (each body series and hull sensor its
own), sits between round-off and physics, as
measured on the two cases (2026-12-24): the same runs on two threads, where the particles'
order within a cell and so the order of the pair sums changes, differ from the one-thread
states by at most 5.6e-12 of the scale (the wedge's velocities; 0 for the dam break); delta
made 0.1 % larger moves them by 2.0e-7 (dam break, positions) to 1.2e-2 (wedge,
velocities), the viscosity 1 % larger by 1.3e-6 to 1.3e-2."""
import numpy as np
import pytest

import golden  # tests/golden.py (pytest puts tests/ on sys.path)

BOUND = 1e-9


@pytest.fixture(scope="module")
def stored():
    with np.load(golden.GOLDEN) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", ["dam_break", "oger2005"])
def test_end_state_matches_the_stored_one_to_round_off(name, stored):
    scene, how_far = golden.cases()[name]
    got = golden.end_state(scene, how_far)
    assert set(got) == {k.split("/", 1)[1] for k in stored if k.startswith(name + "/")}
    assert got["steps"] == stored[f"{name}/steps"], "another number of steps"
    for key, value in got.items():
        ref = stored[f"{name}/{key}"]
        assert np.shape(value) == np.shape(ref), (key, np.shape(value), np.shape(ref))
        # each body series (t, pose, velocities, loads, each sensor) against its own scale:
        # the angle (0.09 rad) is not judged on the sensors' 3e5 Pa
        columns = ([(f"{key}[{c}]", ref[..., c], np.asarray(value)[..., c])
                    for c in range(ref.shape[-1])] if key == "body" else [(key, ref, value)])
        for what, r, v in columns:
            scale = float(np.abs(r).max())
            worst = float(np.abs(np.asarray(v) - r).max())
            assert worst <= BOUND * scale, (f"{name} {what}: max |change| {worst:.3g} is "
                                            f"{worst / scale:.3g} of its scale {scale:.4g}")
