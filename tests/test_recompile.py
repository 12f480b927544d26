"""Runtime parameters are kernel arguments or fields: changing viscosity, CFL, gravity or a
phase's sound speed between runs reuses the same (cached) Solver and compiles no kernel."""
import taichi_sph as ts
from taichi_sph import simulation
from taichi_sph.core import integrator


def _run_steps(scene, n=5):
    sim = ts.Simulation(scene)
    for _ in range(n):
        sim.step()
    return sim


def test_changing_runtime_parameters_compiles_nothing():
    scene = ts.dam_break(dx=0.1)
    first = _run_steps(scene)
    s = first.solver
    count = s.compiled_kernel_count()
    assert count >= 6  # the counter sees the solver's kernels at all (the five that
    # initialise compiles and the step kernel; more when earlier tests in the same process
    # compiled others), the step kernel among them (a module function, not a method)
    step = integrator.STEPS[scene.integrator]._primal.compiled_kernels
    assert len(step) >= 1
    n = s.n

    scene.viscosity = 0.05
    scene.cfl = 0.15
    scene.gravity = (0.5, -5.0)
    scene.phase("water").c0 = 1.2 * scene.phase("water").c0
    scene.delta = 0.2
    scene.background_pressure = 50.0
    scene.gravity_ramp = 0.1
    second = _run_steps(scene)
    assert second.solver is s
    assert s.n == n
    assert s.compiled_kernel_count() == count
    # the new values did reach the solver
    assert s.prm.alpha[None] == 0.05
    assert s.prm.cfl[None] == 0.15
    assert tuple(s.prm.gravity[None]) == (0.5, -5.0)
    assert abs(s.ph_c0[0] - scene.phase("water").c0) < 1e-4 * scene.phase("water").c0
    assert abs(s.prm.delta[None] - 0.2) < 1e-6 and s.prm.gravity_ramp[None] == 0.1

    # a third run, back to the first parameters: still nothing compiled
    third = _run_steps(ts.dam_break(dx=0.1))
    assert third.solver is s
    assert s.compiled_kernel_count() == count


def test_layout_change_is_a_new_solver():
    """The counter is not blind: another layout (precision, integrator) is another Solver,
    and a Solver the session has not used yet compiles its own kernels."""
    scene = ts.dam_break(dx=0.1)
    a = _run_steps(scene, 2)
    count = a.solver.compiled_kernel_count()
    cached = list(simulation._CACHE.values())
    scene.precision = "f64" if scene.precision == "f32" else "f32"
    scene.integrator = "predictor_corrector"
    b = _run_steps(scene, 2)
    assert b.solver is not a.solver
    if not any(b.solver is c for c in cached):
        assert b.solver.compiled_kernel_count() > count


def test_neighbour_skin_is_runtime_within_the_solvers_sizes():
    """neighbour_skin reaches the kernels as a field: a change the solver's list length and
    cell grid hold (0.1 -> 0.12 at dx 0.1) compiles nothing; one that needs more slots
    (0.3: 96 instead of 48) is another solver (docs/design.md, "Code structure")."""
    scene = ts.dam_break(dx=0.1)
    a = _run_steps(scene, 2)
    s, count = a.solver, a.solver.compiled_kernel_count()
    scene.neighbour_skin = 0.12
    b = _run_steps(scene, 2)
    assert b.solver is s and s.compiled_kernel_count() == count
    assert abs(s.prm.skin_length[None] - 0.12 * 2.0 * float(b.arrays["h"].min())) < 1e-6
    scene.neighbour_skin = 0.3
    c = _run_steps(scene, 2)
    assert c.solver is not s and c.solver.K > s.K


def test_another_dx_below_the_capacity_floor_compiles_nothing():
    """A user who refines a small scene and runs it again in the same session (dam break
    dx 0.1 -> 0.05 -> 0.03: 716, 1,796 and 3,843 particles, walls included) gets the same
    solver back and compiles no kernel: every count up to kinds.SMALLEST_PARTICLES shares
    one capacity (before the floor, each power of two from 1,024 was a solver of its own,
    25-30 s of compiling each).  Beyond the floor it is another capacity."""
    from taichi_sph.core import kinds
    a = _run_steps(ts.dam_break(dx=0.1), 2)
    s, count = a.solver, a.solver.compiled_kernel_count()
    sizes = [a.info["n_total"]]
    for dx in (0.05, 0.03):
        b = _run_steps(ts.dam_break(dx=dx), 2)
        assert b.solver is s and s.compiled_kernel_count() == count, dx
        sizes.append(b.info["n_total"])
    assert sizes[2] > 4 * sizes[0]  # the old buckets: 1,024, 2,048 and 4,096
    assert s.capacity == kinds.SMALLEST_PARTICLES
    assert kinds.capacity(kinds.SMALLEST_PARTICLES + 1, kinds.SMALLEST_PARTICLES) \
        == 2 * kinds.SMALLEST_PARTICLES


def test_one_thread_compiles_serial_loops():
    """The session runs Taichi on one CPU thread (conftest), where the solver's loops are
    compiled serial (core.runtime.serial_loops: no thread-pool dispatch per loop); the
    tests therefore run the serial path, and tests/test_golden.py holds it to the stored
    states of the parallel one."""
    from taichi_sph.core import runtime
    s = _run_steps(ts.dam_break(dx=0.1), 1).solver
    assert runtime.serial_loops() and s.serial and s.grid.serial
