"""The ``quadsim`` command line.

Subcommands
-----------
``quadsim run SCENARIO --out DIR [--rrd]``  fly a scenario file (or a built-in name): rollout, summary, recording
``quadsim scenarios``            the built-in scenarios and fault presets
``quadsim view FILE.rrd [--web]``  open a recording in the Rerun viewer (``--web``: in a browser)
``quadsim reproduce --out DIR``  the paper's experiments (Figs 4-5) as figures, numbers and recordings (main job)
``quadsim train ...``            train a DDPG / TD3 / SAC agent on QuadFault-v0, or PPO / SAC on another id (``--env``)
``quadsim evaluate ...``         score PID and a policy on each axis (``quadsim evaluate --help``)
``quadsim campaign SPEC --out DIR``  a fault campaign (``quadsim campaign report DIR`` writes its report)
``quadsim benchmark --out DIR``  the fault-tolerance benchmark quadsim-ftc-v1.1 (``--quick``: a subset; ``--version 2``:
                                 three airframes, a leaderboard each)
``quadsim validate --out DIR``   MuJoCo vs the paper's equations: plot + summary
``quadsim params [--preset P]``  the parameter table with units and sources
``quadsim model --out FILE``     write the filled MJCF (open it with ``python -m mujoco.viewer --mjcf FILE``)
``quadsim airframes``            the airframe presets with sources, and their controllability after a rotor loss
``quadsim steps``                PID and position-hold step responses on the MuJoCo plant
``quadsim bench NAME``           speed benchmarks of the engine (one JSON line each)
``quadsim export POLICY.zip --onnx OUT.onnx``  a policy's deterministic action as ONNX (its layout in the metadata)
``quadsim export-gains --out DIR``  PID, eq (27), PI observer and mixer of a vehicle as JSON and a C header
``quadsim info``                 versions of quadsim and its key dependencies, the GL back-end, whether rendering works
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import platform
import sys
import time

from quadsim.physics.params import PRESETS, QuadParams

__all__ = ["main"]

log = logging.getLogger("quadsim")

BENCHMARKS = (
    "physics", "observer", "closed_loop", "batch", "vector_env", "recording", "live_rerun", "training", "campaign",
    "compile",
)  # fmt: skip
#: Subcommands whose argument parsing lives in their own module's ``main(argv)``.
DELEGATED = {
    "train": "quadsim.experiments.training",
    "evaluate": "quadsim.experiments.evaluation",
    "campaign": "quadsim.campaigns.command",
    "benchmark": "quadsim.campaigns.benchmark",
    "export": "quadsim.experiments.export",
    "export-gains": "quadsim.experiments.export:gains_main",
}


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from quadsim.simulation import simulate
    from quadsim.simulation.metrics import summarize
    from quadsim.simulation.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    rollout = simulate(
        scenario.config, scenario.reference(), controller=scenario.make_controller(), progress=not args.quiet
    )
    wall = time.perf_counter() - start
    rollout.save(str(out / "rollout.npz"))
    rollout.to_csv(str(out / "rollout.csv"))
    summary = summarize(rollout, scenario.faults) | {"scenario": scenario.name, "wall_time_s": round(wall, 3)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    written = ["rollout.npz", "rollout.csv", "summary.json"]
    if args.rrd:
        from quadsim.simulation.recording import fault_events, save_rrd

        onsets, labels = fault_events(scenario.faults)
        save_rrd(rollout, out / "recording.rrd", params=scenario.config.plant, onsets=onsets, fault_labels=labels)
        written.append("recording.rrd")
    status = rollout.terminated or "flew the whole run"
    print(
        f"{scenario.name}: {status} ({summary['flown_s']:.2f} s simulated in {wall:.2f} s); wrote "
        + ", ".join(f"{out}/{name}" for name in written)
    )
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from quadsim.faults import available_presets
    from quadsim.simulation.scenario import available_scenarios, load_scenario

    print("built-in scenarios (quadsim run NAME --out DIR):")
    for name in available_scenarios():
        print(f"  {name:10s} {load_scenario(name).description.splitlines()[0]}")
    print("fault presets ([faults] preset = NAME in a scenario file):")
    print("  " + ", ".join(available_presets()))
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    if args.web:
        from quadsim.simulation.web_viewer import serve_until_interrupted

        return serve_until_interrupted(args.file, host=args.host, web_port=args.port, grpc_port=args.grpc_port)
    from quadsim.simulation.recording import view

    view(args.file)  # a missing or broken file: main() prints the error naming it
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from quadsim.experiments.reproduction import ReproductionConfig, default_policy, reproduce

    if args.policy == "none":
        policy = None
    elif args.policy is None:
        shipped = default_policy()
        policy = str(shipped) if shipped else None
    else:
        policy = args.policy
    config = ReproductionConfig(
        seeds=args.seeds, duration=args.duration, time_shift=args.time_shift, step_duration=args.step_duration,
        policy=policy, workers=args.workers, sweep=not args.no_sweep, altitude_rate=not args.no_altitude_rate,
    )  # fmt: skip
    result = reproduce(args.out, config, progress=not args.quiet)
    print(
        f"{result['runs']} runs in {result['wall_time_s']:.1f} s (policy: {policy or 'none, PID on psi'}); wrote "
        f"{args.out}/numbers.md, numbers.csv, fig4a/4b/4cd/5 PNGs and recordings/*.rrd"
    )
    return 0


def _sweep_dt(args: argparse.Namespace, params: QuadParams) -> int:
    from pathlib import Path

    from quadsim.physics.validation import STEP_TOLERANCE, cheapest_step, sweep_physics_step, sweep_table

    rows = sweep_physics_step(args.cases, seed=args.seed, params=params, progress=not args.quiet)
    best = cheapest_step(rows)
    verdict = f"Cheapest setting within {STEP_TOLERANCE:g} m and {STEP_TOLERANCE:g} rad: " + (
        f"{best['integrator']} at {best['physics_dt_s'] * 1e3:g} ms." if best else "none."
    )
    text = f"{args.cases} validation cases of 3 s (seeds {args.seed}..{args.seed + args.cases - 1}).\n\n"
    text += sweep_table(rows) + "\n\n" + verdict + "\n"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep_dt.md").write_text(text)
    (out / "sweep_dt.json").write_text(json.dumps({"rows": rows, "cheapest": best}, indent=2))
    print(text)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    import mujoco

    from quadsim.physics.validation import run_validation, write_report

    params = QuadParams.preset(args.preset)
    if args.sweep_dt:
        return _sweep_dt(args, params)
    start = time.perf_counter()
    results = run_validation(args.cases, seed=args.seed, params=params, progress=not args.quiet)
    meta = {
        "preset": args.preset,
        "seed": args.seed,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "wall_time_s": round(time.perf_counter() - start, 2),
    }
    summary = write_report(results, args.out, params=params, meta=meta)
    print(
        f"{summary['cases']} cases: max position error {summary['max_position_error_m']:.2e} m, "
        f"max attitude error {summary['max_attitude_error_rad']:.2e} rad -> "
        f"{'PASS' if summary['passed'] else 'FAIL'}; wrote {args.out}/validation.png, summary.json, summary.md"
    )
    return 0 if summary["passed"] else 1


def _cmd_params(args: argparse.Namespace) -> int:
    params = QuadParams.preset(args.preset)
    sources = {name: (unit, source) for name, _, unit, source in QuadParams.describe()}
    print(f"| field | {args.preset} | unit | source |\n|---|---|---|---|")
    for name, (unit, source) in sources.items():
        print(f"| {name} | {getattr(params, name):g} | {unit} | {source} |")
    return 0


def _cmd_model(args: argparse.Namespace) -> int:
    if args.airframe:
        from quadsim.physics.airframe import Airframe
        from quadsim.physics.airframe_model import write_airframe_model

        airframe = Airframe.load(args.airframe)
        print(f"wrote {write_airframe_model(airframe, args.out, motor_lag=args.motor_lag)}")
        return 0
    from quadsim.physics.model import build_spec

    spec = build_spec(QuadParams.preset(args.preset))
    spec.compile()
    with open(args.out, "w") as fh:
        fh.write(spec.to_xml())
    print(f"wrote {args.out}")
    return 0


def _cmd_airframes(args: argparse.Namespace) -> int:
    from quadsim.physics.airframe import presets_table
    from quadsim.physics.controllability import airframes_table

    print(presets_table())
    print()
    print(airframes_table())
    return 0


def _cmd_steps(args: argparse.Namespace) -> int:
    from quadsim.experiments.step_response import (
        DEFAULT_STEPS,
        POSITION_STEPS,
        position_step_response,
        step_response,
    )

    params = QuadParams.preset(args.preset)
    print("| axis | step | overshoot | 2 % settling time | steady-state error | saturated periods |")
    print("|---|---|---|---|---|---|")
    for axis, step in (DEFAULT_STEPS | POSITION_STEPS).items():
        if axis in POSITION_STEPS:
            r = position_step_response(axis, step, params=params)
        else:
            r = step_response(axis, step, params=params)
        unit = "rad" if axis in ("phi", "theta", "psi") else "m"
        print(
            f"| {axis} | {step:g} {unit} | {r.overshoot_pct:.1f} % | {r.settling_time_s:.2f} s | "
            f"{r.steady_state_error:.1e} {unit} | {r.saturated_periods} |"
        )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    try:
        module = importlib.import_module(f"quadsim.benchmarks.{args.name}")
    except ModuleNotFoundError:
        print(f"error: benchmark {args.name!r} is not available in this version", file=sys.stderr)
        return 2
    module.main(args.rest)
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from quadsim.diagnostics import info_lines

    print("\n".join(info_lines(render=not args.no_render)))
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadsim", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action="version", version=f"quadsim {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reproduce", help="the paper's experiments (Figs 4-5): figures, numbers, recordings")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seeds", type=_positive_int, default=5, help="seeds per experiment (default 5)")
    p.add_argument("--duration", type=float, default=100.0, help="flight length (s, default 100)")
    p.add_argument("--time-shift", type=float, default=0.0, help="shift of the fault onsets (s, default 0)")
    p.add_argument("--step-duration", type=float, default=20.0, help="PID-vs-DRL step runs (s, default 20)")
    p.add_argument("--policy", help="policy .zip for psi (default: the shipped one; 'none': PID everywhere)")
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-sweep", action="store_true", help="skip the loss-of-effectiveness sweep")
    p.add_argument(
        "--no-altitude-rate",
        action="store_true",
        help="the z PID differentiates the height estimate instead of taking the altitude filter's climb rate",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_reproduce)

    for name in DELEGATED:  # listed here for the help text; main() hands their arguments over untouched
        sub.add_parser(name, help=f"see 'quadsim {name} --help'", add_help=False)

    p = sub.add_parser("run", help="fly a scenario (TOML file or built-in name)")
    p.add_argument("scenario", help="scenario .toml file or built-in name (quadsim scenarios)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--rrd", action="store_true", help="also write a Rerun recording (recording.rrd)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("scenarios", help="list the built-in scenarios and fault presets")
    p.set_defaults(func=_cmd_scenarios)

    p = sub.add_parser(
        "view", help="open a .rrd recording in the Rerun viewer (--web: in a browser, no display needed)"
    )
    p.add_argument("file", help=".rrd file")
    from quadsim.simulation.web_viewer import add_arguments as add_web_arguments  # standard library only

    add_web_arguments(p)  # --web, --host, --port, --grpc-port
    p.set_defaults(func=_cmd_view)

    p = sub.add_parser("validate", help="compare the MuJoCo model with the reference equations")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--cases", type=_positive_int, default=20, help="number of random cases (default 20)")
    p.add_argument(
        "--sweep-dt",
        action="store_true",
        help="compare integrators and physics steps (error and cost) instead; writes sweep_dt.md and .json",
    )
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="vehicle preset (default paper)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("params", help="print the parameter table")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("model", help="write the MJCF filled from a preset or an airframe")
    p.add_argument("--out", required=True, help="output .xml path")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    p.add_argument("--airframe", help="an airframe preset (quadsim airframes) or .toml file, instead of --preset")
    p.add_argument(
        "--motor-lag", choices=("exact", "up", "down", "none"), default="exact",
        help="with --airframe: the rotor actuators' thrust lag (airframes whose tau_up != tau_down need up, down or "
        "none)",
    )  # fmt: skip
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("airframes", help="airframe presets with their sources, and controllability after a rotor loss")
    p.set_defaults(func=_cmd_airframes)

    p = sub.add_parser("steps", help="PID step responses on the MuJoCo plant (Markdown table)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    p.set_defaults(func=_cmd_steps)

    p = sub.add_parser("bench", help="run a benchmark (prints one JSON line)")
    p.add_argument("name", choices=BENCHMARKS)
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the benchmark")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser(
        "info", help="versions of quadsim and its key dependencies, GL back-end, rendering (bug reports)"
    )
    p.add_argument("--no-render", action="store_true", help="skip the offscreen rendering probe")
    p.set_defaults(func=_cmd_info)
    return parser


def _version() -> str:
    from quadsim import __version__

    return __version__


#: Errors that name a file and what is wrong with it (module, class): the command prints them as one line.
FILE_ERRORS = (
    ("quadsim.agents.ddpg", "PolicyLoadError"),
    ("quadsim.simulation.loop", "RolloutFileError"),
    ("quadsim.simulation.recording", "RecordingFileError"),
    ("quadsim.campaigns.results", "CampaignFileError"),
    ("quadsim.experiments.training", "CheckpointError"),
)


def _file_errors() -> tuple[type[BaseException], ...]:
    """The classes of :data:`FILE_ERRORS` whose modules are loaded (an error of another cannot have been raised)."""
    loaded = (getattr(sys.modules.get(module), name, None) for module, name in FILE_ERRORS)
    return (FileNotFoundError, *(cls for cls in loaded if isinstance(cls, type)))


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Bad input is printed as one line and the exit status is 2: a missing, truncated or
    foreign input file (:data:`FILE_ERRORS`, ``FileNotFoundError``), ``error: <message naming the file>``, and a
    bad value (``ValueError``, which quadsim raises naming the field and its allowed range), ``error: <message>``;
    with ``--verbose`` a bad value's traceback is shown instead. An OpenGL back-end that cannot start
    (:class:`~quadsim.gl_backend.GLBackendError`) is printed the same way."""
    from quadsim.gl_backend import GLBackendError

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv and argv[0] in DELEGATED:
            logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
            module, _, function = DELEGATED[argv[0]].partition(":")
            return getattr(importlib.import_module(module), function or "main")(argv[1:]) or 0
        args = build_parser().parse_args(argv)
        logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
        return args.func(args)
    except GLBackendError as exc:  # the OpenGL back-end failed at the first render (at import: import_mujoco)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        bad_value = isinstance(exc, ValueError) and "--verbose" not in argv
        if not (bad_value or isinstance(exc, _file_errors())):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
