"""The time step, written out in order (the one place to read the algorithm).

Both schemes evaluate the rates once per step and rebuild the cell list once per step.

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


def forces(s):
    """Wall pressure, then dv/dt, then body loads (densities and P already current)."""
    n = s.n
    s.wall_pressure(n)              # Adami extrapolation onto wall and body particles
    s.fluid_rates(n, True, False)   # dv/dt, eq. 11 or 16 (+ artificial viscosity)
    if s.n_bodies_host:
        s.body_loads(n)             # F, tau = -sum of pair forces on the body; Newton-Euler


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
    n = s.n
    s.kick(n, 0.5)                  # v_{n+1/2}
    s.drift(n)                      # x_{n+1}, bodies placed
    s.advance_clock()
    s.rebuild_grid()                # counting sort + re-order of all particle fields
    s.fluid_rates(n, False, True)   # drho/dt, eq. 12 or 17 (+ delta-SPH)
    s.advance_density(n)            # rho_{n+1}, P = Tait(rho) (eq. 3)
    forces(s)
    s.kick(n, 0.5)                  # v_{n+1}
    s.time_step_and_checks(n)


def step_predictor_corrector(s):
    n = s.n
    s.predict(n)                    # (x, v, rho)* from the previous rates, bodies too
    s.rebuild_grid()
    s.equation_of_state(n)          # P* = Tait(rho*)
    s.wall_pressure(n)
    s.fluid_rates(n, True, True)    # a*, drho* in one neighbour pass
    if s.n_bodies_host:
        s.body_loads(n)
    s.correct(n)                    # (x, v, rho)_{n+1}
    s.advance_clock()
    s.time_step_and_checks(n)


STEPS = {"symplectic": step_symplectic, "predictor_corrector": step_predictor_corrector}
