"""Reproduction of the paper's simulation results (Section 5.B, Figs. 3, 4 and 6).

:func:`fig6_runs` runs the four cases of Fig. 6 in-process on the paper's plant
(model 0, Eq. 6) and road (straight, then R = 200 m from s = 100 m) at 20 m/s;
:func:`metrics` reduces them to the numbers the paper quotes. The tuning used is
:data:`PAPER_TUNING` (the paper does not give Q and R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from lanekeep.control.barrier import SafetyBarrier
from lanekeep.control.preview import design_preview
from lanekeep.control.vehicle import VehicleParams
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.study.cases import CONTROLLER_CASES, FIG6_CASES, PAPER_TUNING
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile


def paper_scenario(stop_time: float = 20.0) -> Scenario:
    """Section 5.B: straight road, then a 200 m radius left curve from s = 100 m, 20 m/s."""
    return Scenario(road=straight_then_arc(100.0, 200.0), speed=SpeedProfile(20.0),
                    stop_time=stop_time, model=0, tuning=PAPER_TUNING)


def fig6_runs_ssp(ssp_path, stop_time: float = 20.0) -> dict[str, pd.DataFrame]:
    """The same runs through an SSP package (FMUs, orchestrator); see :func:`fig6_runs`."""
    from lanekeep.system.ssp import run_ssp

    return {name: run_ssp(ssp_path, name, stop_time, plant_parameter_set="paper_road")
            for name in (*FIG6_CASES, "preview_camera")}


def fig6_runs(scenario: Scenario | None = None) -> dict[str, pd.DataFrame]:
    """The four Fig. 6 runs (plus ``preview_camera``: Eq. 22 from the camera polynomial)."""
    scenario = scenario or paper_scenario()
    flags = ("preview_enabled", "barrier_enabled", "preview_source")
    return {name: simulate(scenario.with_tuning(**{f: getattr(CONTROLLER_CASES[name], f)
                                                   for f in flags}))
            for name in (*FIG6_CASES, "preview_camera")}


def kf_decay_step(kf: np.ndarray, fraction: float = 0.05) -> int:
    """First preview step after the peak at which |K_f,j| falls below ``fraction`` of its peak."""
    a = np.abs(kf)
    peak = int(np.argmax(a))
    below = np.nonzero(a[peak:] < fraction * a[peak])[0]
    return int(peak + below[0]) if below.size else -1


def fig3_gains(vehicle: VehicleParams = VehicleParams(), N: int = 100,
               speeds=(8.0, 15.0)) -> dict[float, np.ndarray]:
    """K_f,j over j = 0..N at each speed (Fig. 3), with the paper's tuning."""
    t = PAPER_TUNING
    return {v: design_preview(vehicle, v, np.diag(t.q), t.R, N).Kf for v in speeds}


@dataclass(frozen=True)
class Fig4Setting:
    """The Fig. 4 operating point."""

    vx: float = 20.0
    de_y: float = 0.3
    de_phi: float = -0.1
    c_R: float = 0.0
    gamma: float = 2.0
    e_ym: float = 0.25
    e_phim: float = math.radians(15.0)


def fig4_surfaces(setting: Fig4Setting = Fig4Setting(), n: int = 81,
                  vehicle: VehicleParams = VehicleParams(), dt: float = 0.04) -> dict:
    """delta*, delta_bar and the supervised command over an (e_y, e_phi) grid (Fig. 4)."""
    t = PAPER_TUNING
    g = design_preview(vehicle, setting.vx, np.diag(t.q), t.R, t.N, dt)
    bar = SafetyBarrier(setting.gamma, setting.e_ym, setting.e_phim)
    ey = np.linspace(-setting.e_ym, setting.e_ym, n)
    ephi = np.linspace(-setting.e_phim, setting.e_phim, n)
    ds = np.empty((n, n))
    db = np.empty((n, n))
    dc = np.empty((n, n))
    for i, p in enumerate(ephi):
        for j, y in enumerate(ey):
            x = np.array([y, setting.de_y, p, setting.de_phi])
            ds[i, j] = g.feedback(x) + g.Kc * setting.c_R
            r = bar.supervise(ds[i, j], x, setting.vx, setting.c_R, vehicle, dt)
            db[i, j] = r.delta_bar
            dc[i, j] = r.delta
    return {"e_y": ey, "e_phi": ephi, "delta_star": ds, "delta_bar": db, "delta": dc,
            "gains": g, "barrier": bar}


def metrics(runs: dict[str, pd.DataFrame]) -> dict[str, float]:
    """The numbers the paper quotes for Fig. 6, from the runs of :func:`fig6_runs`."""
    out: dict[str, float] = {}
    for name, df in runs.items():
        ey = df["true_e_y"].abs()
        out[f"{name}.peak_e_y"] = float(ey.max())
        out[f"{name}.steady_e_y"] = float(ey.iloc[-1])
        out[f"{name}.min_h"] = float(df["h"].min())
        out[f"{name}.barrier_steps"] = int(df["barrier_active"].sum())
    pd_run, pdb = runs["pd"], runs["pd_barrier"]
    neg = np.nonzero(pd_run["h"].to_numpy() < 0)[0]
    out["pd.first_h_negative_t"] = float(pd_run["time"].iloc[neg[0]]) if neg.size else math.nan
    extra = np.degrees(pdb["delta"].to_numpy() - pd_run["delta"].to_numpy())
    k = int(np.argmax(np.abs(extra)))
    out["pd_barrier.extra_steer_deg"] = float(extra[k])
    out["pd_barrier.extra_steer_t"] = float(pdb["time"].iloc[k])
    pv = runs["preview"]
    k0 = int(np.argmax(np.abs(pv["delta"].to_numpy()) > 1e-4))
    out["preview.steer_onset_t"] = float(pv["time"].iloc[k0])
    curve_t = float(pv["time"].iloc[int(np.argmax(pv["curvature"].to_numpy() != 0))])
    out["curve_entry_t"] = curve_t
    return out


def _fmt(v: float, unit: str = "", nd: int = 3) -> str:
    return f"{v:.{nd}f}{unit}"


def _fmt_h(h: float) -> str:
    """h held at the barrier's edge is 0 up to round-off of a few ulps of 1.0."""
    return f"0 to round-off ({h:.1e})" if abs(h) < 1e-12 else f"{h:.3g}"


def summary_table(m: dict, decay: dict[float, int], fig4: dict) -> str:
    """Markdown table of each figure's numbers beside the paper's."""
    ds = fig4["delta_star"]
    E, F = np.meshgrid(fig4["e_y"], fig4["e_phi"])
    A = np.column_stack([E.ravel(), F.ravel(), np.ones(E.size)])
    lin_res = float(np.abs(A @ np.linalg.lstsq(A, ds.ravel(), rcond=None)[0] - ds.ravel()).max())
    db = fig4["delta_bar"]
    fin = np.isfinite(db)
    db_res = float(np.abs(A[fin.ravel()] @ np.linalg.lstsq(A[fin.ravel()], db[fin], rcond=None)[0]
                          - db[fin]).max())
    act = float(np.mean(fig4["delta"] != fig4["delta_star"]))
    rows = [
        ("Fig. 3: K_f,j below 5 % of peak, 8 m/s", "about 50 steps", f"step {decay[8.0]}"),
        ("Fig. 3: K_f,j below 5 % of peak, 15 m/s", "about 30 steps", f"step {decay[15.0]}"),
        ("Fig. 4: delta* over (e_y, e_phi)", "linear",
         f"max residual of a plane fit {lin_res:.1e} rad"),
        ("Fig. 4: delta_bar over (e_y, e_phi)", "strongly nonlinear",
         f"max residual of a plane fit {db_res:.2g} rad"),
        ("Fig. 4: combined per Eq. (35)", "barrier bounds part of the plane",
         f"barrier binds on {100 * act:.0f} % of the grid"),
        ("Fig. 6: preview, peak e_y", "about 0.15 m", _fmt(m["preview.peak_e_y"], " m")),
        ("Fig. 6: preview, steady-state e_y", "about 0.03 m", _fmt(m["preview.steady_e_y"], " m")),
        ("Fig. 6: preview, steering starts before the curve", "yes",
         f"onset {m['preview.steer_onset_t']:.2f} s, curve at {m['curve_entry_t']:.2f} s"),
        ("Fig. 6: PD, peak e_y", "about 0.60 m", _fmt(m["pd.peak_e_y"], " m")),
        ("Fig. 6: PD, h first negative", "t = 7 s", f"t = {m['pd.first_h_negative_t']:.2f} s"),
        ("Fig. 6: PD + barrier, max abs e_y", "held at 0.30 m",
         _fmt(m["pd_barrier.peak_e_y"], " m")),
        ("Fig. 6: PD + barrier, min h", ">= 0", _fmt_h(m["pd_barrier.min_h"])),
        ("Fig. 6: PD + barrier, extra steering", "about 2 deg around t = 7 s",
         f"{m['pd_barrier.extra_steer_deg']:.2f} deg at t = {m['pd_barrier.extra_steer_t']:.2f} s"),
        ("Fig. 6: preview + barrier, interventions", "never",
         f"{m['preview_barrier.barrier_steps']} steps"),
        ("Preview from the camera polynomial (Eq. 22), peak e_y", "(not given)",
         _fmt(m["preview_camera.peak_e_y"], " m")),
    ]
    lines = ["| What | Paper | lanekeep |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def reproduce(out_dir, ssp=None) -> dict:
    """Write fig3.png, fig4.png, fig6.png, fig6.csv, summary.md and report.html (the same,
    one self-contained page) into ``out_dir``.

    With ``ssp`` (a path to LaneKeeping.ssp) the Fig. 6 runs go through the FMUs; the
    package is checked (:func:`~lanekeep.system.ssp.check_package`) before anything is
    computed. Everything is written into a staging folder first
    (:func:`~lanekeep.study.output.staged`): on a refusal ``out_dir`` is as it was.

    Raises
    ------
    SSPError
        ``ssp`` is not a valid package (the message lists its problems).
    """
    from pathlib import Path

    from lanekeep.study.output import staged

    if ssp is not None:
        from lanekeep.system.ssp import SSPError, check_package

        problems = check_package(Path(ssp))
        if problems:
            raise SSPError(f"{Path(ssp).name} is not valid:\n  " + "\n  ".join(problems))
    with staged(out_dir) as out:
        return _reproduce_into(out, ssp)


def _reproduce_into(out, ssp) -> dict:
    from lanekeep.study import plots

    gains = fig3_gains()
    decay = {v: kf_decay_step(kf) for v, kf in gains.items()}
    plots.plot_fig3(gains, out / "fig3.png", decay)
    f4 = fig4_surfaces()
    plots.plot_fig4(f4, out / "fig4.png")
    runs = fig6_runs_ssp(ssp) if ssp else fig6_runs()
    plots.plot_fig6(runs, out / "fig6.png", e_ym=PAPER_TUNING.e_ym)
    pd.concat({k: v for k, v in runs.items()}, names=["case", "k"]).to_csv(out / "fig6.csv")
    m = metrics(runs)
    t = PAPER_TUNING
    text = [
        "# Reproduction of the paper's simulation (Section 5.B)", "",
        ("Fig. 6 ran through the FMUs of " + str(ssp) + " (lanekeep orchestrator, "
         "Gauss-Seidel)." if ssp else "Fig. 6 ran in-process (library)."), "",
        "Plant: the error dynamics of Eq. (6), exact ZOH at 0.04 s (model 0); Table 2 vehicle;",
        "road straight for 100 m, then a 200 m radius left curve; 20 m/s.", "",
        f"Tuning: Q = diag{tuple(t.q)}, R = {t.R:g} (errors in m and rad, delta in rad), "
        f"N = {t.N}; curvature samples (Eq. 20) unless stated; barrier gamma = {t.gamma:g}, "
        f"e_ym = {t.e_ym:g} m, e_phim = {math.degrees(t.e_phim):g} deg, epsilon = {t.epsilon:g}. "
        "Fig. 3 uses N = 100 to show the tail.", "",
        summary_table(m, decay, f4), "",
        "Regenerate with `lanekeep paper --out DIR`.", "",
    ]
    (out / "summary.md").write_text("\n".join(text))
    from lanekeep.study.html_report import paper_page
    (out / "report.html").write_text(paper_page("\n".join(text), {
        "Fig. 3": out / "fig3.png", "Fig. 4": out / "fig4.png", "Fig. 6": out / "fig6.png"},
        runs, plots.LABELS), encoding="utf-8")
    return {"metrics": m, "decay": decay}
