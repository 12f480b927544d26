"""The particle solver: the structure-of-arrays particle and body fields, declared once here,
and their loading and read-back.  The kernels of one time step are its parts (mixins over
these fields): `neighbours.py` (cell list and neighbour lists), `passes.py` (equation of
state, wall pressure, fluid rates, the integrator's updates, time step and faults),
`bodies.py` (rigid-body loads, contact, placement, body series and hull sensors); the order
in which they run is written out in `integrator.py`.

Static choices (they change the code path, so they are compile-time): precision, formulation,
variable smoothing length, delta-SPH on/off (and its hydrostatic correction), whether
predictor-corrector state is kept, and the maximum number of phases and bodies.  Everything
a user tweaks between runs (gravity and its ramp, viscosity alpha, delta, CFL, background
pressure, phase constants, body mass and inertia) lives in fields, so changing it costs no
recompilation.
"""
import numpy as np
import taichi as ti

from . import runtime
from .grid import NeighbourGrid
from .kinds import (BODY, ERR_BODY_OUT, ERR_ESCAPE, ERR_IN_BODY, ERR_NAN,  # noqa: F401
                    ERR_NEIGHBOURS, ERR_SPEED, FLUID, HIST, HIST_COLS, KIND_NAMES, MAX_SENSORS,
                    MAX_VERTICES, N_ERR, WALL)
from .neighbours import NeighbourPasses
from .passes import FluidPasses
from .bodies import BodyPasses


# The runtime parameters, one Taichi struct field `Solver.prm` (float64, 0-d): each is read
# by the kernels as self.prm.<name>[None], so changing one costs no recompilation.
RUNTIME_PARAMETERS = {
    "gravity": (2, "gravity vector g [m/s^2]"),
    "gravity_ramp": (1, "g ramped in smoothly over this time [s] (0: at once)"),
    "alpha": (1, "Monaghan artificial viscosity alpha (Scene.viscosity)"),
    "delta": (1, "delta-SPH coefficient"),
    "cfl": (1, "Courant number of the acoustic time-step limit"),
    "background_pressure": (1, "P_b shared by the phases [Pa]"),
    "domain_lo": (2, "lower corner of the domain; a particle outside is a fault [m]"),
    "domain_hi": (2, "upper corner of the domain [m]"),
    "body_tolerance": (1, "d = dx/2: contact with a body's outline, and the fault depth [m]"),
    "repulsion_radius": (1, "penetration guard radius r0 over h (0: off)"),
    "contact_release_time": (1, "a contact impulse reaches the body over this time [s]"),
    "skin_length": (1, "S: the neighbour lists reach 2 h_ij + S (neighbours.py) [m]"),
}


@ti.data_oriented
class Solver(NeighbourPasses, FluidPasses, BodyPasses):

    def __init__(self, capacity, cell_capacity, precision="f32", formulation="multiphase",
                 variable_h=False, delta_on=False, predictor_corrector=False,
                 max_phases=4, max_bodies=0, kernel="cubic_spline", max_neighbours=48):
        self.capacity = capacity
        self.K = max_neighbours  # neighbour-list slots per fluid particle (static)
        self.serial = runtime.serial_loops()  # one CPU thread: serial loops (static)
        self.wendland = kernel == "wendland_c2"  # smoothing kernel (kernel.py), static
        self.real = ti.f32 if precision == "f32" else ti.f64
        self.precision = precision
        self.multiphase = formulation in ("multiphase", "acoustic_interface")  # eqs. 16-17
        self.acoustic = formulation == "acoustic_interface"  # cross-phase pairs: P*, v*
        self.variable_h = bool(variable_h)
        self.delta_on = bool(delta_on)
        self.delta_hydro = delta_on == 2  # delta-SPH less its hydrostatic part
        self.keep_saved = bool(predictor_corrector)
        self.max_phases = max_phases
        self.max_bodies = max_bodies
        self.n = 0
        self.n_bodies_host = 0
        real = self.real
        N = capacity
        # particle fields (structure of arrays)
        self.x = ti.Vector.field(2, real, N)
        self.v = ti.Vector.field(2, real, N)
        self.acc = ti.Vector.field(2, real, N)
        self.rho = ti.field(real, N)
        self.drho = ti.field(real, N)
        self.p = ti.field(real, N)
        self.mass = ti.field(real, N)
        self.vol = ti.field(real, N)       # volume m / rho (boundary particles: dx^2)
        self.h = ti.field(real, N)
        self.phase = ti.field(ti.i32, N)   # fluid phase index; -1 for boundary particles
        self.kind = ti.field(ti.i32, N)    # FLUID, WALL or BODY
        self.pid = ti.field(ti.i32, N)     # index at creation (particles are re-ordered)
        self.body_id = ti.field(ti.i32, N) # -1 unless a body particle
        self.local = ti.Vector.field(2, real, N)  # body frame offset from the body's CoG
        self.nbr = ti.field(ti.i32, N * max_neighbours)  # neighbour list, K slots per particle
        self.ncount = ti.field(ti.i32, N)   # fluid neighbours, nbr[i K + 0 ...]
        self.nbcount = ti.field(ti.i32, N)  # boundary neighbours, nbr[i K + K - 1 ...] down
        self.ncand = ti.field(ti.i32, N)    # candidates scanned at the last build
        self.x_ref = ti.Vector.field(2, real, N)  # positions at the last list build
        self.moved = ti.field(real, ())     # largest |x - x_ref| (neighbours.f_decide_rebuild)
        self.missing = ti.field(ti.i32, ())  # a pair the lists lack is inside the support
        self.far = ti.field(ti.i32, N)       # the particles past S/2, which look for one
        self.n_far = ti.field(ti.i32, ())
        # distances the looks evaluated since the last build, and the last build's
        # (its candidates): a step looks only while the first is below the second
        self.look_spent = ti.field(ti.i64, ())
        self.build_spent = ti.field(ti.i64, ())
        self.rebuild_now = ti.field(ti.i32, ())  # this step rebuilds the lists (1) or not
        self.reorder_now = ti.field(ti.i32, ())  # ... and re-orders the fields
        self.builds = ti.field(ti.i64, ())  # list builds by the steps of the run
        self.rho_w = ti.field(real, (N, max_phases))
        self.p_w = ti.field(real, (N, max_phases))  # boundary pressure seen by each phase
        if self.keep_saved:
            self.xn = ti.Vector.field(2, real, N)
            self.vn = ti.Vector.field(2, real, N)
            self.rhon = ti.field(real, N)
        # permutation scratch
        self._tv = [ti.Vector.field(2, real, N) for _ in range(6 if self.keep_saved else 4)]
        self._ts = [ti.field(real, N) for _ in range(5 if self.keep_saved else 4)]
        self._ti = [ti.field(ti.i32, N) for _ in range(4)]
        # phases
        self.n_phases = ti.field(ti.i32, ())
        self.ph_rho0 = ti.field(real, max_phases)
        self.ph_c0 = ti.field(real, max_phases)
        self.ph_gamma = ti.field(real, max_phases)
        self.ph_kappa = ti.field(real, max_phases)
        # 2 Z_b / (Z_a + Z_b) for phases a, b (Z = rho0 c0, the acoustic impedance): the
        # weights of the interface state (formulation.py), 1 for a = b
        self.ph_zw = ti.field(real, (max_phases, max_phases))
        self.ph_pb = ti.field(real, max_phases)   # each phase's background pressure
        self._own_pb = []                         # Phase.background_pressure (None: shared)
        # runtime parameters, clock, errors
        self.prm = ti.Struct.field({k: (ti.types.vector(2, ti.f64) if dim == 2 else ti.f64)
                                    for k, (dim, _) in RUNTIME_PARAMETERS.items()}, shape=())
        self.t = ti.field(ti.f64, ())
        self.dt = ti.field(ti.f64, ())
        self.dtmin = ti.field(ti.f64, ())
        self.err = ti.field(ti.i32, N_ERR)
        self.err_pid = ti.field(ti.i32, N_ERR)
        self.fault = ti.field(ti.i32, ())  # any err flag set (f_time_step_and_checks)
        # rigid bodies (always float64: few of them, and their time series are the output)
        nb = max(max_bodies, 1)
        self.n_bodies = ti.field(ti.i32, ())
        self.bpos = ti.Vector.field(2, ti.f64, nb)
        self.bang = ti.field(ti.f64, nb)
        self.bvel = ti.Vector.field(2, ti.f64, nb)
        self.bomg = ti.field(ti.f64, nb)
        self.bacc = ti.Vector.field(2, ti.f64, nb)
        self.balp = ti.field(ti.f64, nb)
        self.bforce = ti.Vector.field(2, ti.f64, nb)
        self.btorque = ti.field(ti.f64, nb)
        self.bmass = ti.field(ti.f64, nb)
        self.binertia = ti.field(ti.f64, nb)
        self.bfree = ti.Vector.field(3, ti.i32, nb)  # x, y, angle: 1 free, 0 prescribed
        self.bpos0 = ti.Vector.field(2, ti.f64, nb)
        self.bang0 = ti.field(ti.f64, nb)
        self.bvel0 = ti.Vector.field(2, ti.f64, nb)
        self.bomg0 = ti.field(ti.f64, nb)
        self.bpoly = ti.Vector.field(2, ti.f64, (nb, MAX_VERTICES))  # body frame outline
        self.bnv = ti.field(ti.i32, nb)
        self.brad = ti.field(ti.f64, nb)  # circumradius about the CoG
        self.bimp = ti.Vector.field(2, ti.f64, nb)  # contact impulse not yet applied
        self.bimp_t = ti.field(ti.f64, nb)         # its moment about the CoG
        self.n_kept_out = ti.field(ti.i64, max_phases)  # contacts (f_keep_out_of_bodies)
        self.sens_local = ti.Vector.field(2, ti.f64, (nb, MAX_SENSORS))  # body frame points
        self.sens_n = ti.field(ti.i32, nb)
        self.sens_h = ti.field(ti.f64, nb)  # smoothing length of the body's particles
        # body rows, then the sensors' pressures (columns HIST_COLS ...)
        self.bhist = ti.field(ti.f64, (HIST, nb, HIST_COLS + MAX_SENSORS))
        self.grid = NeighbourGrid(capacity, cell_capacity,
                                  h=self.h if self.variable_h else None)

    def load(self, arrays, phases, bodies, grid_lo, grid_hi, cell, domain, params):
        """Copy a particle set (dict of NumPy arrays) and the run's parameters in."""
        n = len(arrays["x"])
        if n > self.capacity:
            raise ValueError(f"{n} particles exceed solver capacity {self.capacity}")
        if len(phases) > self.max_phases:
            raise ValueError(f"{len(phases)} phases exceed the maximum of {self.max_phases}")
        if len(bodies) > self.max_bodies:
            raise ValueError(f"{len(bodies)} bodies exceed the maximum of {self.max_bodies}")
        self.n = n
        N = self.capacity

        def pad(a, shape_tail=(), dtype=None):
            out = np.zeros((N,) + shape_tail, dtype=dtype or a.dtype)
            out[:n] = a
            return out

        f = np.float32 if self.precision == "f32" else np.float64
        self.x.from_numpy(pad(arrays["x"].astype(f), (2,)))
        self.v.from_numpy(pad(arrays["v"].astype(f), (2,)))
        self.acc.from_numpy(np.zeros((N, 2), f))
        self.rho.from_numpy(pad(arrays["rho"].astype(f)))
        self.drho.from_numpy(np.zeros(N, f))
        self.p.from_numpy(np.zeros(N, f))
        self.mass.from_numpy(pad(arrays["mass"].astype(f)))
        self.vol.from_numpy(pad(arrays["vol"].astype(f)))
        self.h.from_numpy(pad(arrays["h"].astype(f)))
        self.phase.from_numpy(pad(arrays["phase"].astype(np.int32)))
        self.kind.from_numpy(pad(arrays["kind"].astype(np.int32)))
        self.pid.from_numpy(pad(np.arange(n, dtype=np.int32)))
        self.body_id.from_numpy(pad(arrays["body_id"].astype(np.int32)))
        self.local.from_numpy(pad(arrays["local"].astype(f), (2,)))
        self.set_phases(phases)
        self.n_bodies[None] = len(bodies)
        self.n_bodies_host = len(bodies)
        for b, body in enumerate(bodies):
            self.bpos[b] = body["pos"]
            self.bang[b] = body["angle"]
            self.bvel[b] = body["vel"]
            self.bomg[b] = body["omega"]
            self.bacc[b] = (0.0, 0.0)
            self.balp[b] = 0.0
            self.bmass[b] = body["mass"]
            self.binertia[b] = body["inertia"]
            self.bfree[b] = body["free"]
            verts = np.asarray(body["vertices"], dtype=np.float64)
            self.bnv[b] = len(verts)
            self.brad[b] = float(np.linalg.norm(verts, axis=1).max())
            for k, vtx in enumerate(verts):
                self.bpoly[b, k] = vtx
            sens = np.asarray(body.get("sensors", ()), dtype=np.float64).reshape(-1, 2)
            self.sens_n[b] = len(sens)
            for k, q in enumerate(sens):
                self.sens_local[b, k] = q
            own = arrays["body_id"] == b
            self.sens_h[b] = float(arrays["h"][own].max()) if own.any() else 0.0
        self.grid.configure(grid_lo, grid_hi, cell)
        hf = arrays["h"].astype(f)  # as the h field holds them: the grid's reach (grid.py)
        self.grid.set_h_range(hf.min(), hf.max())
        self.set_params(**params)
        self.prm.domain_lo[None] = domain[0]
        self.prm.domain_hi[None] = domain[1]
        self.prm.body_tolerance[None] = params.get("body_tolerance", 0.0)
        self.prm.repulsion_radius[None] = params.get("repulsion_radius", 0.0)  # r0 / h
        self.prm.contact_release_time[None] = params.get("contact_release_time", 0.0)
        self.prm.skin_length[None] = params.get("skin_length", 0.0)
        self.builds[None] = 0
        self.look_spent[None] = 0
        self.n_kept_out.fill(0)
        self.bimp.fill(0.0)
        self.bimp_t.fill(0.0)
        self.t[None] = params.get("t0", 0.0)
        self.dt[None] = 0.0
        self.clear_errors()

    @property
    def list_builds(self):
        """Neighbour-list builds by the steps of the run (neighbours.f_decide_rebuild; a
        continued run counts from the run's start)."""
        return int(self.builds[None])

    def set_phases(self, phases):
        self.n_phases[None] = len(phases)
        for k, ph in enumerate(phases):
            self.ph_rho0[k] = ph.rho0
            self.ph_c0[k] = ph.c0
            self.ph_gamma[k] = ph.gamma
            self.ph_kappa[k] = ph.kappa
        z = [ph.rho0 * ph.c0 for ph in phases]
        for a in range(len(phases)):
            for b in range(len(phases)):
                self.ph_zw[a, b] = 1.0 if a == b else 2.0 * z[b] / (z[a] + z[b])
        self._own_pb = [getattr(ph, "background_pressure", None) for ph in phases]

    def set_params(self, *, gravity, gravity_ramp, alpha, delta, cfl, background_pressure,
                   **_ignored):
        """The runtime parameters, every one given: their defaults are the Scene's
        (scenes/model.py SPECS, which Simulation passes), not repeated here."""
        self.prm.gravity[None] = gravity
        self.prm.gravity_ramp[None] = gravity_ramp
        self.prm.alpha[None] = alpha
        self.prm.delta[None] = delta
        self.prm.cfl[None] = cfl
        self.prm.background_pressure[None] = background_pressure
        for k, own in enumerate(self._own_pb):
            self.ph_pb[k] = background_pressure if own is None else own

    def clear_errors(self):
        self.err.fill(0)
        self.err_pid.fill(-1)
        self.fault[None] = 0

    @ti.func
    def gravity64(self):
        """g(t) = g (1 - cos(pi t / t_ramp)) / 2 for t < t_ramp, then g: a smooth ramp leaves
        a residual acoustic oscillation ~ (pi / omega t_ramp)^2 instead of ~ 2 / (omega t_ramp)
        for a linear one."""
        ramp = ti.cast(1.0, ti.f64)
        tr = self.prm.gravity_ramp[None]
        if tr > 0.0 and self.t[None] < tr:
            ramp = 0.5 * (1.0 - ti.cos(3.141592653589793 * self.t[None] / tr))
        g = self.prm.gravity[None]
        return ti.Vector([g[0] * ramp, g[1] * ramp])

    @ti.func
    def gravity(self):
        """gravity64 in the solver's precision."""
        return ti.cast(self.gravity64(), self.real)

    def particles(self):
        """A snapshot as NumPy arrays, in creation order (by pid)."""
        n = self.n
        order = np.argsort(self.pid.to_numpy()[:n])
        out = {
            "position": self.x.to_numpy()[:n][order],
            "velocity": self.v.to_numpy()[:n][order],
            "density": self.rho.to_numpy()[:n][order],
            "pressure": self.p.to_numpy()[:n][order],
            "mass": self.mass.to_numpy()[:n][order],
            "phase": self.phase.to_numpy()[:n][order],
            "kind": self.kind.to_numpy()[:n][order],
        }
        return out

    def bodies_state(self):
        nb = self.n_bodies[None]
        res = []
        for b in range(nb):
            res.append({
                "position": np.array(self.bpos[b]), "angle": float(self.bang[b]),
                "velocity": np.array(self.bvel[b]), "angular_velocity": float(self.bomg[b]),
                "acceleration": np.array(self.bacc[b]),
                "angular_acceleration": float(self.balp[b]),
                "force": np.array(self.bforce[b]), "torque": float(self.btorque[b]),
            })
        return res

    def compiled_kernel_count(self):
        """How many kernel instantiations the solver's kernels hold: its own methods, the
        cell list's and the integrator's step kernels (for no-recompile tests)."""
        from . import integrator
        fns = [getattr(cls, name) for cls in (Solver, NeighbourGrid) for name in dir(cls)]
        fns += list(integrator.STEPS.values())
        total = 0
        for fn in fns:
            prim = getattr(fn, "_primal", None)
            if prim is not None and hasattr(prim, "compiled_kernels"):
                total += len(prim.compiled_kernels)
        return total
