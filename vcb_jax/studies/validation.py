"""Seed paper Sec. 3: validation on the Yang, Lin & Yau (2004) beam (paper Fig. 3).

A sprung mass (1200 kg, 500 kN/m, undamped) crosses a 25 m simply supported beam at
10 m/s. Our crossing (every mode, dt = 1 ms) is compared with two exact references:

* the vehicle response of Yang, Lin & Yau (2004) (``closed_forms.yang2004_vehicle_acceleration``:
  first mode, moving-force bridge, docs/theory.md §4), integrated twice from rest for the body
  velocity and displacement;
* the mid-span velocity and acceleration of the beam under the moving weight -mv g (exact
  modal series, the time derivatives of ``closed_forms.moving_force_modal``).
"""

from __future__ import annotations

import numpy as np

from vcb_jax.crossing.simulate import GRAVITY
from vcb_jax.fe import closed_forms as cf
from vcb_jax.fe.modal import natural_frequencies
from vcb_jax.presets import yang2004
from vcb_jax.studies.common import new_figure, result, save_figure, study
from vcb_jax.studies.engine import Case, check, run_cases, spectrum

SERIES_MODES = 200
"""Terms of the moving-force modal series used as the bridge reference."""


def moving_force_midspan(L, EI, m, F, v, t, x, n_modes=SERIES_MODES):
    """Deflection, velocity and acceleration at x (m, m/s, m/s^2, up +) of a simply supported
    beam under a constant force F (N, up +) entering at t = 0 at speed v, beam at rest.

    Exact modal series (the one of ``closed_forms.moving_force_modal``) and its time
    derivatives: q_n = A_n (sin W t - (W/w) sin w t), A_n = 2F/(m L (w^2 - W^2)),
    q_n' = A_n W (cos W t - cos w t), q_n'' = A_n W (w sin w t - W sin W t).
    """
    t = np.asarray(t)[:, None]
    n = np.arange(1, n_modes + 1)
    w = (n * np.pi / L) ** 2 * np.sqrt(EI / m)
    W = n * np.pi * v / L
    A = 2 * F / (m * L) / (w**2 - W**2)
    shape = np.sin(n * np.pi * x / L)
    q = A * (np.sin(W * t) - W / w * np.sin(w * t))
    qd = A * W * (np.cos(W * t) - np.cos(w * t))
    qdd = A * W * (w * np.sin(w * t) - W * np.sin(W * t))
    return (q * shape).sum(1), (qd * shape).sum(1), (qdd * shape).sum(1)


def _integrate_from_rest(t, acc):
    """Velocity and displacement from an acceleration history, starting at rest (trapezoid)."""
    dt = np.diff(t)
    vel = np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dt)])
    disp = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt)])
    return vel, disp


def _nrmse(ours, ref):
    """RMS difference over the RMS of the reference (dimensionless)."""
    return float(np.sqrt(np.mean((ours - ref) ** 2)) / np.sqrt(np.mean(ref**2)))


@study("validation", section="Sec. 3", figures="Fig. 3",
       title="Validation on the Yang-Lin-Yau (2004) beam",
       full=dict(dt=1e-3, n_modes=None, amplitude_tolerance=0.1),
       quick=dict())
def validation(settings, out, show_progress):
    """The Sec. 3 validation study (settings from ``@study``, numbers in a ``result``).

    Long because it is the whole study in the paper's order: the cases, the checks
    against the paper, the figure and the report table.
    """
    sc = yang2004()
    br, veh = sc.bridge, sc.vehicle
    L = br.spans[0]
    EI = float(br.section.EI0)
    m = float(br.section.m)
    mv, kv, v = float(veh.mass), float(veh.stiffness), float(veh.speed)
    dt = float(settings["dt"])
    # the crossing kernel of vcb.simulate, through the batch engine (one case)
    rec = run_cases([Case(br, veh, label="yang2004")], dt_max=dt, probe=L / 2,
                    n_modes=settings["n_modes"], chunk=1, desc="validation", show_progress=show_progress)
    dt = float(rec.dt[0])
    t = rec.t(0)
    ours = dict(vehicle_disp=rec.vehicle_disp[0], vehicle_vel=rec.vehicle_vel[0],
                vehicle_acc=rec.vehicle_acc[0], bridge_vel=rec.bridge_vel[0],
                bridge_acc=rec.bridge_acc[0], bridge_disp=rec.bridge_disp[0])
    acc_cf = cf.yang2004_vehicle_acceleration(t, L, EI, m, mv, kv, v, g=GRAVITY)
    vel_cf, disp_cf = _integrate_from_rest(t, acc_cf)
    w_mf, wd_mf, wdd_mf = moving_force_midspan(L, EI, m, -mv * GRAVITY, v, t, L / 2)
    ref = dict(vehicle_disp=disp_cf, vehicle_vel=vel_cf, vehicle_acc=acc_cf, bridge_vel=wd_mf,
               bridge_acc=wdd_mf, bridge_disp=w_mf)
    nrmse = {k: _nrmse(ours[k], ref[k]) for k in ref}
    # docs/theory.md §4: the closed form is a frequency and amplitude oracle, not pointwise
    # (its phase drifts), so the verdict uses the peak amplitudes; nrmse is reported only
    amp = {k: float(np.abs(ours[k]).max() / np.abs(ref[k]).max() - 1.0) for k in ref}
    f_fe = float(natural_frequencies(br, 1)[0])
    lines = cf.yang2004_lines(L, EI, m, mv, kv, v)
    f, a = spectrum(ours["vehicle_acc"], dt, f_max=5.0)
    f_peak = float(f[np.argmax(a)])
    paper = dict(sc.paper)
    tol = float(settings["amplitude_tolerance"])
    checks = [
        check("bridge fundamental frequency (Hz) against our Euler-Bernoulli closed form (docs/theory.md §4; "
              "the paper prints no value)", f_fe, paper["f_bridge"], tolerance=5e-5, unit="Hz",
              explanation="20 Hermite elements give the Euler-Bernoulli f1 to ~1e-6"),
        check("vehicle frequency sqrt(kv/mv)/2pi (Hz) against our closed form (arithmetic on the inputs)",
              float(veh.frequency), paper["f_vehicle"],
              tolerance=5e-5, unit="Hz"),
        check("closed-form lines of the vehicle spectrum: driving v/L, f_b - v/(2L), f_b + v/(2L) (Hz), "
              "against our closed form (arithmetic on the inputs)",
              [lines["driving"], lines["lower"], lines["upper"]], list(paper["lines"]),
              tolerance=5e-4, unit="Hz",
              explanation="closed-form lines of docs/theory.md §4 (printed to 3 decimals)"),
        check(f"peak vehicle acceleration matches the Yang (2004) solution (paper Fig. 3): "
              f"|max ours / max closed form - 1| <= {tol:g}", amp["vehicle_acc"], None,
              agrees=abs(amp["vehicle_acc"]) <= tol,
              explanation="the closed form keeps the first mode only and neglects the "
                          "vehicle-bridge interaction (mass ratio mv/(m L) = 1 %)"),
        check(f"peak mid-span velocity matches the moving-force series: |max ours / max series "
              f"- 1| <= {tol:g}", amp["bridge_vel"], None, agrees=abs(amp["bridge_vel"]) <= tol,
              explanation="the sprung mass adds its inertia force to the weight"),
    ]
    rows = [[k.replace("_", " "), f"{np.abs(ours[k]).max():.4g}", f"{np.abs(ref[k]).max():.4g}",
             f"{nrmse[k]:.3f}"] for k in ("bridge_vel", "bridge_acc", "vehicle_disp",
                                          "vehicle_vel", "vehicle_acc")]
    table = dict(columns=["history", "max |ours|", "max |reference|", "normalised RMS diff. "
                          "(phase drift included)"],
                 rows=rows)
    files = []
    if out is not None:
        fig, axes = new_figure(3, 2, height_per_row=2.4)
        panels = [("bridge_vel", "mid-span velocity (m/s)", "moving-force series"),
                  ("bridge_acc", "mid-span acceleration (m/s²)", "moving-force series"),
                  ("vehicle_disp", "vehicle displacement (m)", "Yang et al. (2004)"),
                  ("vehicle_vel", "vehicle velocity (m/s)", "Yang et al. (2004)"),
                  ("vehicle_acc", "vehicle acceleration (m/s²)", "Yang et al. (2004)")]
        for ax, (k, lab, rl) in zip(axes.flat, panels):
            ax.plot(t, ours[k], lw=1.0, label="vcb_jax (FE, sprung mass)")
            ax.plot(t, ref[k], lw=0.9, ls="--", color="k", label=rl)
            ax.set_ylabel(lab, fontsize=8)
            ax.set_xlabel("time (s)", fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        ax = axes.flat[5]
        ax.plot(f, a, lw=1.0)
        for name, val in (("driving", lines["driving"]), ("f_b - v/2L", lines["lower"]),
                          ("f_b + v/2L", lines["upper"]), ("vehicle", lines["vehicle"])):
            ax.axvline(val, ls=":", color="0.3", lw=0.8)
            ax.text(val, ax.get_ylim()[1] * 0.9, name, rotation=90, fontsize=7, va="top")
        ax.set_xlabel("frequency (Hz)", fontsize=8)
        ax.set_ylabel("vehicle acc. spectrum (m/s²)", fontsize=8)
        ax.grid(alpha=0.3)
        fig.suptitle("Sec. 3 validation (paper Fig. 3): Yang-Lin-Yau beam, L = 25 m, 10 m/s", fontsize=10)
        files.append(save_figure(fig, out, "validation.png"))
    numbers = dict(fe_f1_hz=f_fe, vehicle_frequency_hz=float(veh.frequency), closed_form_lines_hz=lines,
                   vehicle_spectrum_peak_hz=f_peak, nrmse=nrmse, peak_ratio_minus_1=amp,
                   max_abs=dict({f"ours_{k}": float(np.abs(ours[k]).max()) for k in ours},
                                **{f"reference_{k}": float(np.abs(ref[k]).max()) for k in ref}),
                   n_samples=int(t.size), duration_s=float(t[-1]), series_modes=SERIES_MODES)
    return result(varied="nothing (one crossing): our FE crossing against the closed forms",
                  numbers=numbers, checks=checks, table=table, figures=files,
                  paper=dict(f_bridge=paper["f_bridge"], f_vehicle=paper["f_vehicle"],
                             lines=list(paper["lines"])),
                  assumptions=[f"every mode kept, dt = {dt:.6g} s (the record ends as the vehicle "
                               "leaves the beam), smooth road",
                               "reference for the vehicle: Yang, Lin & Yau (2004) closed form; "
                               f"for the bridge: exact moving-force modal series ({SERIES_MODES} modes)",
                               "the 'paper' values of the first three comparisons are our closed forms "
                               "(presets.yang2004), not numbers printed by the paper"])
