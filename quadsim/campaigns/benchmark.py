"""``quadsim benchmark``: the fixed, versioned fault-tolerance benchmark (BENCHMARK.md), and its leaderboard.

The benchmark is a campaign shipped in the package, ``quadsim/assets/campaigns/quadsim-ftc-v1.1.toml``
(:data:`BENCHMARK`): its faults, axes, metrics and baseline controllers are fixed by its version. ``--benchmark``
flies another version (``quadsim-ftc-v1``: the same flights, which its published numbers scored with the scoring
that v1.1 corrects, BENCHMARK.md) or a campaign file of the same layout. ``--quick`` flies a subset of it, the same
file reduced by :func:`quick_variant` (one seed, the first onset, the middle magnitude of every family; every
family, channel and controller), named ``quadsim-ftc-v1.1-quick``.

::

    quadsim benchmark --out DIR [--quick] [--benchmark NAME|FILE.toml] [--controller [NAME=]package.module:factory
                      ...] [--no-baselines] [--leaderboard BENCHMARK.md] [the options of quadsim campaign: --resume,
                      --backend, ...]

It writes the campaign folder (results, report, figures; :mod:`quadsim.campaigns.report`) and ``leaderboard.md``
(one row per controller over every faulty run, ranked by survival rate, then median post-fault attitude RMSE; equal
scores share a rank, and a second rank, ``rank_ci``, shared by controllers whose difference lies within the noise of
the seeds; the SHA-256 of each file scored; :func:`leaderboard`; then what separates the controllers per fault
family, :func:`~quadsim.campaigns.report.separation_table`), and with ``--leaderboard FILE`` puts those tables, the
command and the version that made them between the markers ``<!-- leaderboard:start -->`` and
``<!-- leaderboard:end -->`` of FILE.
"""

from __future__ import annotations

import math
import shlex
import sys
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["BENCHMARK", "benchmark_text", "leaderboard", "leaderboard_text", "main", "quick_variant"]

#: The benchmark ``quadsim benchmark`` flies by default: its current version.
BENCHMARK = "quadsim-ftc-v1.1"
START, END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"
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
    return "\n\n".join([markdown_table(shown, _LEADERBOARD_COLUMNS), how, separation_text(separation)])


def _update_doc(path: Path, block: str) -> None:
    text = path.read_text() if path.is_file() else ""
    if START in text and END in text:
        head, rest = text.split(START, 1)
        _, tail = rest.split(END, 1)
        text = f"{head}{START}\n{block}\n{END}{tail}"
    else:
        text = f"{text.rstrip()}\n\n{START}\n{block}\n{END}\n" if text else f"{START}\n{block}\n{END}\n"
    path.write_text(text)


def main(argv: Sequence[str] | None = None) -> int:
    from importlib.metadata import version

    from quadsim.campaigns.command import run, run_parser
    from quadsim.campaigns.report import separation_table, write_report
    from quadsim.campaigns.results import controller_files
    from quadsim.campaigns.spec import parse_campaign

    argv = list(sys.argv[1:] if argv is None else argv)
    p = run_parser("quadsim benchmark")
    p.add_argument("--quick", action="store_true", help="the quick subset (one seed, one onset, one magnitude)")
    p.add_argument(
        "--benchmark", default=BENCHMARK, metavar="NAME|FILE",
        help=f"the benchmark: a shipped version (default {BENCHMARK}; quadsim-ftc-v1) or a campaign .toml file",
    )  # fmt: skip
    p.add_argument(
        "--controller", action="append", default=[], metavar="[NAME=]MODULE:FACTORY",
        help="score your own controller (repeatable); a campaign controller entry, e.g. mypkg.ctrl:make+ftc",
    )  # fmt: skip
    p.add_argument("--no-baselines", action="store_true", help="fly only the --controller entries")
    p.add_argument("--leaderboard", type=Path, help="also write the leaderboard into this Markdown file (markers)")
    args = p.parse_args(argv)
    try:
        data = tomllib.loads(benchmark_text(args.benchmark))
    except (FileNotFoundError, tomllib.TOMLDecodeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    base_dir = Path(args.benchmark).parent if Path(args.benchmark).is_file() else None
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
        result = run(spec, args, None)
        write_report(args.out)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = leaderboard(result.table, files=controller_files(spec))
    command = "quadsim benchmark " + " ".join(shlex.quote(a) for a in argv)
    block = "\n".join(
        [
            f"`{spec.name}` (version {spec.version}, spec digest `{spec.digest[:16]}`), quadsim {version('quadsim')}: "
            f"{len(result.table)} runs, made by `{command}`.",
            "",
            leaderboard_text(rows, separation_table(result.table)),
        ]
    )
    out = Path(args.out)
    (out / "leaderboard.md").write_text(f"# Leaderboard of {spec.name}\n\n{block}\n")
    if args.leaderboard is not None:
        _update_doc(args.leaderboard, block)
    print(block)
    return 0
