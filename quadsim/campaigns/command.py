"""``quadsim campaign``: run a campaign file into a folder, or write the report of one.

::

    quadsim campaign SPEC.toml --out DIR [--resume] [--backend local|ray] [--address ADDR] [--workers N]
                     [--record-runs N] [--record-ids ID ...]
    quadsim campaign report DIR [--heatmap X Y]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def run_parser(prog: str = "quadsim campaign") -> argparse.ArgumentParser:
    """The options shared by ``quadsim campaign`` and ``quadsim benchmark``: where and how to run."""
    p = argparse.ArgumentParser(prog=prog)
    p.add_argument("--out", required=True, help="output folder (campaign.json, chunks/, results.parquet/.csv)")
    p.add_argument("--resume", action="store_true", help="keep the finished chunks in --out and fly the rest")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="where chunks run (default local)")
    p.add_argument("--address", help="ray: the cluster to join (e.g. auto, or HOST:6379); default: a local instance")
    p.add_argument(
        "--workers", type=_positive_int, help="local: worker processes (default: one per core); ray: local CPUs"
    )
    p.add_argument("--nthread", type=_positive_int, help="physics threads per chunk (default: cores / workers)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _report(argv: Sequence[str]) -> int:
    from quadsim.campaigns.report import write_report

    p = argparse.ArgumentParser(prog="quadsim campaign report")
    p.add_argument("dir", help="a finished campaign folder")
    p.add_argument(
        "--heatmap", nargs=2, metavar=("X", "Y"), default=("fault_magnitude", "fault_onset"),
        help="two columns of the result table for the survival heat map (default fault_magnitude fault_onset)",
    )  # fmt: skip
    args = p.parse_args(argv)
    try:
        path = write_report(args.dir, heatmap=tuple(args.heatmap))
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} and its figures")
    return 0


def run(spec, args: argparse.Namespace, spec_text: str | None):
    """Run ``spec`` with the options of :func:`run_parser`; prints the summary line; returns the CampaignResult."""
    from quadsim.campaigns.runner import run_campaign

    try:
        result = run_campaign(
            spec, args.out, spec_text=spec_text, backend=args.backend, workers=args.workers, nthread=args.nthread,
            address=args.address, resume=args.resume, progress=not args.quiet,
        )  # fmt: skip
    except KeyboardInterrupt:  # its workers (or its local Ray instance) are ended already: say how to go on
        print(f"interrupted: the finished chunks are in {args.out}; finish with --resume", file=sys.stderr)
        raise SystemExit(130) from None
    outcomes = result.table.column("outcome").to_pylist()
    summary = {
        "campaign": spec.name, "runs": len(outcomes), "flown_runs": result.flown_runs,
        "resumed_chunks": result.resumed_chunks, "survived": outcomes.count("survived"),
        "errors": outcomes.count("error"), "wall_time_s": round(result.wall_time_s, 2),
        "runs_per_s": round(result.flown_runs / result.wall_time_s, 2) if result.wall_time_s > 0 else None,
        "backend": args.backend,
    }  # fmt: skip
    print(json.dumps(summary))
    return result


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        return _report(argv[1:])
    from quadsim.campaigns.results import CampaignFileError
    from quadsim.campaigns.spec import load_campaign

    p = run_parser()
    p.add_argument("spec", help="campaign .toml file (or a shipped campaign's name)")
    p.add_argument(
        "--record-runs", type=int, default=0, metavar="N",
        help="fly the first N runs again with every signal into DIR/recording.rrd (quadsim view opens it)",
    )  # fmt: skip
    p.add_argument("--record-ids", nargs="+", default=[], metavar="ID", help="... and/or the runs with these run ids")
    args = p.parse_args(argv)
    try:
        spec = load_campaign(args.spec)
        path = Path(args.spec)
        recording = args.record_runs or args.record_ids
        if recording:
            from quadsim.campaigns.recording import chosen_runs, record_runs

            chosen = {"count": args.record_runs, "run_ids": args.record_ids}
            chosen_runs(spec, **chosen)  # an unknown id fails before the campaign flies
        run(spec, args, path.read_text() if path.is_file() else None)
        if recording:
            print(f"wrote {record_runs(spec, args.out, **chosen, nthread=args.nthread or 0)}; open it: quadsim view")
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        kind = "" if isinstance(exc, (ValueError, CampaignFileError)) else f"{type(exc).__name__}: "
        print(f"error: {kind}{exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/results.parquet and results.csv; report: quadsim campaign report {args.out}")
    return 0
