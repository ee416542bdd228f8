"""``quadsim benchmark``: the fixed, versioned fault-tolerance benchmark (BENCHMARK.md), and its leaderboard.

The benchmark is a campaign shipped in the package, ``quadsim/assets/campaigns/NAME.toml``: its faults, axes,
metrics and baseline controllers are fixed by its version. ``--version`` picks one by its major version
(:data:`VERSIONS`): 1 is ``quadsim-ftc-v1.1`` (:data:`BENCHMARK`, the default: version 1 stays frozen, and what
``quadsim benchmark`` flew stays what it flies), 2 is ``quadsim-ftc-v2`` (:data:`BENCHMARK_V2`: three airframes,
a leaderboard per airframe). ``--benchmark`` flies any shipped version by name (``quadsim-ftc-v1``: the flights
of 1.1, which its published numbers scored with the scoring that v1.1 corrects, BENCHMARK.md) or a campaign file
of the same layout. ``--airframe NAME`` flies one airframe of it (:func:`airframe_variant`), ``--quick`` a subset
of it (:func:`quick_variant`: one seed, the first onset, the middle magnitude of every family; every family,
channel, airframe and controller), named ``quadsim-ftc-v1.1-quick``, ``quadsim-ftc-v2-firefly-quick`` and so on.

::

    quadsim benchmark --out DIR [--version 1|2 | --benchmark NAME|FILE.toml] [--quick] [--airframe NAME]
                      [--controller [NAME=]package.module:factory ...] [--no-baselines]
                      [--leaderboard BENCHMARK.md] [the options of quadsim campaign: --resume, --backend, ...]

It writes the campaign folder (results, report, figures; :mod:`quadsim.campaigns.report`) and ``leaderboard.md``
(one row per controller over every faulty run, ranked by survival rate, then median post-fault attitude RMSE; equal
scores share a rank, and a second rank, ``rank_ci``, shared by controllers whose difference lies within the noise of
the seeds; the SHA-256 of each file scored; :func:`leaderboard`; then what separates the controllers per fault
family, :func:`~quadsim.campaigns.report.separation_table`). A benchmark that flies airframes has these per
airframe, each with the hover controllability of its rotor faults beside their survival
(:func:`controllability_rows`). With ``--leaderboard FILE`` it puts those tables, the command and the version that
made them between the markers of FILE: ``<!-- leaderboard:start -->`` and ``<!-- leaderboard:end -->`` for
version 1, ``<!-- leaderboard-v2:start -->`` and ``<!-- leaderboard-v2:end -->`` for version 2 (:func:`markers`:
by the file's ``version``),
so that each version's section stays as its own run left it.
"""

from __future__ import annotations

import math
import re
import shlex
import sys
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "BENCHMARK",
    "BENCHMARK_V2",
    "VERSIONS",
    "airframe_leaderboard_text",
    "airframe_variant",
    "benchmark_text",
    "controllability_rows",
    "leaderboard",
    "leaderboard_text",
    "main",
    "markers",
    "quick_variant",
]

#: The benchmark ``quadsim benchmark`` flies by default (``--version 1``): version 1's current scoring.
BENCHMARK = "quadsim-ftc-v1.1"
#: Version 2: three airframes, a leaderboard per airframe (``--version 2``).
BENCHMARK_V2 = "quadsim-ftc-v2"
#: ``--version`` -> the shipped benchmark it flies.
VERSIONS = {"1": BENCHMARK, "2": BENCHMARK_V2}
START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"
START_V2, END_V2 = "<!-- leaderboard-v2:start -->", "<!-- leaderboard-v2:end -->"
_LEADERBOARD_COLUMNS = (
    "rank", "controller", "runs", "survival_rate", "survival_ci", "median_rmse_after_attitude", "rmse_ci",
    "rank_ci", "median_rmse_after_z", "median_recovery_time_s", "median_detection_delay_s", "sha256",
)  # fmt: skip
_SHA256_SHOWN = 16  # hex digits of a scored file's SHA-256 in the Markdown table (campaign.json has them all)


def benchmark_text(source: str | Path = BENCHMARK) -> str:
    """The text of a benchmark: a shipped campaign by name (default :data:`BENCHMARK`), or a campaign file.

    Raises FileNotFoundError (naming the shipped campaigns) for neither.
    """
    from quadsim.campaigns.spec import available_campaigns

    shipped = available_campaigns()
    if Path(source).suffix != ".toml" and str(source) in shipped:  # a shipped name may hold a dot: v1.1
        return resources.files("quadsim.assets").joinpath("campaigns", f"{source}.toml").read_text()
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(
            f"no benchmark {source!r}: not a campaign file, nor a shipped one ({', '.join(shipped)})"
        )
    return path.read_text()


def quick_variant(data: dict[str, Any]) -> dict[str, Any]:
    """The ``--quick`` subset of a benchmark document: one seed, the first onset and the middle magnitude of every
    fault family (every family, channel and controller kept)."""
    data = {**data, "name": f"{data['name']}-quick", "axes": dict(data.get("axes", {}))}
    seeds = data["axes"].get("seed", [0])
    data["axes"]["seed"] = seeds[:1] if isinstance(seeds, list) else seeds
    blocks = []
    for block in data.get("faults", []):
        block = dict(block)
        for key in ("onset", "magnitude"):
            value = block.get(key)
            if isinstance(value, list) and value:
                block[key] = [value[0]] if key == "onset" else [value[(len(value) - 1) // 2]]
        blocks.append(block)
    data["faults"] = blocks
    return data


def airframe_variant(data: dict[str, Any], name: str) -> dict[str, Any]:
    """The ``--airframe NAME`` part of a benchmark document: its ``[axes] airframe`` reduced to ``name`` (an entry
    as the file gives it: a preset name or a path), the ``[[faults]]`` blocks of other airframes dropped; the same
    runs (the same run ids) as the full document flies on that airframe. Named ``{name of data}-{name}``.

    Raises ValueError naming the airframes the document flies when ``name`` is not one of them.
    """
    axes = dict(data.get("axes", {}))
    entries = axes.get("airframe", [])
    entries = entries if isinstance(entries, list) else [entries]
    if name not in entries:
        shown = [e for e in entries if isinstance(e, str)]
        raise ValueError(
            f"--airframe: {name!r} is not an airframe of {data['name']}; allowed: {shown}"
            if shown
            else f"--airframe: {data['name']} flies no airframe axis ([axes] airframe)"
        )
    axes["airframe"] = [name]
    blocks = []
    for block in data.get("faults", []):
        on = block.get("airframe")
        if on is None:
            blocks.append(block)
        elif name in (on if isinstance(on, list) else [on]):
            blocks.append({**block, "airframe": name})
    return {**data, "name": f"{data['name']}-{name}", "axes": axes, "faults": blocks}


def markers(version: str) -> tuple[str, str]:
    """The markers between which ``--leaderboard`` writes the tables of a benchmark of ``version`` (its file's
    ``version``): :data:`START_V2` / :data:`END_V2` (``<!-- leaderboard-v2:start -->``, ``... :end -->``) for
    version 2 and 2.x, :data:`START` / :data:`END` (``<!-- leaderboard:start -->``, ``... :end -->``) for every
    other (version 1, 1.1, a campaign file's own)."""
    return (START_V2, END_V2) if version.split(".", 1)[0] == "2" else (START, END)


def leaderboard(table, *, files: Mapping[str, dict[str, str] | None] | None = None) -> list[dict[str, Any]]:
    """One row per controller over the faulty runs, ranked by survival rate (higher first), then by median
    post-fault attitude RMSE (lower first; none is last).

    ``rank``: equal scores (both keys equal) share a rank, and the next rank skips as many (standard competition
    ranking: 1, 2, 2, 4); rows of equal rank keep the order of the controllers in the spec. ``rank_ci``: 1 + the
    number of controllers that beat this one beyond the seeds' noise (a bootstrap over the seeds:
    :func:`~quadsim.campaigns.report.controller_intervals`), so that controllers whose difference lies within the
    noise share a rank; ``survival_ci`` and ``rmse_ci`` the intervals behind it, ``beaten_by`` the controllers that
    beat it (None and [] with one seed). ``sha256``: the SHA-256 of the file scored (the policy ``.zip``, the
    factory module's source) from ``files`` (:func:`~quadsim.campaigns.results.controller_files`), None without.
    """
    import pyarrow.compute as pc

    from quadsim.campaigns.report import controller_intervals, score_table

    faulty = table.filter(pc.not_equal(table.column("fault_kind"), "none"))
    rows = [r for r in score_table(faulty) if r["fault_family"] == "all"]
    intervals = controller_intervals(faulty)

    def key(r: dict[str, Any]) -> tuple[float, float]:
        rmse = r["median_rmse_after_attitude"]
        return (-r["survival_rate"], rmse if not math.isnan(rmse) else math.inf)

    rows.sort(key=key)
    keys = [key(r) for r in rows]
    files = files or {}
    out = []
    for k, r in zip(keys, rows, strict=True):
        scored = files.get(r["controller"])
        out.append({
            "rank": keys.index(k) + 1, **r, **intervals[r["controller"]],
            "sha256": scored["sha256"] if scored else None,
        })  # fmt: skip
    return out


def leaderboard_text(rows: Sequence[dict[str, Any]], separation: Sequence[dict[str, Any]]) -> str:
    """The leaderboard's Markdown: the table of :func:`leaderboard` (a file's SHA-256 cut to its first 16 hex
    digits), how to read ``rank_ci``, and the per-family table of
    :func:`~quadsim.campaigns.report.separation_table`."""
    return "\n\n".join(_leaderboard_parts(rows, separation))


def _leaderboard_parts(rows: Sequence[dict[str, Any]], separation: Sequence[dict[str, Any]]) -> list[str]:
    """[the leaderboard's table, how to read it, how the per-family table is made, that table] (Markdown)."""
    from quadsim.campaigns.report import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, CI_LEVEL, markdown_table, separation_text

    shown = [{**r, "sha256": r["sha256"][:_SHA256_SHOWN] if r["sha256"] else None} for r in rows]
    how = (
        f"`rank` orders by survival rate, then median post-fault attitude RMSE (equal scores share it); `rank_ci` is "
        f"1 + the number of controllers that beat this one beyond the seeds' noise: the {CI_LEVEL:.0%} percentile "
        f"bootstrap interval over the seeds ({BOOTSTRAP_RESAMPLES} resamples, generator seed {BOOTSTRAP_SEED}, "
        "paired by seed) of their survival difference lies above 0, or it contains 0 and that of their median RMSE "
        "difference lies below 0; controllers nobody beats share rank 1. `survival_ci`, `rmse_ci`: the intervals of "
        "each controller's own score. `sha256`: the file scored (a policy .zip, a factory's module), first 16 hex "
        "digits (campaign.json has them whole)."
    )
    separation_how, separation_rows = separation_text(separation).split("\n\n", 1)
    return [markdown_table(shown, _LEADERBOARD_COLUMNS), how, separation_how, separation_rows]


_ROTOR_INDEXED = ("rotor_off", "loss_of_effectiveness")  # rotor faults with a controllability index


def controllability_rows(table, airframe) -> list[dict[str, Any]]:
    """The hover controllability of each rotor fault of ``airframe`` (an :class:`~quadsim.physics.airframe.Airframe`)
    beside the survival of its flights in ``table``.

    One row per rotor-fault family and magnitude flown on it (``rotor_off``: the rotor's thrust held at 0;
    ``loss_of_effectiveness``: its upper thrust limit times 1 - magnitude, Du et al.'s eta; a stuck rotor has no
    such index and is left out), over the rotors it was flown on: ``acai`` and ``acai_no_yaw``, the smallest over
    those rotors of :func:`quadsim.physics.controllability.analyse`'s index with and without yaw (N, N m), with
    ``controllable`` / ``controllable_no_yaw`` true only if the hover is controllable after the loss of each of
    them; then ``survival <controller>`` per controller, the share of those flights that survived. Empty for a
    table without rotor faults on ``airframe``.
    """
    import numpy as np

    from quadsim.physics.controllability import analyse

    data = table.select(["controller", "airframe", "fault_family", "fault_kind", "fault_target", "fault_magnitude",
                         "outcome"]).to_pylist()  # fmt: skip
    data = [r for r in data if r["airframe"] == airframe.name and r["fault_kind"] in _ROTOR_INDEXED]
    controllers = list(dict.fromkeys(r["controller"] for r in data))
    groups: dict[tuple[str, str, float], list[dict[str, Any]]] = {}
    for r in data:
        groups.setdefault((r["fault_family"], r["fault_kind"], r["fault_magnitude"]), []).append(r)
    rows = []
    for (family, kind, magnitude), runs in groups.items():
        rotors = sorted({int(r["fault_target"][5:]) for r in runs})
        results = []
        for rotor in rotors:
            if kind == "rotor_off":
                loss = {"failed": (rotor - 1,)}
            else:
                efficiency = np.ones(airframe.n_rotors)
                efficiency[rotor - 1] = 1.0 - magnitude
                loss = {"efficiency": efficiency}
            results.append((analyse(airframe, **loss), analyse(airframe, yaw=False, **loss)))
        row = {
            "fault_family": family, "magnitude": magnitude if kind != "rotor_off" else None,
            "rotors": ",".join(map(str, rotors)), "acai": min(w.acai for w, _ in results),
            "controllable": all(w.controllable for w, _ in results),
            "acai_no_yaw": min(n.acai for _, n in results),
            "controllable_no_yaw": all(n.controllable for _, n in results),
        }  # fmt: skip
        for c in controllers:
            mine = [r for r in runs if r["controller"] == c]
            row[f"survival {c}"] = sum(r["outcome"] == "survived" for r in mine) / len(mine) if mine else math.nan
        rows.append(row)
    return rows


def airframe_leaderboard_text(table, airframes, *, files: Mapping[str, dict[str, str] | None] | None = None) -> str:
    """The leaderboard of a benchmark that flies ``airframes`` (its :class:`~quadsim.physics.airframe.Airframe`s, in
    order): how to read its tables, then per airframe a section with its vehicle, its leaderboard (:func:`leaderboard`
    of its runs), the controllability of its rotor faults beside their survival (:func:`controllability_rows`) and
    what separates the controllers per fault family on it
    (:func:`~quadsim.campaigns.report.separation_table`)."""
    import pyarrow.compute as pc

    from quadsim.campaigns.report import markdown_table, separation_table

    how = (
        "Per rotor-fault family and magnitude (over the rotors it was flown on), the hover controllability of the "
        "airframe after that loss (Du, Quan, Yang and Cai 2015; `quadsim airframes`): `acai`, the available control "
        "authority index rho (N, N m), the signed distance from the hover wrench [m g, 0, 0, 0] to the boundary of "
        "the attainable wrench set (the smallest over those rotors; a rotor off has its thrust held at 0, a loss "
        "its upper limit times 1 - magnitude), `controllable` whether the hover is controllable (rho > 0 and full "
        "rank) after each of those losses; `_no_yaw` the same for [T, tau_x, tau_y] (the vehicle lets its yaw go: "
        "what survival needs, where rho > 0); then the survival rate of each controller on those flights. A stuck "
        "rotor has no such index (left out)."
    )
    intro, sections = [], []
    for airframe in airframes:
        sub = table.filter(pc.equal(table.column("airframe"), airframe.name))
        if sub.num_rows == 0:
            continue
        board, board_how, separation_how, separation = _leaderboard_parts(
            leaderboard(sub, files=files), separation_table(sub)
        )
        intro = intro or [board_how, how, separation_how]
        spins = "".join("P" if s > 0 else "N" for s in airframe.rotor_spins)
        lag = "motor lag on" if bool(sub.column("motor_lag")[0].as_py()) else "ideal motors"
        parts = [f"### {airframe.name}", f"{airframe.n_rotors} rotors ({spins}), {airframe.mass:g} kg, {lag}: "
                 f"{sub.num_rows} runs.", board]  # fmt: skip
        rows = controllability_rows(sub, airframe)
        if rows:
            parts += [f"Rotor faults of {airframe.name}: controllability and survival.", markdown_table(rows)]
        parts += [f"What separates the controllers on {airframe.name}, per fault family.", separation]
        sections.append("\n\n".join(parts))
    return "\n\n".join(intro + sections)


def _update_doc(path: Path, block: str, start: str = START, end: str = END) -> None:
    """Put ``block`` between the lines ``start`` and ``end`` of ``path`` (markers on lines of their own: a marker
    quoted in the text is not one), or append the markers and ``block`` where it has none."""
    text = path.read_text() if path.is_file() else ""
    first = re.search(rf"^{re.escape(start)}$", text, flags=re.MULTILINE)
    last = re.search(rf"^{re.escape(end)}$", text[first.end() :], flags=re.MULTILINE) if first else None
    if first and last:
        text = f"{text[: first.start()]}{start}\n{block}\n{end}{text[first.end() + last.end() :]}"
    else:
        text = f"{text.rstrip()}\n\n{start}\n{block}\n{end}\n" if text else f"{start}\n{block}\n{end}\n"
    path.write_text(text)


def _check_modules(spec) -> None:
    """ValueError naming the controller whose factory's module cannot be found from here (before any run flies,
    rather than an error row in every run). ``importlib.util.find_spec`` does not run the module, but imports the
    packages above it."""
    import importlib.util

    for c in spec.controllers:
        if c.factory is None:
            continue
        module = c.factory.partition(":")[0]
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise ValueError(
                f"controller {c.name!r}: no module {module!r} on the Python path (sys.path); run from the folder that "
                "holds it with PYTHONPATH=., or install its package"
            )


def main(argv: Sequence[str] | None = None) -> int:
    from importlib.metadata import version

    from quadsim.campaigns.command import run, run_parser
    from quadsim.campaigns.report import separation_table, write_report
    from quadsim.campaigns.results import controller_files
    from quadsim.campaigns.spec import parse_campaign

    argv = list(sys.argv[1:] if argv is None else argv)
    p = run_parser("quadsim benchmark")
    p.add_argument("--quick", action="store_true", help="the quick subset (one seed, one onset, one magnitude)")
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--version", choices=list(VERSIONS), default=None,
        help=f"the benchmark by version: {', '.join(f'{k} = {v}' for k, v in VERSIONS.items())} (default 1)",
    )  # fmt: skip
    which.add_argument(
        "--benchmark", default=None, metavar="NAME|FILE",
        help=f"the benchmark: a shipped version (default {BENCHMARK}; quadsim-ftc-v1, {BENCHMARK_V2}) or a "
        "campaign .toml file",
    )  # fmt: skip
    p.add_argument("--airframe", metavar="NAME", help="fly one airframe of the benchmark (version 2: paper, ...)")
    p.add_argument(
        "--controller", action="append", default=[], metavar="[NAME=]MODULE:FACTORY",
        help="score your own controller (repeatable); a campaign controller entry, e.g. mypkg.ctrl:make+ftc",
    )  # fmt: skip
    p.add_argument("--no-baselines", action="store_true", help="fly only the --controller entries")
    p.add_argument("--leaderboard", type=Path, help="also write the leaderboard into this Markdown file (markers)")
    args = p.parse_args(argv)
    source = args.benchmark or VERSIONS[args.version or "1"]
    try:
        data = tomllib.loads(benchmark_text(source))
        if args.airframe is not None:
            data = airframe_variant(data, args.airframe)
    except (FileNotFoundError, tomllib.TOMLDecodeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    base_dir = Path(source).parent if Path(source).is_file() else None
    if args.quick:
        data = quick_variant(data)
    extra = []
    for entry in args.controller:
        name, sep, target = entry.partition("=")
        if sep:  # NAME=MODULE:FACTORY[+observer|+ftc]
            base, _, suffix = target.partition("+")
            extra.append({"name": name, "controller": base, "observer": bool(suffix), "ftc": suffix == "ftc"})
        else:
            extra.append(entry)
    if args.no_baselines and not extra:
        print("error: --no-baselines needs at least one --controller", file=sys.stderr)
        return 2
    data["controllers"] = ([] if args.no_baselines else list(data["controllers"])) + extra
    try:
        spec = parse_campaign(data, base_dir=base_dir)
        _check_modules(spec)
        result = run(spec, args, None)
        write_report(args.out)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    files = controller_files(spec)
    if spec.airframes:
        tables = airframe_leaderboard_text(result.table, spec.airframes, files=files)
    else:
        tables = leaderboard_text(leaderboard(result.table, files=files), separation_table(result.table))
    command = "quadsim benchmark " + " ".join(shlex.quote(a) for a in argv)
    block = "\n".join(
        [
            f"`{spec.name}` (version {spec.version}, spec digest `{spec.digest[:16]}`), quadsim {version('quadsim')}: "
            f"{len(result.table)} runs, made by `{command}`.",
            "",
            tables,
        ]
    )
    out = Path(args.out)
    (out / "leaderboard.md").write_text(f"# Leaderboard of {spec.name}\n\n{block}\n")
    if args.leaderboard is not None:
        _update_doc(args.leaderboard, block, *markers(spec.version))
    print(block)
    return 0
