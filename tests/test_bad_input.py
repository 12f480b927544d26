"""Bad input raises taichi_sph.SceneError naming the parameter, before any kernel runs."""
import dataclasses

import pytest

import taichi_sph as ts
from taichi_sph.scenes.library import Block


def _tank(**changes):
    return dataclasses.replace(ts.hydrostatic_tank(dx=0.1), **changes)


def _raises(scene, parameter):
    with pytest.raises(ts.SceneError) as e:
        ts.Simulation(scene)
    assert e.value.parameter == parameter, (e.value.parameter, str(e.value))
    assert parameter in str(e.value)
    return e.value


@pytest.mark.parametrize("dx", [-0.05, 0.0, float("nan"), float("inf")])
def test_bad_dx(no_kernels, dx):
    _raises(_tank(dx=dx), "dx")


@pytest.mark.parametrize("cfl", [1.5, 0.0, -0.1])
def test_bad_cfl(no_kernels, cfl):
    err = _raises(_tank(cfl=cfl), "cfl")
    assert err.value == cfl


@pytest.mark.parametrize("h_factor", [0.5, 2.5, -1.33])
def test_h_factor_out_of_range(no_kernels, h_factor):
    _raises(_tank(h_factor=h_factor), "h_factor")


@pytest.mark.parametrize("field,value", [("formulation", "sph"), ("integrator", "euler"),
                                         ("precision", "f16")])
def test_unknown_choice(no_kernels, field, value):
    err = _raises(_tank(**{field: value}), field)
    assert value in str(err)


def test_unknown_phase_in_block(no_kernels):
    scene = _tank()
    scene.blocks = [Block("oil", (0.0, 0.0), (1.0, 0.5))]
    err = _raises(scene, "blocks[0].phase")
    assert "oil" in str(err) and "water" in str(err)


def test_overlapping_blocks(no_kernels):
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (1.0, 0.5)),
                    Block("water", (0.8, 0.2), (1.5, 0.6))]
    err = _raises(scene, "blocks[1]")
    assert "overlap" in str(err)


def test_touching_blocks_are_fine():
    """Blocks that share an edge do not overlap (validation only, nothing runs)."""
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (1.0, 0.5)),
                    Block("water", (1.0, 0.0), (2.0, 0.5))]
    scene.validate()


def test_empty_scene(no_kernels):
    scene = _tank()
    scene.blocks = []
    _raises(scene, "blocks")


def test_block_outside_tank(no_kernels):
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (3.0, 0.5))]
    _raises(scene, "blocks[0]")


def test_builder_rejects_bad_arguments():
    with pytest.raises(ts.SceneError) as e:
        ts.dam_break(variant="ritter")
    assert e.value.parameter == "variant"
    with pytest.raises(ts.SceneError) as e:
        ts.build("no_such_scene")
    assert e.value.parameter == "scene"
    with pytest.raises(ts.SceneError) as e:
        ts.build("dam_break", no_such_key=1.0)
    assert e.value.parameter == "no_such_key"


def test_scene_error_is_a_value_error():
    assert issubclass(ts.SceneError, ValueError)
