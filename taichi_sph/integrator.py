"""The time step, written out in order (the one place to read the algorithm).

Both schemes rebuild the cell list once per step.  Each step is one Taichi kernel whose body
calls the solver's phases (ti.func) in order: one launch per step instead of a dozen, which
is what small and medium runs pay for on a CPU (~0.3 ms per launch here).

`symplectic` -- kick-drift-kick leap-frog (velocity Verlet).  Density is a configuration
variable like x: it is advanced with v_{n+1/2}, before the force pass, so the acoustic
(rho, v) system is itself a leap-frog (kicking rho like v would make it forward Euler, which
grows without bound).  This costs a density pass and a force pass per step:
    v       += dt/2 * a_n                           kick    (bodies: V, omega)
    x       += dt * v_{n+1/2}                       drift   (bodies: pose)
    cell list; drho/dt at (x_{n+1}, v_{n+1/2})      density pass
    rho_{n+1} = rho_n + dt drho;  P = Tait(rho)
    wall pressure, a_{n+1}, body loads              force pass
    v       += dt/2 * a_{n+1}                       kick
    dt_{n+1} from CFL / force / viscous limits; fault checks

`predictor_corrector` -- Monaghan's predictor-corrector (PEC: the predictor reuses the
previous step's rates):
    x*, v*, rho* = (x, v, rho)_n + dt/2 * (v, a, drho)_{n-1/2}     predict
    cell list, EOS, wall pressure, fluid rates, body loads  at the predicted state
    v_{n+1} = v_n + dt a*,  rho_{n+1} = rho_n + dt drho*,  x_{n+1} = x_n + dt (v_n + v_{n+1})/2
    dt_{n+1}; fault checks
"""

INTEGRATORS = ("symplectic", "predictor_corrector")


import taichi as ti


@ti.kernel
def _step_symplectic(s: ti.template(), n: ti.i32):
    s.f_kick(n, 0.5)                    # v_{n+1/2}                      (bodies: V, omega)
    s.f_drift(n)                        # x_{n+1}                        (bodies: pose, placed)
    s.f_advance_clock()
    s.f_rebuild_grid(n)                 # counting sort + re-order of every particle field
    s.f_fluid_rates(n, False, True)     # drho/dt, eq. 12 or 17 (+ delta-SPH)
    s.f_advance_density(n)              # rho_{n+1}; P = Tait(rho), eq. 3
    s.f_wall_pressure(n)                # Adami extrapolation onto wall and body particles
    s.f_fluid_rates(n, True, False)     # dv/dt, eq. 11 or 16 (+ viscosity, guard)
    if ti.static(s.max_bodies > 0):
        s.f_body_loads(n)               # F, tau = -sum of pair forces; Newton-Euler
    s.f_kick(n, 0.5)                    # v_{n+1}
    s.f_time_step_and_checks(n)         # dt_{n+1}; NaN / escape / speed / in-body checks


@ti.kernel
def _step_predictor_corrector(s: ti.template(), n: ti.i32):
    s.f_predict(n)                      # (x, v, rho)* from the previous rates, bodies too
    s.f_rebuild_grid(n)
    s.f_equation_of_state(n)            # P* = Tait(rho*)
    s.f_wall_pressure(n)
    s.f_fluid_rates(n, True, True)      # a*, drho* in one neighbour pass
    if ti.static(s.max_bodies > 0):
        s.f_body_loads(n)
    s.f_correct(n)                      # (x, v, rho)_{n+1}
    s.f_advance_clock()
    s.f_time_step_and_checks(n)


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


def step_symplectic(s):
    """One symplectic step: a single kernel launch (the sequence above)."""
    _step_symplectic(s, s.n)


def step_predictor_corrector(s):
    _step_predictor_corrector(s, s.n)


STEPS = {"symplectic": step_symplectic, "predictor_corrector": step_predictor_corrector}
