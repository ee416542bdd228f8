"""Score PID and a trained policy with the same code on each axis (paper §VI, Fig. 4b; issue: the yaw spec).

Protocol
--------
For each axis and seed, ``setpoints`` step responses from the hover keyframe (the env's episodes): the set-point
of the axis jumps at t = 0 from 0 to r, drawn uniform in the env's range (psi: [-pi/2, pi/2] rad; phi, theta:
[-0.3, 0.3] rad; z: [0.5, 2] m), the other set-points stay at hover; ``duration`` s of flight through
:func:`quadsim.simulation.simulate` (no fault, observer and FTC on as in the env). Each run is flown once by PID
(:class:`~quadsim.agents.pid.AttitudeAltitudePID`) and once by the policy
(:class:`~quadsim.agents.ddpg.PolicyController`) on the same set-points and the same noise seed.

A change larger than the axis can make in 5 s is not in the protocol: with the yaw limit (about 10 rad/s^2) and the
damping Ar/Izz (22.7 1/s) the steady yaw rate is at most about 0.44 rad/s, so a change of pi (from -pi/2 to pi/2)
takes about 7 s whatever the controller; from hover every set-point in [-pi/2, pi/2] is reachable in about 3.6 s.

Metrics (per run, on the true output y_true of the axis, error wrapped on angles)
----------------------------------------------------------------------------------
``rmse``           root mean square of e over the whole flight (transient included), m or rad;
``settling_time``  first time after which |e| < ``tolerance`` (0.01) until the end (s; inf if it never settles);
``settled_5s``     settling_time <= ``settle_limit`` (5 s) -- the yaw spec holds when this is true for every run;
``steady_error``   mean |e| over the last ``steady_window`` (5 s);
``noise_meas``     std of the measured axis (sensor noise included) over the steady window;
``noise_true``     std of the true axis over the steady window (what the vehicle does).
Per seed, the mean over the runs; over the seeds, mean and std (``settled_5s`` as the fraction of runs).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.agents.pid import AXES, AttitudeAltitudePID
from quadsim.assets import shipped_policy
from quadsim.envs.quad_fault import DEFAULT_SETPOINT_RANGE
from quadsim.physics.model import HOVER_HEIGHT
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import wrap_angle
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.atomic import replacing
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

__all__ = ["EvalSettings", "default_policy_path", "evaluate", "main", "run_metrics", "score_controller"]

log = logging.getLogger(__name__)

SETPOINT_RANGE = DEFAULT_SETPOINT_RANGE  # the env's random set-points
METRICS = ("rmse", "settling_time", "settled_5s", "steady_error", "noise_meas", "noise_true")


@dataclass(frozen=True, kw_only=True)
class EvalSettings:
    """Protocol constants (module docstring). Times in s, tolerance in rad (m on z)."""

    duration: float = 15.0
    tolerance: float = 0.01
    settle_limit: float = 5.0
    steady_window: float = 5.0
    control_dt: float = 0.01

    def __post_init__(self) -> None:
        for name in ("duration", "tolerance", "settle_limit", "steady_window", "control_dt"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"EvalSettings.{name} must be a finite number > 0, got {value!r}")


def default_policy_path() -> Path:
    """The shipped yaw policy, ``quadsim/assets/policies/psi_ddpg.zip``."""
    return shipped_policy()


def settling_time(t: np.ndarray, error: np.ndarray, tolerance: float) -> float:
    """First time of ``t`` after which |error| < tolerance to the end (s); inf if the last sample is outside."""
    outside = np.flatnonzero(np.abs(error) >= tolerance)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return math.inf if last + 1 >= len(t) else float(t[last + 1])


def run_metrics(
    t: np.ndarray, y_true: np.ndarray, y_meas: np.ndarray, setpoint: float, *, angle: bool, settings: EvalSettings
) -> dict[str, float]:
    """The metrics of the module docstring for one run of one axis (arrays over the control periods)."""
    e = setpoint - y_true
    if angle:
        e = wrap_angle(e)
    steady = t >= t[-1] - settings.steady_window + 1e-9
    ts = settling_time(t, e, settings.tolerance)
    return {
        "rmse": float(np.sqrt(np.mean(e**2))),
        "settling_time": ts,
        "settled_5s": float(ts <= settings.settle_limit),
        "steady_error": float(np.mean(np.abs(e[steady]))),
        "noise_meas": float(np.std(y_meas[steady])),
        "noise_true": float(np.std(y_true[steady])),
    }


def score_controller(
    make_controller: Callable[[], Any],
    *,
    axis: str,
    setpoints: Sequence[float],
    noise: bool,
    seed: int,
    params: QuadParams | None = None,
    settings: EvalSettings | None = None,
    on_rollout: Callable[[int, Any], None] | None = None,
) -> list[dict[str, float]]:
    """Fly one step response per set-point with a fresh ``make_controller()``; return the metrics of each run
    (``on_rollout(j, rollout)`` sees each flown rollout, j its set-point's index)."""
    settings = settings or EvalSettings()
    params = params or QuadParams.preset("paper")
    i = AXES.index(axis)
    runs = []
    for j, r in enumerate(setpoints):
        ref = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
        ref[i] = r
        config = SimulationConfig(
            params=params,
            duration=settings.duration,
            control_dt=settings.control_dt,
            sensor_noise_std=DEFAULT_SENSOR_NOISE_STD if noise else (0.0, 0.0, 0.0, 0.0),
            seed=seed * 1000 + j,
        )
        roll = simulate(config, lambda _t, ref=ref: ref, controller=make_controller())
        if on_rollout is not None:
            on_rollout(j, roll)
        metrics = run_metrics(
            roll.t, roll.y_true[:, i], roll.y_meas[:, i], float(r), angle=axis != "z", settings=settings
        )
        metrics["setpoint"] = float(r)
        metrics["terminated"] = roll.terminated
        if roll.terminated:  # an early stop is a failed run, whatever its metrics say
            metrics["settling_time"], metrics["settled_5s"] = math.inf, 0.0
        runs.append(metrics)
    return runs


def _summary(per_seed: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    out = {}
    for name in METRICS:
        values = np.array([s[name] for s in per_seed], dtype=float)
        finite = values[np.isfinite(values)]
        out[name] = {
            "mean": float(np.mean(values)) if finite.size == values.size else math.inf,
            "std": float(np.std(values)) if finite.size == values.size else math.nan,
        }
    return out


def evaluate(
    *,
    policy: str | Path | None = None,
    axes: Sequence[str] = ("psi", "phi", "theta"),
    seeds: int = 5,
    setpoints: int = 4,
    noise_levels: Sequence[bool] = (False, True),
    settings: EvalSettings | None = None,
    params: QuadParams | None = None,
    progress: bool = False,
    on_rollout: Callable[[str, Any], None] | None = None,
) -> dict[str, Any]:
    """Score PID and the policy on every axis, seed and noise level (module docstring).

    Parameters
    ----------
    policy
        SB3 ``.zip`` (default: the shipped yaw policy, :func:`default_policy_path`).
    axes
        Axes to score; the policy drives each one in turn ("beyond its environment" for phi and theta).
    seeds
        Number of seeds (0 .. seeds-1); each draws its own set-points and noise.
    setpoints
        Step responses per seed and axis.
    noise_levels
        False: no sensor noise; True: :data:`quadsim.simulation.disturbances.DEFAULT_SENSOR_NOISE_STD`.
    on_rollout
        Called with each evaluated episode's id (``{axis}-{clean|noise}-{pid|policy}-s{seed}-{k}``) and its
        :class:`~quadsim.simulation.Rollout` (``quadsim evaluate --video / --rerun``).

    Returns
    -------
    dict
        ``results[axis][noise]["pid" | "policy"]`` with ``summary`` (mean and std over the seeds), ``per_seed``
        and ``runs``; ``spec`` (the yaw spec: every noise-free psi run of the policy settled within 5 s) and
        ``spec_noise`` (the same with sensor noise; None when that level was not flown); ``observation``, what the
        policy observes (:func:`~quadsim.agents.ddpg.trained_observation_of`).
    """
    from tqdm import tqdm

    from quadsim.agents.ddpg import PolicyController, load_policy, trained_observation_of

    settings = settings or EvalSettings()
    params = params or QuadParams.preset("paper")
    policy_path = Path(policy) if policy is not None else default_policy_path()
    model = load_policy(policy_path)
    observation = trained_observation_of(policy_path)  # what the policy was trained to observe (its JSON)
    unknown = [a for a in axes if a not in AXES]
    if unknown or seeds < 1 or setpoints < 1:
        raise ValueError(f"evaluate: axes among {AXES} (got {list(axes)}), seeds >= 1 and setpoints >= 1")
    controllers = {
        "pid": lambda axis: lambda: AttitudeAltitudePID(params, settings.control_dt),
        "policy": lambda axis: (
            lambda: PolicyController(
                model, axis=axis, params=params, control_dt=settings.control_dt, observation=observation
            )
        ),
    }
    jobs = [(a, n, s) for a in axes for n in noise_levels for s in range(seeds)]
    results: dict[str, Any] = {}
    start = time.perf_counter()
    for axis, noise, seed in tqdm(jobs, desc="evaluating", disable=not progress):
        rng = np.random.default_rng([seed, AXES.index(axis)])
        targets = rng.uniform(*SETPOINT_RANGE[axis], size=setpoints).tolist()
        slot = results.setdefault(axis, {}).setdefault("noise" if noise else "clean", {})
        for name, factory in controllers.items():
            level = "noise" if noise else "clean"
            keep = None if on_rollout is None else (
                lambda j, roll, tag=f"{axis}-{level}-{name}-s{seed}": on_rollout(f"{tag}-{j}", roll)
            )  # fmt: skip
            runs = score_controller(
                factory(axis), axis=axis, setpoints=targets, noise=noise, seed=seed, params=params, settings=settings,
                on_rollout=keep,
            )  # fmt: skip
            entry = slot.setdefault(name, {"runs": [], "per_seed": []})
            entry["runs"].extend({"seed": seed, **r} for r in runs)
            entry["per_seed"].append({m: float(np.mean([r[m] for r in runs])) for m in METRICS})
    for axis_results in results.values():
        for slot in axis_results.values():
            for entry in slot.values():
                entry["summary"] = _summary(entry["per_seed"])

    def yaw_spec(level: str) -> dict[str, Any] | None:
        if "psi" not in results or level not in results["psi"]:
            return None
        runs = results["psi"][level]["policy"]["runs"]
        return {
            "met": all(r["settled_5s"] == 1.0 for r in runs),
            "runs": len(runs),
            "settled_within_5s": int(sum(r["settled_5s"] for r in runs)),
            "worst_settling_time": max(r["settling_time"] for r in runs),
        }

    return {
        "policy": str(policy_path),
        "observation": observation,
        "axes": list(axes),
        "seeds": seeds,
        "setpoints_per_seed": setpoints,
        "settings": settings.__dict__,
        "sensor_noise_std": list(DEFAULT_SENSOR_NOISE_STD),
        "results": results,
        "spec": yaw_spec("clean"),
        "spec_noise": yaw_spec("noise"),
        "wall_time_s": time.perf_counter() - start,
    }


def _fmt(stat: dict[str, float], scale: float = 1.0, digits: int = 3) -> str:
    mean, std = stat["mean"], stat["std"]
    if not math.isfinite(mean):
        return "inf (not settled)"
    return f"{mean * scale:.{digits}g} ± {std * scale:.2g}"


def markdown_table(report: dict[str, Any]) -> str:
    """The report as a Markdown table: one row per axis, noise level and controller (mean ± std over seeds)."""
    lines = [
        f"Policy `{report['policy']}` (observation: {report.get('observation', 'measurement')}); "
        f"{report['seeds']} seeds x {report['setpoints_per_seed']} step responses "
        f"from hover, {report['settings']['duration']:g} s each; mean ± std over the seeds.",
        "",
        "| axis | sensor noise | controller | RMSE (rad) | settling time to 0.01 (s) | settled <= 5 s | "
        "steady-state error (rad) | output std, measured (rad) | output std, true (rad) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for axis, by_noise in report["results"].items():
        for noise, by_ctrl in by_noise.items():
            for name, entry in by_ctrl.items():
                s = entry["summary"]
                lines.append(
                    f"| {axis} | {'on' if noise == 'noise' else 'off'} | {name} | {_fmt(s['rmse'])} | "
                    f"{_fmt(s['settling_time'])} | {s['settled_5s']['mean'] * 100:.0f} % | "
                    f"{_fmt(s['steady_error'])} | {_fmt(s['noise_meas'])} | {_fmt(s['noise_true'])} |"
                )
    for key, which in (("spec", "noise-free"), ("spec_noise", "with sensor noise")):
        spec = report.get(key)
        if spec:
            lines += [
                "",
                f"Yaw spec, {which} (every psi run settles to |e| < 0.01 rad within 5 s and stays): "
                f"{'met' if spec['met'] else 'NOT met'} ({spec['settled_within_5s']}/{spec['runs']} runs, worst "
                f"settling time {spec['worst_settling_time']:.2f} s).",
            ]
    return "\n".join(lines) + "\n"


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then move it over ``path`` (an old file survives a
    failed write)."""
    with replacing(path) as tmp:
        tmp.write_text(text)


#: Frames per second of ``quadsim evaluate --video``, and the control periods per row of ``--rerun`` (10 Hz).
VIDEO_FPS = 10
RERUN_EVERY = 10


def main(argv: Sequence[str] | None = None) -> int:
    """``quadsim evaluate``: PID vs the policy on each axis; writes ``evaluation.json`` and ``evaluation.md``."""
    parser = argparse.ArgumentParser(prog="quadsim evaluate", description=main.__doc__)
    parser.add_argument("--policy", type=Path, default=None, help="SB3 .zip (default: the shipped yaw policy)")
    parser.add_argument("--axes", nargs="+", default=["psi", "phi", "theta"], choices=AXES)
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (default 5)")
    parser.add_argument("--setpoints", type=int, default=4, help="step responses per seed and axis (default 4)")
    parser.add_argument("--duration", type=float, default=15.0, help="seconds per step response (default 15)")
    parser.add_argument("--noise", action="store_true", help="also score with the default sensor noise on")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--video", type=Path, metavar="DIR",
        help="an mp4 of each evaluated episode into DIR (the video extra; rendering is slow on the CPU: a 15-s "
        "episode is 150 frames at 10 fps, so keep --seeds and --setpoints small)",
    )  # fmt: skip
    parser.add_argument(
        "--video-size", default="640x480", metavar="WxH",
        help="--video: the frame size in pixels, each side a multiple of 8 in [16, 4096] (default 640x480; a smaller "
        "frame renders faster)",
    )  # fmt: skip
    parser.add_argument(
        "--rerun", type=Path, metavar="FILE",
        help="every evaluated episode into one Rerun recording (a tree per episode, 10 Hz), for quadsim view",
    )  # fmt: skip
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    episodes: dict[str, Any] = {}
    videos: list[Path] = []
    on_rollout = None
    if args.video is not None or args.rerun is not None:
        if args.video is not None:
            from quadsim.simulation.video import parse_size

            width, height = parse_size(args.video_size)  # a bad size: one line, exit 2, before anything flies
            from quadsim.simulation.video import _imageio

            _imageio()  # the extra is missing: say so before flying anything
            from quadsim.gl_backend import probe_offscreen

            probe_offscreen()  # so is a GL back-end that cannot render (GLBackendError: one line, exit 2)

        def on_rollout(name: str, rollout) -> None:
            if args.video is not None:
                from quadsim.simulation.video import save_video

                videos.append(
                    save_video(rollout, args.video / f"{name}.mp4", fps=VIDEO_FPS, width=width, height=height)
                )
            if args.rerun is not None:
                from quadsim.simulation.batch_recording import thinned

                episodes[name] = thinned(rollout, RERUN_EVERY)

    report = evaluate(
        policy=args.policy,
        axes=args.axes,
        seeds=args.seeds,
        setpoints=args.setpoints,
        noise_levels=(False, True) if args.noise else (False,),
        settings=EvalSettings(duration=args.duration),
        progress=True,
        on_rollout=on_rollout,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    _atomic_text(args.out / "evaluation.json", json.dumps(_json_safe(report), indent=1))
    table = markdown_table(report)
    _atomic_text(args.out / "evaluation.md", table)
    print(table)
    if args.video is not None:
        print(f"wrote {len(videos)} videos into {args.video}")
    if args.rerun is not None:
        from quadsim.simulation.batch_recording import save_batch_rrd

        path = save_batch_rrd(list(episodes.values()), args.rerun, ids=list(episodes))
        print(f"wrote {path} ({len(episodes)} episodes); open it: quadsim view {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
