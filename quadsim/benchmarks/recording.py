"""Recording benchmark: cost of writing a rollout's ``.rrd`` against the cost of simulating it.

One closed-loop flight (default 100 s = 10 000 control periods, paper-1 faults, observer and FTC on) is simulated
once and timed; :func:`quadsim.simulation.recording.save_rrd` then writes it ``rounds`` times into a temp folder and
the median
is reported, in s and as a ratio to the simulation time of the same run.

With ``frame_periods > 0`` the same signals (pose, outputs, faults, thrusts, saturation) of the first
``frame_periods`` periods are also logged frame by frame (``set_time`` + ``log`` per period and entity) and with
``send_columns``, both to a file, to show what the columnar API saves (``frame_speedup`` = frame / columns).
Prints one JSON line.

With ``--batch N``: N vehicles (paper-1's faults at seeds 0 .. N-1, observer and FTC on) fly one
:func:`~quadsim.simulation.simulate_batch` of ``duration`` s, timed once, then
:func:`~quadsim.simulation.batch_recording.save_batch_rrd` writes all of them (every period, every 2nd, every 10th), and
the first 8 alone (what ``quadsim campaign --record-runs 8`` writes), each ``rounds`` times (median, the whole
save: blueprint, logging, the file's fsync); each ratio is to the batch's simulation time in the same run (the goal
of issue 12: at most 0.05 with all vehicles).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np
import rerun as rr

from quadsim.faults import preset
from quadsim.physics.rotations import quat_wxyz_to_xyzw
from quadsim.simulation import Rollout, SimulationConfig, simulate, simulate_batch
from quadsim.simulation.batch_recording import save_batch_rrd
from quadsim.simulation.recording import TIMELINE, fault_events, log_rollout, save_rrd

__all__ = ["main", "run"]

_OUTPUT_NAMES = ("z", "phi", "theta", "psi")


def _log_frames(rec: rr.RecordingStream, rollout: Rollout) -> None:
    """The time series of :func:`~quadsim.simulation.recording.log_rollout`, one ``log`` call per period and entity."""
    quat = quat_wxyz_to_xyzw(rollout.quat)
    for k, t in enumerate(rollout.t):
        rec.set_time(TIMELINE, duration=float(t))
        rec.log("world/quad", rr.Transform3D(translation=rollout.position[k], quaternion=rr.Quaternion(xyzw=quat[k])))
        for i, name in enumerate(_OUTPUT_NAMES):
            rec.log(f"plots/outputs/{name}/reference", rr.Scalars(rollout.reference[k, i]))
            rec.log(f"plots/outputs/{name}/true", rr.Scalars(rollout.y_true[k, i]))
            rec.log(f"plots/outputs/{name}/measured", rr.Scalars(rollout.y_meas[k, i]))
        for j, channel in enumerate(rollout.channels):
            rec.log(f"plots/faults/{channel}/true", rr.Scalars(rollout.f_true[k, j]))
            rec.log(f"plots/faults/{channel}/estimated", rr.Scalars(rollout.f_hat[k, j]))
        for i in range(4):
            rec.log(f"plots/thrusts/rotor{i + 1}", rr.Scalars(rollout.thrusts[k, i]))
            rec.log(f"plots/saturation/rotor{i + 1}", rr.Scalars(float(rollout.saturation[k, i] != 0)))


def _head(rollout: Rollout, n: int) -> Rollout:
    arrays = {k: v[:n] for k, v in rollout.__dict__.items() if isinstance(v, np.ndarray)}
    return replace(rollout, **arrays)


def _timed_file_log(folder: Path, name: str, fn) -> float:
    rec = rr.RecordingStream("quadsim-bench", recording_id=str(uuid.uuid5(uuid.NAMESPACE_URL, name)))
    rec.save(folder / f"{name}.rrd")
    start = time.perf_counter()
    fn(rec)
    rec.flush()
    elapsed = time.perf_counter() - start
    rec.disconnect()
    return elapsed


def run(*, duration: float = 100.0, rounds: int = 3, frame_periods: int = 0) -> dict:
    """Measure and return the benchmark record (s, and ratios to the simulation time)."""
    schedule = preset("paper-1")
    onsets, labels = fault_events(schedule)
    start = time.perf_counter()
    rollout = simulate(SimulationConfig(duration=duration, faults=schedule))
    simulate_s = time.perf_counter() - start
    record: dict = {"benchmark": "recording", "duration_s": duration, "periods": int(rollout.t.size)}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        samples = []
        for i in range(rounds):
            start = time.perf_counter()
            path = save_rrd(rollout, folder / f"rollout{i}.rrd", onsets=onsets, fault_labels=labels)
            samples.append(time.perf_counter() - start)
        save_s = float(np.median(samples))
        record.update(
            rounds=rounds,
            simulate_s=round(simulate_s, 4),
            save_rrd_s=round(save_s, 4),
            ratio=round(save_s / simulate_s, 4),
            save_rrd_us_per_period=round(save_s / rollout.t.size * 1e6, 2),
            rrd_bytes=path.stat().st_size,
        )
        if frame_periods > 0:
            head = _head(rollout, frame_periods)
            frames_s = _timed_file_log(folder, "frames", lambda rec: _log_frames(rec, head))
            columns_s = _timed_file_log(folder, "columns", lambda rec: log_rollout(rec, head))
            record.update(
                frame_periods=int(head.t.size),
                frame_by_frame_s=round(frames_s, 4),
                send_columns_s=round(columns_s, 4),
                frame_speedup=round(frames_s / columns_s, 1),
            )
    return record


def run_batch(*, n: int = 256, duration: float = 20.0, rounds: int = 3, chosen: int = 8) -> dict:
    """Measure and return the batch benchmark record (module docstring)."""
    schedule = preset("paper-1")
    configs = [SimulationConfig(duration=duration, faults=schedule, seed=i) for i in range(n)]
    start = time.perf_counter()
    rollouts = simulate_batch(configs)
    simulate_s = time.perf_counter() - start
    record: dict = {
        "benchmark": "recording_batch",
        "vehicles": n,
        "duration_s": duration,
        "simulate_s": round(simulate_s, 4),
    }
    schedules = [schedule] * n
    with tempfile.TemporaryDirectory() as tmp:
        cases = (("all", n, 1), ("all_every_2", n, 2), ("all_every_10", n, 10), (f"first_{chosen}", min(chosen, n), 1))
        for name, count, every in cases:
            samples = []
            for i in range(rounds):
                start = time.perf_counter()
                path = save_batch_rrd(
                    rollouts[:count], Path(tmp) / f"{name}{i}.rrd", schedules=schedules[:count], every=every
                )
                samples.append(time.perf_counter() - start)
            save_s = float(np.median(samples))
            record[f"{name}_s"] = round(save_s, 4)
            record[f"{name}_ratio"] = round(save_s / simulate_s, 4)
            record[f"{name}_bytes"] = path.stat().st_size
        record["us_per_vehicle_period"] = round(record["all_s"] / (n * rollouts[0].t.size) * 1e6, 3)
    return record


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench recording", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=100.0, help="simulated flight (s, default 100)")
    parser.add_argument("--rounds", type=int, default=3, help="save_rrd repetitions, median reported (default 3)")
    parser.add_argument(
        "--frame-periods",
        type=int,
        default=1000,
        help="periods logged frame by frame vs send_columns for comparison (0 = skip, default 1000)",
    )
    parser.add_argument(
        "--batch", type=int, default=0, metavar="N", help="the batch benchmark of N vehicles instead (module docstring)"
    )
    args = parser.parse_args(argv)
    if args.batch > 0:
        record = run_batch(n=args.batch, duration=args.duration if args.duration != 100.0 else 20.0, rounds=args.rounds)
    else:
        record = run(duration=args.duration, rounds=args.rounds, frame_periods=args.frame_periods)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
