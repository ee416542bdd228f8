"""The report of a campaign folder: a Markdown summary, a score table and figures (matplotlib, headless).

``quadsim campaign report DIR`` writes into DIR:

- ``report.md``: the campaign (name, version, digest, runs), outcomes per controller, the score table per fault
  family and controller (:func:`score_table`), the runs that raised, and the figures;
- ``survival_vs_magnitude.png`` (:func:`survival_figure`): survival rate against fault magnitude (in bins of equal
  width where a family has more than 12 distinct magnitudes), one panel per fault family, one line per controller;
  a family without two magnitudes (a stuck or rotor-off family, the healthy flights) against its channel instead;
- ``rmse_distribution.png``: post-fault attitude RMSE of the surviving faulty runs, per family, one panel per
  controller;
- ``scores.json``: the score table (:func:`score_table`): a list of its rows, one object per (fault family,
  controller) and per controller over all runs (``"fault_family": "all"``), with the keys ``fault_family``,
  ``controller`` and :data:`SCORE_COLUMNS`; NaN (no run to take a median of) is null;
- ``heatmap_{X}_{Y}.png``: survival rate over two columns of the table of the user's choice, one panel per
  controller.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from quadsim.campaigns.results import load_results, read_manifest

__all__ = ["SCORE_COLUMNS", "markdown_table", "score_table", "survival_figure", "write_report"]

#: The score table's columns (:func:`score_table`).
SCORE_COLUMNS = (
    "runs", "survival_rate", "median_rmse_after_attitude", "median_rmse_after_z", "median_recovery_time_s",
    "recovered_rate", "median_detection_delay_s", "detected_rate", "false_alarm_rate",
)  # fmt: skip


_MAX_LEVELS = 12  # more distinct magnitudes than this (sampled ones) are binned in the survival figure


def _columns(table: pa.Table) -> dict[str, np.ndarray]:
    return {name: np.asarray(table.column(name).to_pylist(), dtype=object) for name in table.column_names}


def _median(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else math.nan


def _scores(cols: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, float]:
    survived = mask & (cols["outcome"] == "survived")
    has_fault = cols["fault_kind"] != "none"
    after = survived & has_fault  # post-fault columns: the surviving faulty runs (a healthy run has no fault)
    recovery = cols["recovery_time_s"].astype(float)
    detection = cols["detection_delay_s"].astype(float)
    n, s = int(mask.sum()), int(survived.sum())
    observed = mask & cols["observer"].astype(bool)
    faulty = observed & has_fault
    healthy = observed & ~has_fault
    return {
        "runs": n,
        "survival_rate": s / n if n else math.nan,
        "median_rmse_after_attitude": _median(cols["rmse_after_attitude"][after]),
        "median_rmse_after_z": _median(cols["rmse_after_z"][after]),
        "median_recovery_time_s": _median(recovery[after]),
        "recovered_rate": float(np.isfinite(recovery[after]).mean()) if after.any() else math.nan,
        "median_detection_delay_s": _median(detection[faulty]),
        "detected_rate": float(np.isfinite(detection[faulty]).mean()) if faulty.any() else math.nan,
        "false_alarm_rate": float(np.isfinite(detection[healthy]).mean()) if healthy.any() else math.nan,
    }


def score_table(table: pa.Table, by: str = "fault_family") -> list[dict[str, Any]]:
    """Scores per (``by`` value, controller) and per controller over all runs (``by`` = "all"):

    ``runs`` and the survival rate count every run of the group, healthy ones (fault kind ``none``) included. The
    post-fault columns count its faulty runs only: median post-fault attitude RMSE (rad) and z RMSE (m) of the
    surviving faulty runs; median recovery time (s) of those that recovered and the share that did; median
    detection delay (s) of the faulty runs whose fault was detected and the share detected. A healthy flight has no
    onset (its "after" window is the whole flight, the yaw step at t = 0 included), so it enters only the survival
    rate and the share of healthy runs with a detection (false alarms). NaN where a column has no run (a group of
    healthy runs; runs without an observer for the detection columns).
    """
    cols = _columns(table)
    rows = []
    controllers = list(dict.fromkeys(cols["controller"].tolist()))
    groups = list(dict.fromkeys(cols[by].tolist()))
    for group in [*groups, "all"]:
        for controller in controllers:
            mask = cols["controller"] == controller
            if group != "all":
                mask &= cols[by] == group
            if mask.any():
                rows.append({by: group, "controller": controller, **_scores(cols, mask)})
    return rows


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.3g}"
    return str(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows of dicts as a Markdown table (NaN as '-')."""
    columns = list(columns or rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def survival_figure(table: pa.Table):
    """The survival figure of a result table (a :class:`matplotlib.figure.Figure`; ``survival_vs_magnitude.png``):
    one panel per fault family, in table order, one line per controller of its survival rate (0 to 1).

    A family with two or more magnitudes is drawn against the magnitude (in :data:`_MAX_LEVELS` bins of equal width
    where it has more); one without (a fault held at its onset value, a rotor off, the healthy flights) against its
    channels, one point each (the healthy flights: one point, labelled ``none``).
    """
    import matplotlib.pyplot as plt

    cols = _columns(table)
    families = list(dict.fromkeys(cols["fault_family"].tolist()))
    controllers = list(dict.fromkeys(cols["controller"].tolist()))
    n = max(1, len(families))
    ncol = min(4, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.8 * nrow), squeeze=False)
    magnitude = cols["fault_magnitude"].astype(float)
    survived = cols["outcome"] == "survived"
    for ax, family in zip(axes.flat, families, strict=False):
        mine = cols["fault_family"] == family
        levels = np.unique(magnitude[mine][np.isfinite(magnitude[mine])])
        channels = list(dict.fromkeys(cols["fault_target"][mine].tolist()))
        for controller in controllers:
            mask = mine & (cols["controller"] == controller)
            if levels.size < 2:  # by channel
                pairs = [(i, survived[mask & (cols["fault_target"] == c)]) for i, c in enumerate(channels)]
            elif levels.size > _MAX_LEVELS:  # sampled magnitudes: survival per bin of equal width
                edges = np.linspace(levels[0], levels[-1], _MAX_LEVELS + 1)
                which = np.clip(np.digitize(magnitude, edges) - 1, 0, _MAX_LEVELS - 1)
                centres = 0.5 * (edges[1:] + edges[:-1])
                pairs = [(c, survived[mask & (which == b)]) for b, c in enumerate(centres)]
            else:
                pairs = [(m, survived[mask & (magnitude == m)]) for m in levels]
            pairs = [(m, s.mean()) for m, s in pairs if s.size]
            ax.plot([m for m, _ in pairs], [r for _, r in pairs], marker="o", label=controller)
        if levels.size < 2:
            ax.set_xticks(range(len(channels)), [c or "none" for c in channels])
            ax.set_xlim(-0.5, len(channels) - 0.5)
            ax.set_xlabel("channel", fontsize=8)
        else:
            ax.set_xlabel("magnitude", fontsize=8)
        ax.set_title(family, fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("survival rate", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(families) :]:
        fig.delaxes(ax)
    fig.axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _rmse_figure(cols: dict[str, np.ndarray], path: Path) -> None:
    import matplotlib.pyplot as plt

    faulty = cols["fault_kind"] != "none"  # a healthy flight has no post-fault window
    families = list(dict.fromkeys(cols["fault_family"][faulty].tolist()))
    controllers = list(dict.fromkeys(cols["controller"].tolist()))
    rmse = cols["rmse_after_attitude"].astype(float)
    survived = cols["outcome"] == "survived"
    fig, axes = plt.subplots(len(controllers), 1, figsize=(max(6, 0.7 * len(families)), 2.6 * len(controllers)),
                             squeeze=False)  # fmt: skip
    for ax, controller in zip(axes[:, 0], controllers, strict=True):
        data = []
        for family in families:
            values = rmse[survived & (cols["controller"] == controller) & (cols["fault_family"] == family)]
            data.append(np.maximum(values[np.isfinite(values)], 1e-9))
        ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=families)
        ax.set_yscale("log")
        ax.set_title(f"{controller}: post-fault attitude RMSE of the surviving faulty runs (rad)", fontsize=9)
        ax.tick_params(axis="x", labelrotation=60, labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _heatmap_figure(cols: dict[str, np.ndarray], x: str, y: str, path: Path) -> None:
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(cols["controller"].tolist()))
    xs, ys = cols[x], cols[y]
    x_levels = sorted(set(xs.tolist()), key=_order)
    y_levels = sorted(set(ys.tolist()), key=_order)
    survived = cols["outcome"] == "survived"
    fig, axes = plt.subplots(1, len(controllers), figsize=(3.8 * len(controllers), 3.4), squeeze=False)
    for ax, controller in zip(axes[0], controllers, strict=True):
        grid = np.full((len(y_levels), len(x_levels)), np.nan)
        mine = cols["controller"] == controller
        for i, yv in enumerate(y_levels):
            for j, xv in enumerate(x_levels):
                mask = mine & _equal(xs, xv) & _equal(ys, yv)
                if mask.any():
                    grid[i, j] = survived[mask].mean()
        image = ax.imshow(grid, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn")
        ax.set_xticks(range(len(x_levels)), [_fmt(v) for v in x_levels], rotation=60, fontsize=7)
        ax.set_yticks(range(len(y_levels)), [_fmt(v) for v in y_levels], fontsize=7)
        ax.set_xlabel(x, fontsize=8)
        ax.set_ylabel(y, fontsize=8)
        ax.set_title(controller, fontsize=9)
    fig.colorbar(image, ax=axes[0].tolist(), label="survival rate")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _order(value: Any) -> tuple:
    if isinstance(value, float) and math.isnan(value):
        return (2, 0.0, "")
    if isinstance(value, int | float):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _equal(array: np.ndarray, value: Any) -> np.ndarray:
    if isinstance(value, float) and math.isnan(value):
        return np.array([isinstance(v, float) and math.isnan(v) for v in array.tolist()])
    return array == value


def write_report(out: str | Path, *, heatmap: tuple[str, str] = ("fault_magnitude", "fault_onset")) -> Path:
    """Write ``report.md`` and the figures of the finished campaign in ``out``; returns the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    manifest = read_manifest(out)
    table = load_results(out)
    for name in heatmap:
        if name not in table.column_names:
            raise ValueError(f"report: heat-map axis {name!r} is not a column; allowed: {table.column_names}")
    cols = _columns(table)
    import matplotlib.pyplot as plt

    figure = survival_figure(table)
    figure.savefig(out / "survival_vs_magnitude.png", dpi=110)
    plt.close(figure)
    _rmse_figure(cols, out / "rmse_distribution.png")
    heat = f"heatmap_{heatmap[0]}_{heatmap[1]}.png"
    _heatmap_figure(cols, *heatmap, out / heat)
    outcomes = ["survived", "crash", "flip", "fly_away", "non_finite", "error"]
    counts = [
        {"controller": c, **{o: int(((cols["controller"] == c) & (cols["outcome"] == o)).sum()) for o in outcomes}}
        for c in dict.fromkeys(cols["controller"].tolist())
    ]
    errors = [
        {"run_id": r, "controller": c, "fault_family": f, "error": e}
        for r, c, f, e, o in zip(cols["run_id"], cols["controller"], cols["fault_family"], cols["error"],
                                 cols["outcome"], strict=True)
        if o == "error"
    ]  # fmt: skip
    text = [
        f"# Campaign {manifest['name']} (version {manifest['version']})",
        "",
        f"{manifest['runs']} runs; spec digest `{manifest['digest'][:16]}`; quadsim {manifest['quadsim']}. "
        f"Rows: `results.parquet` / `results.csv` (one per run).",
        "",
        "## Outcomes",
        "",
        markdown_table(counts),
        "",
        "## Scores per fault family",
        "",
        markdown_table(score_table(table), ["fault_family", "controller", *SCORE_COLUMNS]),
        "",
        "## Figures",
        "",
        "![survival rate against magnitude](survival_vs_magnitude.png)",
        "",
        "![post-fault RMSE](rmse_distribution.png)",
        "",
        f"![survival over {heatmap[0]} and {heatmap[1]}]({heat})",
        "",
    ]
    if errors:
        text += ["## Runs that raised", "", markdown_table(errors), ""]
    path = out / "report.md"
    path.write_text("\n".join(text))
    scores = [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()} for r in score_table(table)
    ]
    (out / "scores.json").write_text(json.dumps(scores, indent=2))
    return path
