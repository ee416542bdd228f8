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
- ``separation.json``: what separates the controllers (:func:`separation_table`): per fault family (and over all
  faulty runs, ``"all"``) the best controller, its survival margin over the second with the margin's bootstrap
  confidence interval over the seeds, whether that is a tie, and the survival spread across controllers;
- ``heatmap_{X}_{Y}.png``: survival rate over two columns of the table of the user's choice, one panel per
  controller;
- in a campaign with airframes, the score table per airframe too, and ``controllability.json``
  (:func:`controllability_table`): per airframe and lost rotor (a ``rotor_off`` fault, and ``none`` for the healthy
  flights), the hover controllability of :mod:`quadsim.physics.controllability` with and without yaw beside the
  survival and recovered rates with and without reallocation, which ``report.md`` shows as a table;
- ``isolation.json`` (:func:`isolation_table`): per fault family and controller with an observer (and over all
  runs, ``"all"``), how often the estimate isolated the fault's channel or rotor, wrongly, how fast, and how often
  it isolated anything while no fault acted; ``report.md`` shows it as a table.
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
from quadsim.campaigns.spec import REALLOCATE_CHOICES

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "CI_LEVEL",
    "ISOLATION_TABLE_COLUMNS",
    "SCORE_COLUMNS",
    "SEPARATION_COLUMNS",
    "controllability_table",
    "controllability_text",
    "controller_intervals",
    "isolation_table",
    "isolation_text",
    "markdown_table",
    "score_table",
    "separation_table",
    "survival_figure",
    "write_report",
]

#: The score table's columns (:func:`score_table`).
SCORE_COLUMNS = (
    "runs", "survival_rate", "median_rmse_after_attitude", "median_rmse_after_z", "median_recovery_time_s",
    "recovered_rate", "median_detection_delay_s", "detected_rate", "false_alarm_rate",
)  # fmt: skip


#: The isolation table's columns after the group's and the controller's (:func:`isolation_table`).
ISOLATION_TABLE_COLUMNS = (
    "runs", "isolation_rate", "wrong_isolation_rate", "median_isolation_delay_s", "false_isolation_rate",
    "false_before_onset_rate",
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


def isolation_table(table: pa.Table, by: str = "fault_family") -> list[dict[str, Any]]:
    """Isolation scores per (``by`` value, controller) and per controller over all runs (``by`` = "all"), of the
    runs with an observer (:mod:`quadsim.campaigns.scoring`'s isolation columns; a controller without one has no
    row):

    ``runs`` (with an observer, healthy ones included); ``isolation_rate``: the share of the faulty runs isolated to
    the fault's target (``isolation_correct``), ``wrong_isolation_rate`` the share isolated to another channel or
    rotor; ``median_isolation_delay_s``, the median time (s) from the onset to the correct isolations;
    ``false_isolation_rate``, the share of the healthy flights isolated to anything (``false_isolation``); and
    ``false_before_onset_rate``, that of the faulty runs isolated to anything before their onset. NaN where a
    column has no run (the faulty columns of the healthy flights, the healthy column of a fault family). A table
    without the isolation columns (scored before them) has no rows.
    """
    if "isolation_correct" not in table.column_names:
        return []
    cols = _columns(table)
    observed = cols["observer"].astype(bool)
    has_fault = cols["fault_kind"] != "none"
    correct = np.array([v is True for v in cols["isolation_correct"].tolist()])
    isolated = cols["isolated_target"] != ""
    false = np.array([v is True for v in cols["false_isolation"].tolist()])
    delay = cols["isolation_delay_s"].astype(float)

    def rate(hit: np.ndarray, of: np.ndarray) -> float:
        return float(hit[of].mean()) if of.any() else math.nan

    rows = []
    names = dict.fromkeys(cols["controller"].tolist())
    controllers = [c for c in names if (observed & (cols["controller"] == c)).any()]
    for group in [*dict.fromkeys(cols[by].tolist()), "all"]:
        for controller in controllers:
            mask = observed & (cols["controller"] == controller)
            if group != "all":
                mask &= cols[by] == group
            if not mask.any():
                continue
            faulty, healthy = mask & has_fault, mask & ~has_fault
            rows.append({
                by: group, "controller": controller, "runs": int(mask.sum()),
                "isolation_rate": rate(correct, faulty), "wrong_isolation_rate": rate(isolated & ~correct, faulty),
                "median_isolation_delay_s": _median(delay[faulty & correct]),
                "false_isolation_rate": rate(false, healthy), "false_before_onset_rate": rate(false, faulty),
            })  # fmt: skip
    return rows


def isolation_text(rows: Sequence[dict[str, Any]], by: str = "fault_family") -> str:
    """:func:`isolation_table` as Markdown: what its columns are, then the table."""
    how = (
        "Per fault family and controller with an observer: the share of the faulty runs whose estimate isolated "
        "the fault's channel or rotor (`isolation_rate`; per period, the estimated channel or rotor whose direction, "
        "each channel scaled by its detection threshold, explains the most of the estimate over the detection "
        "window under an alarm, held for 0.3 s of periods in a row; a rotor's direction is its column of the "
        "effectiveness matrix), or another one (`wrong_isolation_rate`: a sensor fault the observer does not "
        "estimate can only be isolated wrongly), the median time from the onset to a correct isolation (s, the "
        "hold included), and the share of the healthy flights isolated to anything (`false_isolation_rate`), and of "
        "the faulty ones before their onset (`false_before_onset_rate`)."
    )
    return how + "\n\n" + markdown_table(rows, [by, "controller", *ISOLATION_TABLE_COLUMNS])


# ---------------------------------------------------------------------- what separates the controllers
#: Bootstrap resamples of the seeds behind every interval of :func:`separation_table` and
#: :func:`controller_intervals`.
BOOTSTRAP_RESAMPLES = 2000
#: Seed of the bootstrap's generator (``numpy.random.default_rng``): the same table gives the same intervals.
BOOTSTRAP_SEED = 0
#: Level of the percentile intervals.
CI_LEVEL = 0.95
#: The columns of :func:`separation_table` after the group's.
SEPARATION_COLUMNS = (
    "runs", "seeds", "best", "best_survival", "second", "second_survival", "margin", "margin_ci", "tie", "leaders",
    "spread",
)  # fmt: skip


class _SeedBootstrap:
    """Resamples of a table's seeds, drawn with replacement: row b of :attr:`weights` counts how often each seed is
    drawn in resample b (a run counts as often as its seed).

    Each seed is one draw of the turbulence, the sensor noise and the noise faults; the fault cases (family,
    channel, magnitude, onset) are the benchmark's fixed design and are not resampled. Every statistic of one table
    uses the same resamples, so the runs of two controllers with the same seed stay paired.
    """

    def __init__(self, seeds: np.ndarray, *, resamples: int, seed: int) -> None:
        if not isinstance(resamples, int) or resamples < 1:
            raise ValueError(f"resamples: must be an integer >= 1, got {resamples!r}")
        self.levels = sorted(set(seeds.tolist()), key=_order)
        position = {s: i for i, s in enumerate(self.levels)}
        self.index = np.array([position[s] for s in seeds.tolist()], dtype=int)
        n = len(self.levels)
        draws = np.random.default_rng(seed).integers(0, max(n, 1), size=(resamples, n))
        self.weights = (draws[:, :, None] == np.arange(n)).sum(axis=1)  # (resamples, seeds)

    @property
    def n(self) -> int:
        return len(self.levels)

    def rate(self, mask: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """The share of ``hit`` among the runs of ``mask`` in every resample (NaN where a resample holds none)."""
        runs = self.weights @ np.bincount(self.index[mask], minlength=self.n)
        hits = self.weights @ np.bincount(self.index[mask & hit], minlength=self.n)
        return np.where(runs > 0, hits / np.maximum(runs, 1), np.nan)

    def median(self, values: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The median of the finite ``values`` of ``mask`` in every resample (NaN where a resample holds none).

        The median of the resampled runs, each repeated as often as its seed is drawn: with the values sorted and
        C_j the cumulative count up to value j, the value at position p (0-based) of the repeated list is the first
        j with C_j > p; the median is the mean of positions floor((N - 1) / 2) and floor(N / 2), N = C_last.
        """
        values = np.asarray(values, dtype=float)
        mask = mask & np.isfinite(values)
        order = np.argsort(values[mask], kind="stable")
        v = values[mask][order]
        if v.size == 0:
            return np.full(len(self.weights), np.nan)
        cum = np.cumsum(self.weights[:, self.index[mask][order]], axis=1)
        total = cum[:, -1]
        lo = np.minimum((cum <= ((total - 1) // 2)[:, None]).sum(axis=1), v.size - 1)
        hi = np.minimum((cum <= (total // 2)[:, None]).sum(axis=1), v.size - 1)
        return np.where(total > 0, 0.5 * (v[lo] + v[hi]), np.nan)


def _bootstrap_of(cols: dict[str, np.ndarray], resamples: int, seed: int) -> _SeedBootstrap:
    seeds = cols["seed"] if "seed" in cols else np.zeros(len(cols["controller"]), dtype=object)
    return _SeedBootstrap(seeds, resamples=resamples, seed=seed)


def _draws(
    cols: dict[str, np.ndarray], mask: np.ndarray, boot: _SeedBootstrap
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per controller of ``mask``: its survival rate and its median post-fault attitude RMSE (of the surviving
    faulty runs) in every resample."""
    survived = cols["outcome"] == "survived"
    after = survived & (cols["fault_kind"] != "none")
    rmse = cols["rmse_after_attitude"].astype(float)
    out = {}
    for controller in dict.fromkeys(cols["controller"][mask].tolist()):
        mine = mask & (cols["controller"] == controller)
        out[controller] = (boot.rate(mine, survived), boot.median(rmse, mine & after))
    return out


def _interval(samples: np.ndarray, boot: _SeedBootstrap, level: float) -> tuple[float, float] | None:
    """The percentile interval of bootstrap samples at ``level``; None with fewer than two seeds (no spread to
    resample) or where a resample has no value."""
    if boot.n < 2 or not np.isfinite(samples).all():
        return None
    lo, hi = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _beats(
    a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray], boot: _SeedBootstrap, level: float
) -> bool:
    """Whether the controller of draws ``a`` beats that of ``b`` beyond the seeds' noise: the interval of the
    survival difference lies above 0, or it holds 0 and the interval of the median RMSE difference lies below 0
    (the leaderboard's two keys, in its order)."""
    survival = _interval(a[0] - b[0], boot, level)
    if survival is None or survival[1] < 0:
        return False
    if survival[0] > 0:
        return True
    rmse = _interval(a[1] - b[1], boot, level)
    return rmse is not None and rmse[1] < 0


def _tied(margin: float, ci: tuple[float, float] | None) -> bool | None:
    """A survival margin within the noise: 0, or an interval that holds 0; None without an interval."""
    if margin == 0:
        return True
    return None if ci is None else bool(ci[0] <= 0 <= ci[1])


def _check_level(level: float) -> None:
    if not 0 < level < 1:
        raise ValueError(f"level: must lie in (0, 1), got {level!r}")


def controller_intervals(
    table: pa.Table, *, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED, level: float = CI_LEVEL
) -> dict[str, dict[str, Any]]:
    """Per controller of ``table``, the bootstrap intervals over its seeds and the rank they allow.

    Returns, per controller: ``survival_ci`` and ``rmse_ci``, the ``level`` percentile intervals of its survival
    rate and of its median post-fault attitude RMSE (rad) over ``resamples`` resamples of the seeds
    (:class:`_SeedBootstrap`, generator seed ``seed``); ``beaten_by``, the controllers that beat it beyond the
    noise (the interval of the paired difference of survival rates, s_other - s_this, lies above 0, or it holds 0
    and that of the median RMSEs lies below 0); ``rank_ci`` = 1 + their number. Controllers that nobody beats
    share rank 1: a difference within the seeds' noise is a tie. With fewer than two seeds there is nothing to
    resample: the intervals and ``rank_ci`` are None.
    """
    _check_level(level)
    if table.num_rows == 0:
        return {}
    cols = _columns(table)
    boot = _bootstrap_of(cols, resamples, seed)
    draws = _draws(cols, np.ones(table.num_rows, dtype=bool), boot)
    out = {}
    for controller, (survival, rmse) in draws.items():
        if boot.n < 2:
            out[controller] = {"survival_ci": None, "rmse_ci": None, "rank_ci": None, "beaten_by": []}
            continue
        beaten_by = [o for o in draws if o != controller and _beats(draws[o], draws[controller], boot, level)]
        out[controller] = {
            "survival_ci": _interval(survival, boot, level), "rmse_ci": _interval(rmse, boot, level),
            "rank_ci": 1 + len(beaten_by), "beaten_by": beaten_by,
        }  # fmt: skip
    return out


def separation_table(
    table: pa.Table,
    by: str = "fault_family",
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> list[dict[str, Any]]:
    """What separates the controllers, per ``by`` value and over all faulty runs (``by`` = "all").

    Per group: ``runs`` (of the best controller) and ``seeds``; the ``best`` controller by survival rate (then
    lower median post-fault attitude RMSE; then the spec's order) and the ``second``, their survival rates, the
    ``margin`` s_best - s_second and ``margin_ci``, its ``level`` percentile bootstrap interval over the seeds
    (paired: a resample draws the same seeds for both; :class:`_SeedBootstrap`); ``tie``: True where the margin is
    0 or its interval holds 0 (the margin is within the seeds' noise), None where there is no interval (one
    seed) or no second controller; ``leaders``, how many controllers tie with the best in that sense (the best
    included: 1 where the best stands alone, the number of controllers where nothing separates them; None where
    a margin has no interval, one seed and unequal scores); ``spread``,
    the highest minus the lowest survival rate of the group.
    """
    _check_level(level)
    if table.num_rows == 0:
        return []
    cols = _columns(table)
    boot = _bootstrap_of(cols, resamples, seed)
    survived = cols["outcome"] == "survived"
    after = survived & (cols["fault_kind"] != "none")
    rmse = cols["rmse_after_attitude"].astype(float)
    groups = [(g, cols[by] == g) for g in dict.fromkeys(cols[by].tolist())]
    groups.append(("all", cols["fault_kind"] != "none"))
    rows = []
    for group, mask in groups:
        if not mask.any():
            continue
        draws = _draws(cols, mask, boot)
        points = {}
        for controller in draws:
            mine = mask & (cols["controller"] == controller)
            points[controller] = (float(survived[mine].mean()), _median(rmse[mine & after]), int(mine.sum()))
        ordered = sorted(
            points, key=lambda c: (-points[c][0], points[c][1] if math.isfinite(points[c][1]) else math.inf)
        )
        best, second = ordered[0], (ordered[1] if len(ordered) > 1 else None)
        margin = points[best][0] - points[second][0] if second is not None else math.nan
        ci = _interval(draws[best][0] - draws[second][0], boot, level) if second is not None else None
        tie = None if second is None else _tied(points[best][0] - points[second][0], ci)
        verdicts = [
            _tied(points[best][0] - points[c][0], _interval(draws[best][0] - draws[c][0], boot, level))
            for c in ordered[1:]
        ]
        leaders = None if None in verdicts else 1 + sum(verdicts)
        rates = [p[0] for p in points.values()]
        rows.append({
            by: group, "runs": points[best][2], "seeds": len(set(cols["seed"][mask].tolist())) if "seed" in cols else 1,
            "best": best, "best_survival": points[best][0], "second": second,
            "second_survival": points[second][0] if second is not None else math.nan, "margin": margin,
            "margin_ci": ci, "tie": tie, "leaders": leaders, "spread": max(rates) - min(rates),
        })  # fmt: skip
    return rows


# ---------------------------------------------------------------------- controllability beside survival
def _airframes_of(manifest: dict[str, Any], names: Sequence[str]) -> dict[str, Any]:
    """The airframes called ``names``: from the manifest (``airframes``: their fields), else the presets of that
    name; a name neither knows is left out."""
    from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe

    stored = manifest.get("airframes") or {}
    out = {}
    for name in names:
        if name in stored:
            out[name] = Airframe.from_dict(stored[name])
        elif name in AIRFRAME_PRESETS:
            out[name] = Airframe.preset(name)
    return out


def controllability_table(table: pa.Table, airframes: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """The hover controllability of each airframe and lost rotor beside the survival of its flights.

    One row per controller, airframe (column ``airframe``; the plus quad of ``[flight] preset``, "", is left out)
    and lost rotor: ``none`` (the healthy flights, fault kind ``none``) and every rotor of a ``rotor_off`` fault
    (``fault_target``). ``rotors`` is its spin string (P counter-clockwise seen from above); ``acai`` and
    ``acai_no_yaw`` are Du et al.'s available control authority index rho (N, N m mixed) of the attainable wrench
    set with that rotor's thrust held at 0, in R^4 [T, tau_x, tau_y, tau_z] and in R^3 without yaw;
    ``controllable`` / ``controllable_no_yaw`` the verdict of :func:`quadsim.physics.controllability.analyse`
    (full-rank hover linearisation and rho > 0). Then per reallocation of the table (``none``, ``oracle``): the
    survival rate (no crash, flip or fly-away) and the recovered rate (survived and back in the recovery band, the
    heading included, to the end: :func:`score_table`) of its runs, NaN where it has none.

    ``airframes`` maps names to :class:`~quadsim.physics.airframe.Airframe` (default: the presets); an airframe
    it does not hold is left out. Empty for a table without an ``airframe`` column.
    """
    from quadsim.physics.controllability import analyse

    if "airframe" not in table.column_names or table.num_rows == 0:
        return []
    cols = _columns(table)
    names = [n for n in dict.fromkeys(cols["airframe"].tolist()) if n]
    airframes = airframes if airframes is not None else _airframes_of({}, names)
    realloc = cols["reallocate"] if "reallocate" in cols else np.full(table.num_rows, "none", dtype=object)
    choices = [c for c in REALLOCATE_CHOICES if (realloc == c).any()]
    rotor_off = cols["fault_kind"] == "rotor_off"
    healthy = cols["fault_kind"] == "none"
    survived = cols["outcome"] == "survived"
    recovered = survived & np.isfinite(cols["recovery_time_s"].astype(float))
    rows = []
    for controller in dict.fromkeys(cols["controller"].tolist()):
        for name in names:
            airframe = airframes.get(name)
            if airframe is None:
                continue
            mine = (cols["controller"] == controller) & (cols["airframe"] == name)
            targets = sorted(set(cols["fault_target"][mine & rotor_off].tolist()), key=lambda t: int(t[5:]))
            losses = [("none", mine & healthy, ())] * bool((mine & healthy).any())
            losses += [(t[5:], mine & rotor_off & (cols["fault_target"] == t), (int(t[5:]) - 1,)) for t in targets]
            for lost, mask, failed in losses:
                with_yaw, no_yaw = analyse(airframe, failed=failed), analyse(airframe, failed=failed, yaw=False)
                row = {
                    "controller": controller, "airframe": name,
                    "rotors": "".join("P" if s > 0 else "N" for s in airframe.rotor_spins), "lost": lost,
                    "acai": with_yaw.acai, "controllable": with_yaw.controllable, "acai_no_yaw": no_yaw.acai,
                    "controllable_no_yaw": no_yaw.controllable,
                }  # fmt: skip
                for choice in choices:
                    group = mask & (realloc == choice)
                    n = int(group.sum())
                    row[f"survival_{choice}"] = float(survived[group].mean()) if n else math.nan
                    row[f"recovered_{choice}"] = float(recovered[group].mean()) if n else math.nan
                rows.append(row)
    return rows


def controllability_text(rows: Sequence[dict[str, Any]]) -> str:
    """:func:`controllability_table` as Markdown: what its columns are, then the table."""
    how = (
        "Per airframe and lost rotor (`none`: the healthy flights), the hover controllability of the airframe with "
        "that rotor's thrust held at 0 (`quadsim airframes`; Du, Quan, Yang and Cai 2015): `acai` is the available "
        "control authority index rho (N, N m), the signed distance from the hover wrench [m g, 0, 0, 0] to the "
        "boundary of the attainable wrench set, `controllable` whether the hover is controllable (rho > 0, full "
        "rank); `_no_yaw` the same for [T, tau_x, tau_y] (the vehicle lets its yaw go). Beside it, per "
        "reallocation (`none`: the allocation keeps the failed rotor; `oracle`: it drops it from the onset), the "
        "share of the flights that survived (no crash, flip or fly-away: what the index without yaw predicts) and "
        "that recovered (survived, and back in the recovery band, heading included, to the end: what the index "
        "with yaw predicts)."
    )
    columns = list(rows[0])
    if len({r["controller"] for r in rows}) == 1:
        columns.remove("controller")
    return how + "\n\n" + markdown_table(rows, columns)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.3g}"
    if isinstance(value, tuple):  # an interval
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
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
    separation = separation_table(table)
    controllability = []
    if "airframe" in table.column_names:
        names = [n for n in dict.fromkeys(cols["airframe"].tolist()) if n]
        controllability = controllability_table(table, _airframes_of(manifest, names))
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
        "## What separates the controllers",
        "",
        separation_text(separation),
        "",
    ]
    if "airframe" in table.column_names:
        text += [
            "## Scores per airframe",
            "",
            markdown_table(score_table(table, by="airframe"), ["airframe", "controller", *SCORE_COLUMNS]),
            "",
        ]
    if controllability:
        text += ["## Controllability and survival", "", controllability_text(controllability), ""]
    isolation = isolation_table(table)
    if isolation:
        text += ["## Fault isolation", "", isolation_text(isolation), ""]
    text += [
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
    (out / "separation.json").write_text(json.dumps([_json_row(r) for r in separation], indent=2))
    if isolation:
        (out / "isolation.json").write_text(json.dumps([_json_row(r) for r in isolation], indent=2))
    if controllability:
        (out / "controllability.json").write_text(json.dumps([_json_row(r) for r in controllability], indent=2))
    return path


def _json_row(row: dict[str, Any]) -> dict[str, Any]:
    """A row for JSON: NaN as null, an interval as a list."""
    return {
        k: None if isinstance(v, float) and math.isnan(v) else list(v) if isinstance(v, tuple) else v
        for k, v in row.items()
    }


def separation_text(rows: Sequence[dict[str, Any]], by: str = "fault_family") -> str:
    """:func:`separation_table` as Markdown: how its intervals are made, then the table."""
    seeds = max((r["seeds"] for r in rows), default=0)
    how = (
        f"Per fault family (and over all faulty runs, `all`): the best controller by survival rate (then median "
        f"post-fault attitude RMSE), its survival margin over the second, the {CI_LEVEL:.0%} percentile bootstrap "
        f"interval of that margin over the seeds ({BOOTSTRAP_RESAMPLES} resamples of the {seeds} "
        f"seed{'s' if seeds != 1 else ''} drawn with replacement, generator seed {BOOTSTRAP_SEED}; paired: a "
        "resample draws the same seeds for both), `tie` "
        "where the interval contains 0 (or the margin is 0), `leaders`: how many controllers tie with the best so "
        "(the best included), and the spread of the survival rates across the controllers. A margin's interval "
        "lies within the range of its per-seed values (a resample's margin is a weighted mean of them)."
    )
    if seeds < 2:
        how += (
            " With one seed there is nothing to resample: no interval, no tie but an equal score, and no `leaders` "
            "count where scores differ."
        )
    elif seeds <= 3:  # P(every resample of one seed) = n^-n >= 2.5 %: the interval is the whole range
        how += (
            f" With {seeds} seeds it is that range: a margin of the same sign on every seed is no tie, which a "
            f"margin of pure noise is with probability {2.0 ** (1 - seeds):g}; a tie is the firmer verdict."
        )
    return how + "\n\n" + markdown_table(rows, [by, *SEPARATION_COLUMNS])
