"""One self-contained HTML page per study: ``report.html`` of ``lanekeep report`` and
``lanekeep paper``.

The page holds its tables, its figures and plotly.js itself (inlined once, about 4.8 MB),
and refers to nothing outside it: it opens offline, from a file or an e-mail. The sweep's
page has interactive plotly figures of the same statistics as the PNGs
(:mod:`lanekeep.study.sweep_stats`): a controller filter (the select at the top, or a click
on a legend entry), and every run of the sweep as a point whose hover shows its run id,
seed and factors; the worst runs are listed with the command that replays each one.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.study import sweep_stats as S
from lanekeep.study.sweep import FACTORS

#: plotly's default colours, one per controller in the order of :func:`S.controllers`
COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf"]
#: plotly marker per controller (as report_plots.MARKERS)
SYMBOLS = ["circle", "square", "diamond", "triangle-up", "triangle-down", "cross", "star",
           "x"]
#: the bound's half width in e_y of the sweeps' controllers, m (Eq. 25)
E_YM = 0.3

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1400px;
       padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th { background: #f2f2f2; } td.text, th.text, td:first-child, th:first-child {
  text-align: left; }
code { font-size: 0.85em; background: #f6f6f6; padding: 0.1em 0.3em; }
.figure { margin: 1em 0 2em 0; } .note { color: #555; font-size: 0.9em; }
"""

_FILTER_JS = """
function lanekeepFilter(c) {
  document.querySelectorAll('.js-plotly-plot').forEach(function (div) {
    var vis = div.data.map(function (t) {
      return (c === '' || !t.legendgroup || t.legendgroup === c) ? true : 'legendonly';
    });
    Plotly.restyle(div, {visible: vis});
  });
  document.querySelectorAll('tr[data-controller]').forEach(function (r) {
    r.style.display = (c === '' || r.dataset.controller === c) ? '' : 'none';
  });
}
// report.html#controller=pd opens filtered
window.addEventListener('load', function () {
  var m = /controller=([^&]+)/.exec(location.hash);
  var sel = document.getElementById('controller-filter');
  if (m && sel) { sel.value = decodeURIComponent(m[1]); lanekeepFilter(sel.value); }
});
"""
#: the last script of a page: the time its figures took to render, for the tests
_RENDERED = ("<script>document.body.setAttribute('data-rendered-ms', "
             "Math.round(performance.now()));</script>")


def page(title: str, body: list[str], script: str = "") -> str:
    """A whole HTML document: ``body``'s fragments after plotly.js, inlined once."""
    from plotly.offline import get_plotlyjs

    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style>",
        f"<script>{get_plotlyjs()}</script>",
        f"<script>{script}</script>" if script else "",
        "</head><body>", *body, _RENDERED, "</body></html>", ""])


def figure_div(fig, div_id: str, height: int) -> str:
    """``fig`` as a ``<div>`` (plotly.js not included: :func:`page` holds it)."""
    return ('<div class="figure">' + fig.to_html(
        full_html=False, include_plotlyjs=False, div_id=div_id, default_height=f"{height}px",
        config={"displaylogo": False, "responsive": True}) + "</div>")


def table_html(df: pd.DataFrame, text_columns=(), row_controller: str | None = None) -> str:
    """``df`` as an HTML table, numbers to 3 significant digits; with ``row_controller``,
    each row carries ``data-controller`` (the filter hides rows of other controllers)."""
    cols = list(df.columns)
    head = "".join(f'<th class="{"text" if c in text_columns else "num"}">'
                   f"{html.escape(str(c))}</th>" for c in cols)
    rows = []
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if c in text_columns or isinstance(v, str):
                cells.append(f'<td class="text">{v if c == "replay" else html.escape(str(v))}'
                             "</td>")
            elif isinstance(v, (bool, np.bool_)):
                cells.append(f"<td>{'yes' if v else 'no'}</td>")
            elif isinstance(v, (int, np.integer)):
                cells.append(f"<td>{int(v)}</td>")
            else:
                cells.append(f"<td>{'-' if pd.isna(v) else f'{float(v):.3g}'}</td>")
        attr = f' data-controller="{html.escape(str(r[row_controller]))}"' \
            if row_controller else ""
        rows.append(f"<tr{attr}>{''.join(cells)}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _grid(n: int):
    cols = min(max(n, 1), 4)
    return (max(n, 1) + cols - 1) // cols, cols


def by_factor_figure(stats: pd.DataFrame, ctrls: list[str], what: str):
    """The plotly twin of the PNG of the same name: one panel per factor."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    factors = list(dict.fromkeys(stats["factor"])) if len(stats) else []
    rows, cols = _grid(len(factors))
    fig = make_subplots(rows=rows, cols=cols, subplot_titles=[
        f"{f} [{FACTORS[f].unit}]" for f in factors], vertical_spacing=0.14)
    stat_names = ["median", "p95"] if what == "peak" else [what]
    for k, f in enumerate(factors):
        r, c = k // cols + 1, k % cols + 1
        d = stats[stats["factor"] == f]
        for i, ctrl in enumerate(ctrls):
            dc = d[d["controller"] == ctrl]
            dx = 0.0 if what == "peak" else S.dodge(ctrls, ctrl, d["mid"].max() - d["mid"].min())
            for stat in stat_names:
                fig.add_trace(go.Scatter(
                    x=dc["mid"] + dx, y=dc[stat], mode="lines+markers",
                    name=S.peak_label(ctrl, int(dc["in_lane"].sum())) if what == "peak"
                    else ctrl,
                    marker={"symbol": SYMBOLS[i % len(SYMBOLS)], "size": 7},
                    legendgroup=ctrl, showlegend=k == 0 and stat == stat_names[0],
                    line={"color": COLOURS[i % len(COLOURS)],
                          "dash": "dash" if stat == "p95" else "solid"},
                    customdata=dc[["runs", "left_lane", "in_lane"]].to_numpy(),
                    hovertemplate=(f"{ctrl}<br>{f} ~ %{{x:.3g}}<br>{stat}: %{{y:.3g}}"
                                   "<br>%{customdata[0]} runs, %{customdata[1]} left the lane"
                                   "<extra></extra>")), row=r, col=c)
    if what == "peak":
        fig.update_yaxes(type="log" if S.needs_log(stats[["median", "p95"]].to_numpy())
                         else "linear")
        fig.update_yaxes(title_text="peak |e_y| in lane [m]", col=1)
        fig.add_hline(y=E_YM, line_dash="dot", line_color="red", line_width=1)
    else:
        fig.update_yaxes(range=[-3, 103])
        fig.update_yaxes(title_text="%", col=1)
    title = {"left_lane_pct": f"Share of runs that {S.LEFT_LANE_TEXT} [%]",
             "violated_pct": "Share of runs that violated the bound (ellipse of Eq. 25) [%]",
             "peak": "Peak |e_y| of the runs that kept the lane: median (solid), 95th "
                     f"percentile (dashed); dotted: e_ym = {E_YM:g} m"}[what]
    fig.update_layout(title=title, margin={"t": 80, "l": 60, "r": 20, "b": 40},
                      hovermode="closest", template="plotly_white")
    return fig


def runs_figure(df: pd.DataFrame, ctrls: list[str]):
    """Every run's peak |e_y| (log axis) against a factor chosen in a menu; hover: the
    run's id, seed, factors and bound level; runs that left the lane drawn as crosses."""
    import plotly.graph_objects as go

    factors = S.varied_factors(df)
    x0 = factors[0] if factors else None
    fig = go.Figure()
    cols = ["run_id", "sample", "seed"]
    have = [c for c in cols if c in df.columns]
    hover_cols = have + factors + ["min_h_true"]
    template = "<br>".join(
        ["<b>%{fullData.name}</b>", "peak |e_y| %{y:.3g} m"]
        + [f"{c} %{{customdata[{j}]:{'d' if c in cols else '.4g'}}}"
           for j, c in enumerate(hover_cols)]) + "<extra></extra>"
    for i, ctrl in enumerate(ctrls):
        d = df[df["controller"] == ctrl]
        out = S.left_lane(d).to_numpy()
        fig.add_trace(go.Scatter(
            x=d[x0].to_numpy() if x0 else np.zeros(len(d)), y=d["peak_e_y"].to_numpy(),
            mode="markers", name=ctrl, legendgroup=ctrl,
            marker={"color": COLOURS[i % len(COLOURS)], "size": 5, "opacity": 0.6,
                    "symbol": np.where(out, "x", "circle").tolist()},
            customdata=d[hover_cols].to_numpy(dtype=float), hovertemplate=template))
    if factors:
        buttons = [{"label": f, "method": "update",
                    "args": [{"x": [df.loc[df["controller"] == c, f].to_numpy() for c in ctrls]},
                             {"xaxis.title.text": f"{f} [{FACTORS[f].unit}]"}]}
                   for f in factors]
        fig.update_layout(updatemenus=[{"buttons": buttons, "x": 0.0, "y": 1.12,
                                        "xanchor": "left", "direction": "down"}],
                          xaxis_title=f"{factors[0]} [{FACTORS[factors[0]].unit}]")
    fig.add_hline(y=S.LANE_HALF_WIDTH, line_dash="dash", line_color="black", line_width=1,
                  annotation_text=f"lane half width {S.LANE_HALF_WIDTH:g} m")
    fig.add_hline(y=E_YM, line_dash="dot", line_color="red", line_width=1,
                  annotation_text=f"e_ym {E_YM:g} m")
    fig.update_layout(title="Every run: peak |e_y| against a factor (menu); crosses left the "
                      "lane; hover a point for the run's factors and seed",
                      yaxis={"type": "log", "title": "peak |e_y| [m]"},
                      margin={"t": 110, "l": 60, "r": 20, "b": 50}, template="plotly_white")
    return fig


def replay_command(results: str, run_id) -> str:
    """The shell command that runs one run of a sweep again (``lanekeep replay``)."""
    return f"lanekeep replay {results} {int(run_id)}"


def sweep_page(df: pd.DataFrame, title: str, intro: str, summary: pd.DataFrame,
               results: str, worst_per_controller: int = 5) -> str:
    """The HTML report of a sweep: counts, the summary table, the interactive figures,
    the worst runs with their replay commands."""
    ctrls = S.controllers(df)
    per = S.by_controller(df)
    counts = pd.DataFrame({
        "controller": ctrls, "runs": per["runs"].astype(int).to_numpy(),
        S.LEFT_LANE_TEXT: per["left_lane"].astype(int).to_numpy(),
        "kept the lane": per["in_lane"].astype(int).to_numpy(),
        "bound violated": [int(df.loc[df["controller"] == c, "bound_violated"].sum())
                           for c in ctrls]})
    if "completed" in df.columns:
        counts["run not completed"] = [int((~df.loc[df["controller"] == c, "completed"]
                                             .astype(bool)).sum()) for c in ctrls]
    stats = S.by_factor(df)
    worst = S.worst_runs(df, worst_per_controller)
    factor_cols = [f for f in FACTORS if f in df.columns]
    wcols = [c for c in ("run_id", "controller", "sample", "seed") if c in df.columns]
    wt = worst[wcols + ["peak_e_y", "min_h_true", "bound_violated"] + factor_cols].copy()
    if "run_id" in df.columns:
        wt["replay"] = [f"<code>{html.escape(replay_command(results, r))}</code>"
                        for r in worst["run_id"]]
    options = "".join(f'<option value="{html.escape(c)}">{html.escape(c)}</option>'
                      for c in ctrls)
    summ = summary.reset_index(names="controller")
    body = [
        f"<h1>{html.escape(title)}</h1>", f"<p>{html.escape(intro)}</p>",
        '<p><label>Show controller: <select id="controller-filter" '
        'onchange="lanekeepFilter(this.value)"><option value="">all</option>'
        f"{options}</select></label> "
        '<span class="note">(a click on a legend entry hides or shows one controller in '
        "that figure)</span></p>",
        "<h2>Runs</h2>", table_html(counts, ("controller",), "controller"),
        f'<p class="note">A run whose peak |e_y| exceeds {S.LANE_HALF_WIDTH:g} m, half of a '
        "3.7 m lane, has left the lane: its peak error says only that, so the figures count "
        "such runs as a share and show the peak errors of the others.</p>",
        "<h2>Summary</h2>", table_html(summ, ("controller",), "controller"),
        "<h2>Figures</h2>",
        figure_div(by_factor_figure(stats, ctrls, "left_lane_pct"), "left-lane-by-factor", 650),
        figure_div(by_factor_figure(stats, ctrls, "peak"), "peak-by-factor", 650),
        figure_div(by_factor_figure(stats, ctrls, "violated_pct"), "violation-by-factor", 650),
        figure_div(runs_figure(df, ctrls), "runs", 600),
        f"<h2>Worst runs ({worst_per_controller} per controller, by peak |e_y|)</h2>",
        table_html(wt, ("controller", "replay"), "controller"),
        '<p class="note"><code>lanekeep replay RESULTS RUN_ID</code> runs that run again on '
        "the FMUs (<code>--fmus DIR</code>, default <code>dist</code>) and writes its record "
        "and plot.</p>",
    ]
    return page(title, body, _FILTER_JS)


def _png_tag(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" style="max-width:100%" ' \
           f'src="data:image/png;base64,{data}">'


def paper_page(summary_md: str, pngs: dict[str, Path], runs: dict[str, pd.DataFrame],
               labels: dict[str, str]) -> str:
    """The HTML report of ``lanekeep paper``: summary.md's text and table, Figs. 3 and 4
    (PNG, inline) and Fig. 6's runs as interactive traces (filter by case)."""
    import markdown
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    panels = [("true_e_y", "e_y [m]", 1.0), ("delta", "delta [deg]", 180 / np.pi),
              ("true_e_phi", "e_phi [deg]", 180 / np.pi), ("h", "h (CBF)", 1.0)]
    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.04,
                        subplot_titles=[p[1] for p in panels])
    for i, (name, df) in enumerate(runs.items()):
        for k, (col, _, scale) in enumerate(panels):
            fig.add_trace(go.Scatter(x=df["time"], y=df[col] * scale, mode="lines",
                                     name=labels.get(name, name), legendgroup=name,
                                     showlegend=k == 0,
                                     line={"color": COLOURS[i % len(COLOURS)]}),
                          row=k + 1, col=1)
    fig.update_xaxes(title_text="time [s]", row=len(panels), col=1)
    fig.update_layout(title="Fig. 6: straight road then R = 200 m at 20 m/s (interactive)",
                      hovermode="x unified", template="plotly_white",
                      margin={"t": 70, "l": 60, "r": 20, "b": 40})
    text = markdown.markdown(summary_md, extensions=["tables"])
    body = [text, *[f"<h2>{html.escape(n)}</h2>{_png_tag(p, n)}" for n, p in pngs.items()],
            "<h2>Fig. 6, interactive</h2>", figure_div(fig, "fig6", 1000)]
    return page("Reproduction of the paper's simulation", body)
