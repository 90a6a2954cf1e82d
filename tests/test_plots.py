"""The paper's and a record's figures: panel letters once each, nothing cut at the edges."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from PIL import Image

from lanekeep.study import plots
from lanekeep.study.paper import fig4_surfaces


def _edge_ink(fig, tmp_path) -> int:
    """Dark pixels on the outermost rows and columns of ``fig`` as saved (a label cut by
    the image's edge leaves ink there; a figure's white margin leaves none)."""
    path = plots._save(fig, tmp_path / "f.png")
    a = np.asarray(Image.open(path).convert("L")) < 128
    return int(a[:, :2].sum() + a[:, -2:].sum() + a[:2].sum() + a[-2:].sum())


def _record() -> pd.DataFrame:
    """A record shaped like tight_bound's (e_y ticks down to -0.025: a wide tick label)."""
    t = np.arange(0, 20.04, 0.04)
    ey = 0.064 * np.sin(t) + 0.026            # -0.038 to 0.09 m: ticks every 0.025
    return pd.DataFrame({"time": t, "true_e_y": ey, "e_y": ey, "delta": 0.01 * np.cos(t),
                         "delta_star": 0.01 * np.cos(t), "delta_bar": np.full_like(t, np.inf),
                         "true_e_phi": 0.01 * np.sin(t), "h": 1 - (ey / 0.1) ** 2,
                         "barrier_active": t > 5, "status": np.zeros(t.size, int)})


def test_fig4_letters_each_panel_once(tmp_path):
    fig = plots.fig4_figure(fig4_surfaces(n=11))
    letters = [ax.get_title().split(" ")[0] for ax in fig.axes if ax.get_title()]
    assert letters == ["(a)", "(b)", "(c)", "(d)"], letters
    assert _edge_ink(fig, tmp_path) == 0


def test_run_figure_cuts_no_label(tmp_path):
    """The e_y label of ``lanekeep simulate``'s tight_bound.png was cut at the left edge
    (laid out at 100 dpi, saved at 110)."""
    fig = plots.run_figure(_record(), "LaneKeeping.ssp: tight_bound")
    assert fig.axes[0].get_ylabel() == "e_y [m]"
    assert _edge_ink(fig, tmp_path) == 0


def teardown_module():
    plt.close("all")
