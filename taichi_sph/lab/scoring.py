"""How each scene of a study is scored against its reference (the study's METRICS): a
Metric fixes what the comparison needs (`prepare`: t_end, windows) and drives the run
(`measure`), returning {'error': ..., 'quantity': ..., ...}; the arithmetic is in
analysis/metrics.py and analysis/impact.py.

  hydrostatic_tank  max over samples (every 0.05 s from gravity_ramp + 0.1 s on) and depth
                    bins (rows of height dx, at least 3 h below the surface) of
                    |mean P - rho g (H - y)| / (rho g H)
  dam_break         max |Z - Z_MPS(T)| for 0.5 <= T <= 2.5 (Z: surge front / column width,
                    against Koshizuka & Oka's MPS curve; koshizuka_oka variant)
  zhao1996, wedge_entry, oger2005 (body scenes, `converged = True`): the distance of the
                    run's quantity to the study's converged value (lab/study.py,
                    `judge_against_converged`: Richardson-extrapolated where the finest three
                    spacings are monotone, else the finest run's), relative; the distance
                    outside the theory band is kept as `theory_error` (0 anywhere inside a
                    band 1.6x wide, so it cannot rank runs)
Quantities: peak deceleration (zhao1996: F_y / M, 1 ms mean), mean F / F_Wagner over the
window (wedge_entry), peak F_y / M of the heeled wedge (oger2005), mean front position over
the window (dam_break), the pressure error itself (hydrostatic_tank).
"""
import math

import numpy as np

from ..analysis import impact, theory
from ..analysis.metrics import (band_distance, dam_break_front_error, drop_bands,
                                hydrostatic_error,
                                wedge_drop_peak, wedge_entry_band)
from ..core.errors import SceneError

SAMPLE_T = 0.05      # dam break sampling interval in units of T


def _fluid_x(sim):
    p = sim.particles()
    return p["position"][p["kind"] == 0].astype(np.float64)


class Metric:
    """How a scene is scored: `prepare` fixes what the comparison needs (t_end, checks),
    `measure` drives the run and returns {'error': ..., 'quantity': ..., ...}."""
    scene = ""
    error_label = ""
    quantity_label = ""
    band = None  # (lo, hi) of the quantity, if the reference is a band (for plots)
    convergence_keys = ("quantity",)  # row keys whose observed order with dx is reported
    converged = False  # True: the study judges `quantity` against its converged value

    def required_t_end(self, scene):
        return scene.t_end

    def prepare(self, scene, t_end_given):
        need = self.required_t_end(scene)
        if t_end_given:
            if scene.t_end < need - 1e-12:
                raise SceneError("t_end", scene.t_end,
                                 f">= {need:.6g} s for scene {self.scene}'s reference window")
        else:
            scene.t_end = need
        scene.output_interval = 0.0

    def measure(self, sim):
        raise NotImplementedError


class HydrostaticMetric(Metric):
    scene = "hydrostatic_tank"
    error_label = "max |P - rho g (H - y)| / (rho g H), depth-binned"
    quantity_label = "pressure error"

    def prepare(self, scene, t_end_given):
        super().prepare(scene, t_end_given)
        if scene.t_end < scene.gravity_ramp + 0.1 + SAMPLE_T - 1e-12:
            raise SceneError("t_end", scene.t_end, f">= gravity_ramp + 0.15 s = "
                             f"{scene.gravity_ramp + 0.15:.4g} s (the error is measured "
                             f"from 0.1 s after the ramp)")

    def measure(self, sim):
        sc = sim.scene
        H = sc.info["depth"]
        rho0 = sc.phases[0].rho0
        g = abs(sc.gravity[1])
        t0 = sc.gravity_ramp + 0.1
        worst, n_samples, ke = 0.0, 0, 0.0
        for t in np.arange(t0, sc.t_end + 1e-9, 0.05):
            sim.advance_to(t)
            p = sim.particles()
            f = p["kind"] == 0
            x = p["position"][f].astype(np.float64)
            pr = p["pressure"][f].astype(np.float64)
            worst = max(worst, hydrostatic_error(x, pr, H, rho0, g, sc.dx, sc.h))
            v = p["velocity"][f].astype(np.float64)
            ke = 0.5 * float((p["mass"][f] * (v * v).sum(1)).sum())
            n_samples += 1
        return {"error": worst, "quantity": worst, "kinetic_energy_end": ke,
                "samples": n_samples}


class DamBreakMetric(Metric):
    scene = "dam_break"
    error_label = "max |Z - Z_MPS| over 0.5 <= T <= 2.5 [column widths]"
    quantity_label = "mean front Z over 0.5 <= T <= 2.5"
    convergence_keys = ("quantity", "front_T2")
    T_LO, T_HI = 0.5, 2.5

    def required_t_end(self, scene):
        return self.T_HI * scene.info["time_scale"]

    def prepare(self, scene, t_end_given):
        if scene.info.get("variant") != "koshizuka_oka":
            raise SceneError("variant", scene.info.get("variant"),
                             "koshizuka_oka (the variant with the MPS reference)")
        super().prepare(scene, t_end_given)

    def measure(self, sim):
        sc = sim.scene
        a, tau = sc.info["column_width"], sc.info["time_scale"]
        T, Z = [], []
        for Ts in np.arange(0.0, self.T_HI + 1e-9, SAMPLE_T):
            sim.advance_to(Ts * tau)
            x = _fluid_x(sim)
            T.append(sim.time / tau)
            Z.append(x[:, 0].max() / a)
        return dict(dam_break_front_error(np.array(T), np.array(Z), self.T_LO, self.T_HI),
                    T=T, Z=Z)


class _BodyMetric(Metric):
    def _series(self, sim):
        return sim.bodies()[sim.scene.bodies[0].name]


class ZhaoMetric(_BodyMetric):
    scene = "zhao1996"
    error_label = "|peak deceleration - converged| / converged"
    quantity_label = "peak deceleration [m/s^2]"
    convergence_keys = ("quantity", "velocity_drop")
    converged = True

    def prepare(self, scene, t_end_given):
        super().prepare(scene, t_end_given)
        self.band = drop_bands(scene.info, scene.info["deadrise_deg"])[0]

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        r = wedge_drop_peak(h["time"], h["force"][:, 1], sc.info, sc.info["deadrise_deg"])
        r["theory_error"] = r["error"]
        return r


class WedgeEntryMetric(_BodyMetric):
    scene = "wedge_entry"
    error_label = "|mean F / F_Wagner - converged| / converged"
    quantity_label = "mean F / F_Wagner over the window"
    band = (4.0 / math.pi**2, 1.0)
    converged = True

    @staticmethod
    def window(scene):
        V = scene.info["velocity"]
        half = 0.5 * scene.info["breadth"]
        t_knuckle = half / float(theory.wetted_half_width(1.0, V, scene.info["deadrise_deg"],
                                                          "wagner"))
        # penetration from 3 dx to 2.5 mm before the knuckles wet (0.5 ms at 5 m/s)
        return 3.0 * scene.dx / V, t_knuckle - 2.5e-3 / V, t_knuckle

    def required_t_end(self, scene):
        return self.window(scene)[2] + 5e-3 / scene.info["velocity"]

    def prepare(self, scene, t_end_given):
        lo, hi, _ = self.window(scene)
        V = scene.info["velocity"]
        if (hi - lo) * V < 0.5 * scene.dx:
            raise SceneError("dx", scene.dx, f"fine enough that the comparison window "
                             f"(penetration 3 dx = {3 * scene.dx:.4g} m .. "
                             f"{hi * V:.4g} m, 2.5 mm before the knuckles wet) is at least "
                             f"dx / 2 long (dx <= {hi * V / 3.5:.4g} m)")
        super().prepare(scene, t_end_given)

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        lo, hi, _ = self.window(sc)
        r = wedge_entry_band(h["time"], h["force"][:, 1], sc.info["velocity"],
                             sc.info["deadrise_deg"], lo, hi)
        r["theory_error"] = r["error"]
        return r


class OgerMetric(_BodyMetric):
    """The heeled wedge: peak F_y / M (1 ms mean) after keel contact, judged in a study
    against the converged value; `theory_error` is its distance outside momentum theory
    for the section simulated (analysis/impact.section_theory: per side, von Karman ..
    Wagner)."""
    scene = "oger2005"
    error_label = "|peak F/M - converged| / converged"
    quantity_label = "peak F_y / M, 1 ms mean [m/s^2]"
    convergence_keys = ("quantity", "peak_after_contact", "half_peak_time", "load_at_contact")
    converged = True

    def required_t_end(self, scene):
        return 0.39

    def prepare(self, scene, t_end_given):
        super().prepare(scene, t_end_given)
        th = impact.section_theory(scene.info, 0.5 * scene.info["breadth"])
        self.band = (th["von_karman"]["peak_deceleration"], th["wagner"]["peak_deceleration"])

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        r = impact.impact_metrics(h, sc.bodies[0], sc.info)
        r = {k: v for k, v in r.items() if not isinstance(v, bool)}
        r["quantity"] = r["peak"]
        r["theory_error"] = r["error"] = band_distance(r["peak"], *self.band)
        return r


METRICS = {m.scene: m for m in (HydrostaticMetric, DamBreakMetric, ZhaoMetric,
                                WedgeEntryMetric, OgerMetric)}

