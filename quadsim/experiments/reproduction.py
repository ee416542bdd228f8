"""The paper's experiments (§VI, Figs. 4-5) as figures and numbers: ``quadsim reproduce --out DIR``.

Every run is a :func:`quadsim.simulation.simulate` flight of the MuJoCo plant at 10 ms RK4 / 10 ms control, from
hover, set-point z = 1 m, phi = theta = 0, psi = 0.5 rad, with sensor noise on every output at the default levels
of :data:`quadsim.simulation.disturbances.DEFAULT_SENSOR_NOISE_STD` (3 cm on z; so that the seeds differ). The
controllers and the PI observer see the altitude filter's estimate of z (docs/explanation/control.md, "Altitude noise"),
the z PID takes its rate term from the filter's climb rate (``SimulationConfig.altitude_rate``;
:attr:`ReproductionConfig.altitude_rate`, on by default here), and the observer is the noise-weighted Kalman design
(``observer_method="kalman"``, :data:`OBSERVER_METHOD`: the two-rate design, a slow thrust walk that a fast one replaces
after a jump and at large losses of effectiveness, which Fig. 4a needs caught at once). Scenario 3 is flown twice: on
the paper's 8-state model (``paper-3``: its sensor biases cannot be estimated, the observer takes the actuator channels)
and on the full 12-state model with a horizontal position fix and a magnetometer (``paper-3-full``,
:data:`FULL_SENSORS`, with their default noise and the noise-weighted observer design: every fault estimated). The psi
channel is flown by the trained policy when one is given (the paper: "for FTC implementation, the DRL is used to control
y_4"), by PID otherwise. Runs are independent and spread over worker processes; each is deterministic in its seed.

Figures
-------
``fig4a_loss_of_effectiveness.png``
    all four actuator channels lose effectiveness at the first fault onset (s_f = alpha s, alpha in
    {1, 0.75, 0.5, 0.25}), FTC on; plus the sweep that finds the largest loss the FTC loop survives.
``fig4b_pid_vs_drl.png``
    set-point steps on phi, theta and psi with sensor noise, PID vs the policy trained on psi only.
``fig4cd_fault_estimates.png``
    true vs estimated faults for the paper's three scenarios, every estimated channel.
``fig5_ftc_vs_no_ftc.png``
    outputs with and without FTC under the three scenarios.

Numbers (``numbers.csv`` and ``numbers.md``), mean +- std over the seeds: tracking RMSE before and after the
faults with and without FTC; fault-estimation error and convergence time per channel; PID vs DRL RMSE and
output noise per axis; the largest actuator loss the FTC loop survives. ``recordings/*.rrd``: one Rerun recording
per scenario (FTC on, first seed).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import multiprocessing
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim.agents.pid import AXES
from quadsim.assets import shipped_policy
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_AUX_NOISE_STD, DEFAULT_SENSOR_NOISE_STD
from quadsim.simulation.metrics import SETTLE, convergence_times, tracking_rmse

__all__ = ["ReproductionConfig", "default_policy", "reproduce"]

SCENARIOS = ("paper-1", "paper-2", "paper-3", "paper-3-full")
#: paper-3's sensor biases cannot be estimated on the paper's model (docs/tutorials/faults-observer-ftc.md): the
#: observer takes its actuator channels there; on the full model it takes every channel of the scenario.
OBSERVER_CHANNELS = {"paper-3": ("T", "tau_phi")}
#: What paper-3-full measures beyond the paper's four outputs: the position fix and a magnetometer.
FULL_SENSORS = ("z", "phi", "theta", "psi", "x", "y", "psi_mag")
ALPHAS = (1.0, 0.75, 0.5, 0.25)
SWEEP_ALPHAS = tuple(np.round(np.arange(0.9, 0.0, -0.1), 2))
SWEEP_AFTER = 20.0  # s flown after the onset in the sweep
#: Convergence of a noisy estimate: within 5 % of the fault, on a 0.5-s trailing mean of the error.
CONVERGENCE = {"tolerance": 0.05, "smooth": 0.5}
PSI_SETPOINT = 0.5  # rad
#: Sensor noise of every run (m, rad): the default levels on every output, z included (module docstring).
NOISE = DEFAULT_SENSOR_NOISE_STD
#: The PI observer's design in every run with one: weighted by the sensor noise. Pole placement, the paper model's
#: default, is too fast for it: 4.9 % off paper-3's 5 N thrust bias, the one-rate Kalman design 3.0 %
#: (docs/explanation/control.md "Altitude noise"); the closed loop's Kalman design is now the two-rate one, 1.3 % here
#: (REPRODUCTION.md).
OBSERVER_METHOD = "kalman"
STEP_AXES = ("phi", "theta", "psi")
STEP_SIZE = {"phi": 0.2, "theta": 0.2, "psi": 0.5}  # rad


def default_policy() -> Path | None:
    """The shipped yaw policy (:func:`quadsim.assets.shipped_policy`), or None if this install has none."""
    path = shipped_policy()
    return path if path.is_file() else None


@dataclass(frozen=True, kw_only=True)
class ReproductionConfig:
    """What to run. ``time_shift`` moves the paper's fault onsets (50-80 s) for short runs (tests).

    ``altitude_rate`` (on by default here, off in ``SimulationConfig``): the z PID's rate term from the altitude
    filter's climb rate instead of the differentiated height estimate (``SimulationConfig.altitude_rate``;
    docs/explanation/control.md, "Altitude noise"). The differentiated estimate puts the altitude noise into the thrust
    command, and with it into the true multiplicative thrust fault (alpha - 1) u + beta, which no observer can then
    follow to 5 % (REPRODUCTION.md, claim 1). ``altitude_rate=False`` flies the reproduction without it, the z PID as it
    is everywhere else (``reproduce(out, ReproductionConfig(policy=..., altitude_rate=False))``, or ``quadsim reproduce
    --no-altitude-rate``)."""

    seeds: int = 5
    duration: float = 100.0
    time_shift: float = 0.0
    step_duration: float = 20.0
    policy: str | None = None
    workers: int = 2
    sweep: bool = True
    altitude_rate: bool = True

    def __post_init__(self) -> None:
        if self.seeds < 1:
            raise ValueError(f"ReproductionConfig.seeds must be >= 1, got {self.seeds}")
        if not self.duration > 0 or not self.step_duration > 0:
            raise ValueError("ReproductionConfig.duration and step_duration must be > 0 s")
        if self.workers < 1:
            raise ValueError(f"ReproductionConfig.workers must be >= 1, got {self.workers}")


# ---------------------------------------------------------------------- one run (in a worker process)
def _controller(policy: str | None, axis: str, params, control_dt: float):
    if policy is None:
        return None
    from quadsim.agents.ddpg import PolicyController

    return PolicyController.from_path(policy, axis=axis, params=params, control_dt=control_dt)


def _preset(scenario: str) -> str:
    """The fault preset of a scenario (paper-3-full flies paper-3's faults)."""
    return scenario.removesuffix("-full")


def _loss_schedule(alpha: float, onset: float) -> FaultSchedule:
    specs = [FaultSpec(target=c, onset=onset, alpha=alpha) for c in ("T", "tau_phi", "tau_theta", "tau_psi")]
    return FaultSchedule(specs, name=f"loss-{alpha:g}")


def _run(job: dict) -> dict:
    """One flight; returns the series the figures need and the numbers."""
    kind, seed = job["kind"], job["seed"]
    noise = NOISE if job.get("noise", True) else (0.0, 0.0, 0.0, 0.0)
    base = SimulationConfig(
        duration=job["duration"], sensor_noise_std=noise, seed=seed, altitude_rate=job.get("altitude_rate", True)
    )
    reference_value = np.array([1.0, 0.0, 0.0, PSI_SETPOINT])
    controller_axis = "psi"
    if kind in ("scenario", "loss"):
        if kind == "scenario":
            schedule = preset(_preset(job["scenario"]), time_shift=job["time_shift"])
            channels = OBSERVER_CHANNELS.get(job["scenario"])
        else:
            schedule = _loss_schedule(job["alpha"], 50.0 + job["time_shift"])
            channels = None
        config = dataclasses.replace(
            base, faults=schedule, ftc=job["ftc"], observer_channels=channels, observer_method=OBSERVER_METHOD
        )
        if job.get("scenario") == "paper-3-full":
            config = dataclasses.replace(
                config, sensors=FULL_SENSORS, observer_model="full", aux_noise_std=DEFAULT_AUX_NOISE_STD
            )

        def reference(t):
            return reference_value

    else:  # set-point steps on one axis, no fault
        schedule = FaultSchedule(())
        config = dataclasses.replace(base, observer=False, ftc=False)
        controller_axis = job["axis"]
        i = AXES.index(job["axis"])
        step = np.zeros(4)
        step[i] = STEP_SIZE[job["axis"]]
        half = job["duration"] / 2

        def reference(t):
            return np.array([1.0, 0.0, 0.0, 0.0]) + (step if t < half else -step)

    policy = job.get("policy") if job.get("use_policy", True) else None
    controller = _controller(policy, controller_axis, config.params, config.control_dt)
    rollout = simulate(config, reference, controller=controller)
    onsets = schedule.onsets
    result = {
        "job": job,
        "t": rollout.t,
        "y_true": rollout.y_true[:, :4],
        "reference": rollout.reference,
        "f_true": rollout.f_true,
        "f_hat": rollout.f_hat,
        "channels": rollout.channels,
        "terminated": rollout.terminated,
        "flown_s": float(rollout.t[-1]),
        # "before": from the settled set-point (10 s in, or half-way to a shifted onset) to the first onset
        "rmse_before": tracking_rmse(rollout, min(10.0, onsets[0] / 2), onsets[0])
        if onsets
        else tracking_rmse(rollout, min(10.0, job["duration"] / 2)),
        "rmse_after": tracking_rmse(rollout, onsets[-1] + SETTLE) if onsets else np.full(4, np.nan),
    }
    if onsets and rollout.f_true.size:
        late = rollout.t >= onsets[-1] + SETTLE
        result["estimation_error"] = (
            np.mean(np.abs(rollout.f_hat[late] - rollout.f_true[late]), axis=0) if late.any() else None
        )
        result["convergence"] = {
            f"{c}@{o:g}": t for (c, o), t in convergence_times(rollout, schedule, **CONVERGENCE).items()
        }
    if kind == "steps":
        i = AXES.index(job["axis"])
        half = job["duration"] / 2
        steady = ((rollout.t > half - 4.0) & (rollout.t < half)) | (rollout.t > job["duration"] - 4.0)
        result["step_rmse"] = float(tracking_rmse(rollout)[i])
        result["step_noise"] = float(np.std((rollout.y_true[:, :4] - rollout.reference)[steady, i]))
    if job.get("record"):
        from quadsim.simulation.recording import fault_events, save_rrd

        onsets_, labels = fault_events(schedule)
        save_rrd(rollout, job["record"], params=config.params, onsets=onsets_, fault_labels=labels)
    return result


# ---------------------------------------------------------------------- the whole reproduction
def _jobs(cfg: ReproductionConfig, out: Path) -> list[dict]:
    common = {"duration": cfg.duration, "time_shift": cfg.time_shift, "policy": cfg.policy,
              "altitude_rate": cfg.altitude_rate}  # fmt: skip
    jobs = []
    for scenario in SCENARIOS:
        for ftc in (True, False):
            for seed in range(cfg.seeds):
                record = str(out / "recordings" / f"{scenario}.rrd") if ftc and seed == 0 else None
                jobs.append(common | {"kind": "scenario", "scenario": scenario, "ftc": ftc, "seed": seed,
                                      "record": record})  # fmt: skip
    for alpha in ALPHAS:
        for seed in range(cfg.seeds):
            jobs.append(common | {"kind": "loss", "alpha": alpha, "ftc": True, "seed": seed})
    if cfg.sweep:
        for alpha in SWEEP_ALPHAS:
            for ftc in (True, False):
                duration = min(cfg.duration, 50.0 + cfg.time_shift + SWEEP_AFTER)
                jobs.append(common | {"kind": "loss-sweep", "alpha": float(alpha), "ftc": ftc, "seed": 0,
                                      "duration": duration})  # fmt: skip
    for axis in STEP_AXES:
        for use_policy in (False, True) if cfg.policy else (False,):
            for seed in range(cfg.seeds):
                jobs.append(common | {"kind": "steps", "axis": axis, "use_policy": use_policy, "seed": seed,
                                      "duration": cfg.step_duration})  # fmt: skip
    for job in jobs:
        if job["kind"] == "loss-sweep":
            job["kind_label"], job["kind"] = "loss-sweep", "loss"
    return jobs


def _mean_std(values) -> str:
    values = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if values.size == 0:
        return "n/a"
    return f"{values.mean():.4g} ± {values.std():.2g}"


def reproduce(out: str | Path, config: ReproductionConfig | None = None, *, progress: bool = True) -> dict:
    """Run every experiment, write the figures, the numbers and the recordings into ``out``; return the numbers."""
    cfg = config or ReproductionConfig()
    if cfg.policy is None and config is None:
        shipped = default_policy()
        cfg = dataclasses.replace(cfg, policy=str(shipped) if shipped else None)
    out = Path(out)
    (out / "recordings").mkdir(parents=True, exist_ok=True)
    jobs = _jobs(cfg, out)
    start = time.perf_counter()
    if cfg.workers > 1:
        with multiprocessing.get_context("fork").Pool(cfg.workers) as pool:
            iterator = pool.imap(_run, jobs)
            results = list(_progress(iterator, len(jobs), progress))
    else:
        results = list(_progress(map(_run, jobs), len(jobs), progress))
    wall = time.perf_counter() - start
    rows = _numbers(results, cfg)
    _write_numbers(rows, out, cfg, wall)
    _figures(results, out, cfg)
    return {"rows": rows, "wall_time_s": wall, "runs": len(results), "policy": cfg.policy}


def _progress(iterator, total: int, enabled: bool):
    if not enabled:
        return iterator
    from tqdm import tqdm

    return tqdm(iterator, total=total, desc="reproducing", unit="run")


def _select(results, **match):
    return [r for r in results if all(r["job"].get(k) == v for k, v in match.items())]


def _numbers(results: list[dict], cfg: ReproductionConfig) -> list[dict]:
    rows = []
    for scenario in SCENARIOS:
        for ftc in (True, False):
            runs = _select(results, kind="scenario", scenario=scenario, ftc=ftc)
            crashed = sum(r["terminated"] is not None for r in runs)
            for i, axis in enumerate(AXES):
                rows.append({
                    "table": "tracking", "scenario": scenario, "ftc": ftc, "quantity": f"RMSE {axis}",
                    "before_faults": _mean_std([r["rmse_before"][i] for r in runs]),
                    "after_faults": _mean_std([r["rmse_after"][i] for r in runs]),
                    "terminated_runs": f"{crashed}/{len(runs)}",
                })  # fmt: skip
        runs = _select(results, kind="scenario", scenario=scenario, ftc=True)
        for j, channel in enumerate(runs[0]["channels"]):
            conv = [t for r in runs for k, t in r.get("convergence", {}).items() if k.startswith(f"{channel}@")]
            errors = [r["estimation_error"][j] for r in runs if r.get("estimation_error") is not None]
            rows.append({
                "table": "estimation", "scenario": scenario, "ftc": True, "quantity": f"fault {channel}",
                "mean_abs_error_after": _mean_std(errors), "convergence_time_s": _mean_std(conv),
                "not_converged": sum(not np.isfinite(t) for t in conv),
            })  # fmt: skip
    for alpha in ALPHAS:
        runs = _select(results, kind="loss", alpha=alpha, kind_label=None)
        rows.append({
            "table": "loss", "scenario": f"alpha={alpha:g}", "ftc": True, "quantity": "RMSE z, phi, theta, psi",
            "after_faults": ", ".join(_mean_std([r["rmse_after"][i] for r in runs]) for i in range(4)),
            "terminated_runs": f"{sum(r['terminated'] is not None for r in runs)}/{len(runs)}",
        })  # fmt: skip
    if cfg.sweep:
        for ftc in (True, False):
            sweep = sorted(_select(results, kind_label="loss-sweep", ftc=ftc), key=lambda r: -r["job"]["alpha"])
            survived = [r["job"]["alpha"] for r in sweep if r["terminated"] is None]
            smallest = min(survived) if survived else None
            rows.append({
                "table": "loss", "scenario": "sweep", "ftc": ftc,
                "quantity": "smallest alpha flown through (largest loss survived)",
                "after_faults": "none" if smallest is None else f"alpha = {smallest:g} (loss {1 - smallest:.0%})",
            })  # fmt: skip
    for axis in STEP_AXES:
        for use_policy in (False, True) if cfg.policy else (False,):
            runs = _select(results, kind="steps", axis=axis, use_policy=use_policy)
            rows.append({
                "table": "pid_vs_drl", "scenario": f"steps on {axis}", "ftc": False,
                "quantity": "DRL (trained on psi)" if use_policy else "PID",
                "rmse": _mean_std([r["step_rmse"] for r in runs]),
                "noise_std": _mean_std([r["step_noise"] for r in runs]),
                "terminated_runs": f"{sum(r['terminated'] is not None for r in runs)}/{len(runs)}",
            })  # fmt: skip
    return rows


def _write_numbers(rows: list[dict], out: Path, cfg: ReproductionConfig, wall: float) -> None:
    fields = sorted({k for row in rows for k in row})
    with (out / "numbers.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    lines = [
        "# Reproduction of the paper's experiments",
        "",
        f"{cfg.seeds} seeds, {cfg.duration:g}-s flights (fault onsets shifted by {cfg.time_shift:g} s), "
        f"policy: {cfg.policy or 'none (PID on psi)'}; wall time {wall:.1f} s. Mean ± std over the seeds."
        + (
            " z PID's rate term from the altitude filter's climb rate (altitude_rate)."
            if cfg.altitude_rate
            else " z PID's rate term from the differentiated height estimate (altitude_rate off)."
        ),
    ]
    titles = {
        "tracking": "Tracking RMSE (m, rad) before the faults and from 5 s after the last onset",
        "estimation": "Fault estimation (FTC on): mean |f_hat - f| from 5 s after the last onset; convergence time "
        "to 5 % of the fault (0.5-s mean of the error, sensor noise on)",
        "loss": "Loss of effectiveness on all four actuator channels (s_f = alpha s), FTC on",
        "pid_vs_drl": "PID vs DRL on set-point steps with sensor noise: RMSE and output noise (rad)",
    }
    for table, title in titles.items():
        part = [r for r in rows if r["table"] == table]
        if not part:
            continue
        keys = [k for k in part[0] if k != "table"]
        lines += ["", f"## {title}", "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        lines += ["| " + " | ".join(str(r.get(k, "")) for k in keys) + " |" for r in part]
    (out / "numbers.md").write_text("\n".join(lines) + "\n")
    (out / "meta.json").write_text(json.dumps(dataclasses.asdict(cfg) | {"wall_time_s": round(wall, 2)}, indent=2))


# ---------------------------------------------------------------------- figures
def _figures(results: list[dict], out: Path, cfg: ReproductionConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {"z": "m", "phi": "rad", "theta": "rad", "psi": "rad"}

    def mark_onsets(ax, onsets):
        for o in onsets:
            ax.axvline(o, color="k", ls=":", lw=0.8)

    # Fig. 4a
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True, constrained_layout=True)
    for alpha in ALPHAS:
        r = _select(results, kind="loss", alpha=alpha, seed=0, kind_label=None)[0]
        for ax, i in zip(axes, (0, 3), strict=True):
            ax.plot(
                r["t"], r["y_true"][:, i], label=f"alpha = {alpha:g}" + (" (terminated)" if r["terminated"] else "")
            )
    for ax, i in zip(axes, (0, 3), strict=True):
        ax.plot(r["t"], r["reference"][:, i], "k--", lw=0.8, label="set-point")
        mark_onsets(ax, [50.0 + cfg.time_shift])
        ax.set_ylabel(f"{AXES[i]} ({units[AXES[i]]})")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 4a: actuator loss of effectiveness on all channels at the dotted line, FTC on")
    fig.savefig(out / "fig4a_loss_of_effectiveness.png", dpi=100)
    plt.close(fig)

    # Fig. 4b
    fig, axes = plt.subplots(len(STEP_AXES), 1, figsize=(10, 8), sharex=True, constrained_layout=True)
    for ax, axis in zip(axes, STEP_AXES, strict=True):
        i = AXES.index(axis)
        for use_policy in (False, True) if cfg.policy else (False,):
            r = _select(results, kind="steps", axis=axis, use_policy=use_policy, seed=0)[0]
            ax.plot(r["t"], r["y_true"][:, i], lw=0.9, label="DRL (trained on psi)" if use_policy else "PID")
        ax.plot(r["t"], r["reference"][:, i], "k--", lw=0.8, label="set-point")
        ax.set_ylabel(f"{axis} (rad)")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 4b: PID vs DRL with sensor noise" + ("" if cfg.policy else " (no policy: PID only)"))
    fig.savefig(out / "fig4b_pid_vs_drl.png", dpi=100)
    plt.close(fig)

    # Fig. 4c-d
    fig, axes = plt.subplots(len(SCENARIOS), 1, figsize=(10, 11), constrained_layout=True)
    for ax, scenario in zip(axes, SCENARIOS, strict=True):
        r = _select(results, kind="scenario", scenario=scenario, ftc=True, seed=0)[0]
        for j, channel in enumerate(r["channels"]):
            (line,) = ax.plot(r["t"], r["f_true"][:, j], lw=1.2, label=f"{channel} true")
            ax.plot(r["t"], r["f_hat"][:, j], "--", color=line.get_color(), lw=1.0, label=f"{channel} estimate")
        mark_onsets(ax, preset(_preset(scenario), time_shift=cfg.time_shift).onsets)
        ax.set_title(scenario, fontsize=10)
        ax.set_ylabel("fault (N, N m or rad)")
        ax.legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 4c-d: true vs estimated faults (PI observer, FTC on)")
    fig.savefig(out / "fig4cd_fault_estimates.png", dpi=100)
    plt.close(fig)

    # Fig. 5
    fig, axes = plt.subplots(len(SCENARIOS), 4, figsize=(16, 11), sharex=True, constrained_layout=True)
    for row, scenario in enumerate(SCENARIOS):
        for ftc in (True, False):
            r = _select(results, kind="scenario", scenario=scenario, ftc=ftc, seed=0)[0]
            label = ("with FTC" if ftc else "without FTC") + (f" ({r['terminated']})" if r["terminated"] else "")
            for i in range(len(AXES)):
                axes[row, i].plot(r["t"], r["y_true"][:, i], lw=0.9, label=label)
        for i, axis in enumerate(AXES):
            axes[row, i].plot(r["t"], r["reference"][:, i], "k--", lw=0.7)
            mark_onsets(axes[row, i], preset(_preset(scenario), time_shift=cfg.time_shift).onsets)
            axes[row, i].set_ylabel(f"{axis} ({units[axis]})")
        axes[row, 0].set_title(scenario, fontsize=10, loc="left")
        axes[row, 0].legend(fontsize=7)
    for i in range(4):
        axes[-1, i].set_xlabel("time (s)")
    fig.suptitle("Fig. 5: with vs without FTC under the scenarios (dotted: fault onsets)")
    fig.savefig(out / "fig5_ftc_vs_no_ftc.png", dpi=100)
    plt.close(fig)
