"""Matplotlib figures of the paper (Figs. 3, 4, 6) and of any closed-loop record."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

LABELS = {"preview": "preview", "pd": "PD (Eq. 24)", "pd_barrier": "PD + barrier",
          "preview_barrier": "preview + barrier", "preview_camera": "preview, camera (Eq. 22)"}


#: the resolution the figures are written at (a layout must hold at it, not only at 100)
DPI = 110


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return path


def plot_fig3(gains: dict[float, np.ndarray], path: Path, decay: dict[float, int]) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    for v, kf in gains.items():
        ax.plot(np.arange(kf.size), kf, label=f"{v:g} m/s (5 % of peak at j = {decay[v]})")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("preview step j")
    ax.set_ylabel("K_f,j  [rad per 1/m]")
    ax.set_title("Fig. 3: feedforward gains of the preview control")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_fig4(s: dict, path: Path) -> Path:
    return _save(fig4_figure(s), path)


def fig4_figure(s: dict):
    """Fig. 4's four panels, (a) to (d): delta*, delta_bar and the supervised command over
    (e_y, e_phi), and a slice at e_phi = 0.08 rad."""
    ey, ephi = s["e_y"], np.degrees(s["e_phi"])
    lim = 20.0
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    for ax, key, title in zip(axes[:3], ("delta_star", "delta_bar", "delta"),
                              ("(a) preview delta*", "(b) barrier bound delta_bar",
                               "(c) supervised (Eq. 35)")):
        z = np.clip(np.degrees(s[key]), -lim, lim)
        im = ax.pcolormesh(ey, ephi, z, shading="auto", cmap="coolwarm", vmin=-lim, vmax=lim)
        ax.set_xlabel("e_y [m]")
        ax.set_ylabel("e_phi [deg]")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, label="deg (clipped at +-20)")
    i = int(np.argmin(np.abs(s["e_phi"] - 0.08)))
    ax = axes[3]
    ax.plot(ey, np.degrees(s["delta_star"][i]), label="delta*")
    ax.plot(ey, np.clip(np.degrees(s["delta_bar"][i]), -lim, lim), label="delta_bar (clipped)")
    ax.plot(ey, np.degrees(s["delta"][i]), "k--", label="supervised")
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("e_y [m]")
    ax.set_ylabel("deg")
    ax.set_title(f"(d) slice at e_phi = {s['e_phi'][i]:.3f} rad")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle("Fig. 4: barrier and preview control, vx = 20 m/s, de_y = 0.3 m/s, "
                 "de_phi = -0.1 rad/s, gamma = 2, e_ym = 0.25 m, e_phim = 15 deg")
    fig.tight_layout()
    return fig


def plot_fig6(runs: dict[str, pd.DataFrame], path: Path, e_ym: float | None = None) -> Path:
    fig, axes = plt.subplots(3, 2, figsize=(13, 10), sharex=True)
    panels = [("true_e_y", "e_y [m]", 1.0), ("delta", "delta [deg]", 180 / math.pi),
              ("true_e_phi", "e_phi [deg]", 180 / math.pi), ("h", "h (CBF)", 1.0),
              ("de_y", "de_y [m/s]", 1.0)]
    for ax, (col, lab, scale) in zip(axes.flat, panels):
        for name, df in runs.items():
            ax.plot(df["time"], df[col] * scale, label=LABELS.get(name, name))
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    if e_ym is not None:
        axes[0, 0].axhline(e_ym, color="r", ls=":", lw=1)
        axes[0, 0].axhline(-e_ym, color="r", ls=":", lw=1)
    axes[1, 1].axhline(0.0, color="r", ls=":", lw=1)
    axes[1, 1].set_ylim(-1.5, 1.1)
    ax = axes[2, 1]
    if "pd_barrier" in runs:
        df = runs["pd_barrier"]
        ax.plot(df["time"], np.degrees(df["delta_star"]), label="PD delta*")
        bar = np.where(np.isfinite(df["delta_bar"]), df["delta_bar"], np.nan)
        ax.plot(df["time"], np.clip(np.degrees(bar), -10, 10), label="delta_bar (clipped)")
        ax.plot(df["time"], np.degrees(df["delta"]), "k--", label="supervised delta")
        ax.set_ylim(-10, 10)
        ax.set_title("(g) PD + barrier: command and bound")
    ax.set_ylabel("deg")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Fig. 6: straight road then R = 200 m at 20 m/s")
    fig.tight_layout()
    return _save(fig, path)


def plot_run(df: pd.DataFrame, path: Path, title: str = "", e_ym: float | None = None) -> Path:
    """Fig. 6-style plot of one record: e_y, delta with delta* and delta_bar, e_phi, h."""
    return _save(run_figure(df, title, e_ym), path)


def run_figure(df: pd.DataFrame, title: str = "", e_ym: float | None = None):
    """The figure of :func:`plot_run` (constrained layout: every axis label inside)."""
    fig, axes = plt.subplots(5, 1, figsize=(10, 12), sharex=True, layout="constrained")
    t = df["time"]
    axes[0].plot(t, df["true_e_y"], label="true e_y")
    axes[0].plot(t, df["e_y"], "--", label="estimate")
    if e_ym is not None:
        for s in (1, -1):
            axes[0].axhline(s * e_ym, color="r", ls=":", lw=1)
    axes[0].set_ylabel("e_y [m]")
    axes[1].plot(t, np.degrees(df["delta"]), label="delta")
    axes[1].plot(t, np.degrees(df["delta_star"]), label="delta*")
    bar = np.where(np.isfinite(df["delta_bar"]), df["delta_bar"], np.nan)
    axes[1].plot(t, np.clip(np.degrees(bar), -10, 10), label="delta_bar (clipped)")
    axes[1].set_ylim(-10, 10)
    axes[1].set_ylabel("deg")
    axes[2].plot(t, np.degrees(df["true_e_phi"]), label="true e_phi")
    axes[2].set_ylabel("e_phi [deg]")
    axes[3].plot(t, df["h"], label="h")
    axes[3].axhline(0.0, color="r", ls=":", lw=1)
    axes[3].set_ylabel("h")
    axes[4].step(t, df["barrier_active"].astype(int), where="post", label="barrier active")
    axes[4].step(t, df["status"], where="post", label="status")
    axes[4].set_ylabel("flags")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.align_ylabels(axes)
    fig.suptitle(title)
    return fig
