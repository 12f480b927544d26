"""The time step, written out in order (the one place to read the algorithm).

Both schemes rebuild the cell list and the neighbour lists when a step needs it (every step
without a neighbour skin; see below).  Each step is one Taichi kernel whose body
calls the solver's phases (ti.func) in order: one launch per step instead of a dozen, which
is what small and medium runs pay for on a CPU (~0.3 ms per launch here).

`symplectic` -- kick-drift-kick leap-frog (velocity Verlet).  Density is a configuration
variable like x: it is advanced with v_{n+1/2}, before the force pass, so the acoustic
(rho, v) system is itself a leap-frog (kicking rho like v would make it forward Euler, which
grows without bound).  This costs a density pass and a force pass per step:
    v       += dt/2 * a_n                           kick    (bodies: V, omega)
    x       += dt * v_{n+1/2}                       drift   (bodies: pose)
    body contact: nothing within dx/4 of a body's outline (Solver.f_keep_out_of_bodies)
    cell list, neighbour lists
    drho/dt at (x_{n+1/2}, v_{n+1/2})               density pass
    rho_{n+1} = rho_n + dt drho;  P = Tait(rho)
    wall pressure, a_{n+1}                          force pass
    body loads
    v       += dt/2 * a_{n+1}                       kick
    dt_{n+1} from CFL / force / viscous limits; fault checks
    the bodies' row of their time series (t, pose, velocities, loads, hull sensors)
The density pass is the midpoint rule of the drift, x_{n+1/2} = x_{n+1} - dt/2 v_{n+1/2}
(each pair's separation r_ij - dt/2 v_ij, on the x_{n+1} neighbour lists: the shift is at
most cfl h |v_ij| / 2c, a few % of h): rho_{n+1} - rho_n = dt drho(x_{n+1/2}, v_{n+1/2}) +
O(dt^3), and the step stays time-reversible.  Taken at x_{n+1}, drho is one-sided (first
order): off by dt/2 d/dt(v_ij . F_ij r_ij) = dt/2 (F_ij |v_ij|^2 + F'_ij (v_ij . r_ij)^2 / r_ij)
per pair (rho_i V_j times), F = W'/r < 0, so a close pair that spins about itself
(v_ij . r_ij ~ 0) loses density every step.  In a splash droplet nothing restores it: the
tension binds the pair tighter (a ~ m (P_i + P_j) / (rho_i rho_j)), it spins faster, and
passes the sound speed (the evidence: docs/design.md, "Density at the drift's midpoint").

`predictor_corrector` -- Monaghan's predictor-corrector (PEC: the predictor reuses the
previous step's rates):
    x*, v*, rho* = (x, v, rho)_n + dt/2 * (v, a, drho)_{n-1/2}     predict
    cell list, neighbour lists, EOS, wall pressure, fluid rates, body loads  (predicted state)
    v_{n+1} = v_n + dt a*,  rho_{n+1} = rho_n + dt drho*,  x_{n+1} = x_n + dt (v_n + v_{n+1})/2
    dt_{n+1}; fault checks; the bodies' row of their time series

Neighbour skin (Scene.neighbour_skin > 0, neighbours.py): the lists are rebuilt only when a
pair they lack would be inside the support (looked for once a particle has moved more than
half the skin since the last build; the predictor-corrector rebuilds at S/2).  The kernel decides it itself after the motion
(f_decide_rebuild: from the positions the rates will use, after the contact put-back, and
for the symplectic density pass dt/2 earlier along v), so the step stays one launch.
Without a skin every step rebuilds.  Either way every REORDER_EVERY-th build re-orders the
particle fields (neighbours.py).
"""

INTEGRATORS = ("symplectic", "predictor_corrector")


import taichi as ti


@ti.func
def _symplectic_motion(s: ti.template(), n):
    s.f_kick_drift(n, 0.5)              # v_{n+1/2}, then x_{n+1}  (bodies: V, omega; pose, placed)
    if ti.static(s.max_bodies > 0):
        s.f_keep_out_of_bodies(n)       # contact: nothing closer than dx/4 to a body's outline
    s.f_advance_clock()


@ti.func
def _symplectic_rates(s: ti.template(), n, rebuild, reorder):
    s.f_rebuild_grid(n * rebuild, reorder, 1)  # counting sort (+ re-order), neighbour lists
    s.f_fluid_rates(n, False, True, 0.5 * s.dt[None])  # drho/dt at x_{n+1/2}, eq. 12 or 17
    s.f_advance_density(n)              # rho_{n+1}; P = Tait(rho), eq. 3
    s.f_wall_pressure(n)                # Adami extrapolation onto wall and body particles
    s.f_fluid_rates(n, True, False, 0.0)  # dv/dt, eq. 11 or 16 (+ viscosity, guard)
    if ti.static(s.max_bodies > 0):
        s.f_body_loads(n)               # F, tau = -sum of pair forces; Newton-Euler
    s.f_time_step_and_checks(n, True)   # v_{n+1} (the kick), then dt_{n+1}; NaN / escape /
                                        # speed / in-body checks


@ti.func
def _pc_motion(s: ti.template(), n):
    s.f_predict(n)                      # (x, v, rho)* from the previous rates, bodies too


@ti.func
def _pc_rates(s: ti.template(), n, rebuild, reorder):
    s.f_rebuild_grid(n * rebuild, reorder, 1)
    s.f_equation_of_state(n)            # P* = Tait(rho*)
    s.f_wall_pressure(n)
    s.f_fluid_rates(n, True, True, 0.0)  # a*, drho* in one neighbour pass
    if ti.static(s.max_bodies > 0):
        s.f_body_loads(n)
    s.f_correct(n)                      # (x, v, rho)_{n+1}
    if ti.static(s.max_bodies > 0):
        s.f_keep_out_of_bodies(n)
    s.f_advance_clock()
    s.f_time_step_and_checks(n, False)


@ti.kernel
def step_symplectic(s: ti.template(), n: ti.i32, row: ti.i32):
    """One symplectic step of the first n particles: a single kernel launch (the sequence
    above), the bodies' state then written to row `row` of their history (bhist)."""
    _symplectic_motion(s, n)
    s.f_decide_rebuild(n, 0.5 * s.dt[None], True)  # skin: rebuild if a pair is missing
    _symplectic_rates(s, n, s.rebuild_now[None], s.reorder_now[None])
    if ti.static(s.max_bodies > 0):
        s.f_record_bodies(row)          # t, pose, velocities, loads, hull sensors


@ti.kernel
def step_predictor_corrector(s: ti.template(), n: ti.i32, row: ti.i32):
    _pc_motion(s, n)
    s.f_decide_rebuild(n, 0.0, False)  # skin: the S/2 rule (neighbours.py)
    _pc_rates(s, n, s.rebuild_now[None], s.reorder_now[None])
    if ti.static(s.max_bodies > 0):
        s.f_record_bodies(row)


def initialise(s):
    """Rates and first dt at the initial state."""
    n = s.n
    s.rebuild_grid()
    s.equation_of_state(n)
    s.wall_pressure(n)
    s.fluid_rates(n, True, True)
    if s.n_bodies_host:
        s.body_loads(n)
    s.time_step_and_checks(n)


STEPS = {"symplectic": step_symplectic, "predictor_corrector": step_predictor_corrector}
