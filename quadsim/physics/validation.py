"""Physics validation: MuJoCo against the reference integration of the paper's equations.

Each case starts from a random attitude (|phi|, |theta| <= 0.5 rad, any psi), body rates and velocity, and flies
piecewise-constant random rotor thrusts near hover (each rotor within +-5 % of m g / 4, a new draw every 50 ms)
for 3 s. The same commands drive :class:`~quadsim.physics.plant.QuadPlant` and
:func:`quadsim.physics.reference.simulate_reference`;
position and attitude (geodesic angle between the two attitudes) are compared every 10 ms.

``quadsim validate --out DIR`` runs it and writes ``validation.png``, ``summary.json`` and ``summary.md``; the
summary also holds the Newton-Euler vs Lagrange agreement (:func:`newton_euler_vs_lagrange`) and the hover drift.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant
from quadsim.physics.reference import euler_accel_lagrange, euler_accel_newton_euler, simulate_reference
from quadsim.physics.rotations import attitude_error, quat_from_euler

__all__ = [
    "CaseResult",
    "ValidationCase",
    "cheapest_step",
    "random_case",
    "reference_trajectory",
    "run_case",
    "run_validation",
    "sweep_physics_step",
    "sweep_table",
    "write_report",
]

#: Agreement required by the test suite (m and rad).
POSITION_TOLERANCE = 1e-3
ATTITUDE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class ValidationCase:
    """Initial state and piecewise-constant rotor thrusts of one comparison."""

    seed: int
    position: np.ndarray
    euler: np.ndarray
    velocity: np.ndarray
    body_rates: np.ndarray
    thrusts: np.ndarray  # (segments, 4) N
    segment_duration: float  # s


@dataclass(frozen=True)
class CaseResult:
    """Both trajectories of one case and their disagreement."""

    case: ValidationCase
    t: np.ndarray
    mujoco_position: np.ndarray
    mujoco_quat: np.ndarray
    reference_state: np.ndarray
    position_error: np.ndarray  # (n,) m
    attitude_error: np.ndarray  # (n,) rad

    @property
    def max_position_error(self) -> float:
        return float(self.position_error.max())

    @property
    def max_attitude_error(self) -> float:
        return float(self.attitude_error.max())


def random_case(
    seed: int,
    params: QuadParams,
    *,
    duration: float = 3.0,
    segment_duration: float = 0.05,
    amplitude: float = 0.05,
    max_tilt: float = 0.5,
    max_rate: float = 1.0,
    max_speed: float = 1.0,
) -> ValidationCase:
    """A random case drawn from ``numpy.random.default_rng(seed)`` (ranges in rad, rad/s, m/s)."""
    rng = np.random.default_rng(seed)
    segments = round(duration / segment_duration)
    hover = params.hover_thrust / 4
    return ValidationCase(
        seed=seed,
        position=np.array([0.0, 0.0, 10.0]),
        euler=np.array([*rng.uniform(-max_tilt, max_tilt, 2), rng.uniform(-np.pi, np.pi)]),
        velocity=rng.uniform(-max_speed, max_speed, 3),
        body_rates=rng.uniform(-max_rate, max_rate, 3),
        thrusts=hover * (1.0 + amplitude * rng.uniform(-1.0, 1.0, (segments, 4))),
        segment_duration=segment_duration,
    )


def run_case(
    case: ValidationCase,
    params: QuadParams,
    *,
    physics_dt: float = 0.001,
    sample_dt: float = 0.01,
    reference: tuple[np.ndarray, np.ndarray] | None = None,
    **model_kwargs,
) -> CaseResult:
    """Fly one case in MuJoCo and in the reference model and compare them every ``sample_dt`` seconds.

    ``reference`` is the (t, x) of :func:`quadsim.physics.reference.simulate_reference` for this case when already
    computed (the expensive part; :func:`sweep_physics_step` reuses it across steps and integrators).
    """
    samples = round(case.segment_duration / sample_dt)
    steps = round(sample_dt / physics_dt)
    if not np.isclose(samples * steps * physics_dt, case.segment_duration):
        raise ValueError("segment_duration must be a multiple of sample_dt, itself a multiple of physics_dt")
    plant = QuadPlant(params, physics_dt=physics_dt, **model_kwargs)
    plant.set_state(position=case.position, euler=case.euler, velocity=case.velocity, body_rates=case.body_rates)
    positions, quats = [plant.position], [plant.quat]
    for thrusts in case.thrusts:
        plant.apply_thrusts(thrusts)
        for _ in range(samples):
            plant.step(steps)
            positions.append(plant.position)
            quats.append(plant.quat)
    t, x = reference or reference_trajectory(case, params, sample_dt=sample_dt)
    positions, quats = np.array(positions), np.array(quats)
    return CaseResult(
        case=case,
        t=t,
        mujoco_position=positions,
        mujoco_quat=quats,
        reference_state=x,
        position_error=np.linalg.norm(positions - x[:, :3], axis=1),
        attitude_error=attitude_error(quats, quat_from_euler(x[:, 6:9])),
    )


def reference_trajectory(
    case: ValidationCase, params: QuadParams, *, sample_dt: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) of the reference integration of ``case``, sampled every ``sample_dt`` seconds."""
    x0 = np.concatenate([case.position, case.velocity, case.euler, case.body_rates])
    samples = round(case.segment_duration / sample_dt)
    return simulate_reference(x0, case.thrusts, case.segment_duration, params, samples_per_segment=samples)


#: The settings :func:`sweep_physics_step` compares: (integrator, physics step in s).
SWEEP_SETTINGS = (
    ("RK4", 0.001), ("RK4", 0.002), ("RK4", 0.005), ("RK4", 0.01),
    ("Euler", 0.001), ("Euler", 0.005), ("implicitfast", 0.001), ("implicitfast", 0.005),
)  # fmt: skip
#: The accuracy the default physics step must keep over the validation cases (m and rad over 3 s).
STEP_TOLERANCE = 1e-5


def sweep_physics_step(
    cases: int = 20,
    *,
    seed: int = 0,
    params: QuadParams | None = None,
    settings: tuple[tuple[str, float], ...] = SWEEP_SETTINGS,
    cost_duration: float = 20.0,
    progress: bool = False,
) -> list[dict]:
    """Error against the reference equations and cost of each (integrator, physics step) setting.

    Every setting flies the same ``cases`` validation cases (:func:`random_case`; the reference is integrated
    once per case). Cost: wall time of :class:`~quadsim.physics.plant.QuadPlant` stepping ``cost_duration`` simulated
    seconds at hover (one ``step(nstep)`` call per 10-ms period, the loop's pattern), as microseconds per
    simulated second and as a ratio to RK4 at 1 ms measured in the same run. A setting ``meets`` the
    :data:`STEP_TOLERANCE` when both worst errors stay within it.
    """
    import time

    params = params or QuadParams.preset("paper")
    drawn = [random_case(s, params) for s in range(seed, seed + cases)]
    references = [reference_trajectory(c, params) for c in drawn]
    rows = []
    iterator = settings
    if progress:
        from tqdm import tqdm

        iterator = tqdm(settings, desc="settings", unit="setting")
    for integrator, dt in iterator:
        results = [
            run_case(c, params, physics_dt=dt, reference=ref, integrator=integrator)
            for c, ref in zip(drawn, references, strict=True)
        ]
        plant = QuadPlant(params, physics_dt=dt, integrator=integrator)
        per_period = round(0.01 / dt)
        periods = round(cost_duration / 0.01)
        best = np.inf
        for _ in range(3):
            plant.reset()
            start = time.perf_counter()
            for _ in range(periods):
                plant.step(per_period)
            best = min(best, time.perf_counter() - start)
        pos = max(r.max_position_error for r in results)
        att = max(r.max_attitude_error for r in results)
        rows.append({
            "integrator": integrator, "physics_dt_s": dt, "max_position_error_m": pos,
            "max_attitude_error_rad": att, "us_per_simulated_s": best / cost_duration * 1e6,
            "meets_tolerance": bool(pos <= STEP_TOLERANCE and att <= STEP_TOLERANCE),
        })  # fmt: skip
    base = next(
        (r["us_per_simulated_s"] for r in rows if r["integrator"] == "RK4" and r["physics_dt_s"] == 0.001), None
    )
    for r in rows:
        r["cost_vs_rk4_1ms"] = r["us_per_simulated_s"] / base if base else None
    return rows


def cheapest_step(rows: list[dict]) -> dict | None:
    """The setting of :func:`sweep_physics_step` with the lowest cost among those that meet the tolerance."""
    ok = [r for r in rows if r["meets_tolerance"]]
    return min(ok, key=lambda r: r["us_per_simulated_s"]) if ok else None


def sweep_table(rows: list[dict]) -> str:
    """The sweep as a Markdown table (the one in docs/explanation/model.md)."""
    lines = [
        "| integrator | physics step | worst position error | worst attitude error | cost per simulated s | "
        "cost vs RK4 1 ms | within 1e-5 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['integrator']} | {r['physics_dt_s'] * 1e3:g} ms | {r['max_position_error_m']:.1e} m | "
            f"{r['max_attitude_error_rad']:.1e} rad | {r['us_per_simulated_s']:.0f} us | "
            f"{r['cost_vs_rk4_1ms']:.2f} | {'yes' if r['meets_tolerance'] else 'no'} |"
        )
    return "\n".join(lines)


def run_validation(
    cases: int = 20, *, seed: int = 0, params: QuadParams | None = None, progress: bool = False, **kwargs
) -> list[CaseResult]:
    """Run ``cases`` random cases with seeds ``seed .. seed + cases - 1``."""
    params = params or QuadParams.preset("paper")
    seeds = range(seed, seed + cases)
    if progress:
        from tqdm import tqdm

        seeds = tqdm(seeds, desc="validation cases", unit="case")
    return [run_case(random_case(s, params), params, **kwargs) for s in seeds]


def newton_euler_vs_lagrange(states: int = 200, *, seed: int = 0, params: QuadParams | None = None) -> float:
    """Largest |eta_ddot| difference (rad/s^2) between eq (15) and eqs (19)-(22) over random states.

    States: |phi|, |theta| <= 1.2 rad, any psi, Euler rates within +-4 rad/s, torques within +-0.2 N m,
    Omega_Gamma within +-300 rad/s.
    """
    params = params or QuadParams.preset("paper")
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(states):
        eta = np.array([*rng.uniform(-1.2, 1.2, 2), rng.uniform(-np.pi, np.pi)])
        eta_dot, tau, omega_gamma = rng.uniform(-4, 4, 3), rng.uniform(-0.2, 0.2, 3), rng.uniform(-300, 300)
        ne = euler_accel_newton_euler(eta, eta_dot, tau, omega_gamma, params)
        la = euler_accel_lagrange(eta, eta_dot, tau, omega_gamma, params)
        worst = max(worst, float(np.max(np.abs(ne - la))))
    return worst


def hover_drift(duration: float = 10.0, *, params: QuadParams | None = None) -> float:
    """Largest position change (m) of the ``hover`` keyframe over ``duration`` seconds in MuJoCo."""
    plant = QuadPlant(params)
    start = plant.position
    plant.step(round(duration / plant.physics_dt))
    return float(np.max(np.abs(plant.position - start)))


def summarize(results: list[CaseResult], *, params: QuadParams | None = None) -> dict:
    """Worst-case agreement over all cases, with the tolerances the tests require."""
    pos = max(r.max_position_error for r in results)
    att = max(r.max_attitude_error for r in results)
    return {
        "cases": len(results),
        "duration_s": float(results[0].t[-1]),
        "max_position_error_m": pos,
        "max_attitude_error_rad": att,
        "position_tolerance_m": POSITION_TOLERANCE,
        "attitude_tolerance_rad": ATTITUDE_TOLERANCE,
        "newton_euler_vs_lagrange_rad_s2": newton_euler_vs_lagrange(params=params),
        "hover_drift_10s_m": hover_drift(params=params),
        "passed": bool(pos <= POSITION_TOLERANCE and att <= ATTITUDE_TOLERANCE),
        "per_case": [
            {
                "seed": r.case.seed,
                "max_position_error_m": r.max_position_error,
                "max_attitude_error_rad": r.max_attitude_error,
            }
            for r in results
        ],
    }


def write_report(
    results: list[CaseResult], out_dir: str | Path, *, params: QuadParams | None = None, meta: dict | None = None
) -> dict:
    """Write ``validation.png``, ``summary.json`` and ``summary.md`` into ``out_dir``; return the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results, params=params) | {"meta": meta or {}}

    first = results[0]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    labels = ("x", "y", "z")
    for i, label in enumerate(labels):
        axes[0, 0].plot(first.t, first.mujoco_position[:, i], label=f"{label} MuJoCo")
        axes[0, 0].plot(first.t, first.reference_state[:, i], "--", label=f"{label} reference")
    axes[0, 0].set(title=f"Case seed {first.case.seed}: position", xlabel="time (s)", ylabel="position (m)")
    axes[0, 0].legend(fontsize=7, ncol=2)
    from quadsim.physics.rotations import euler_from_quat

    eta_mj = np.unwrap(euler_from_quat(first.mujoco_quat), axis=0)
    for i, label in enumerate(("phi", "theta", "psi")):
        axes[0, 1].plot(first.t, eta_mj[:, i], label=f"{label} MuJoCo")
        axes[0, 1].plot(first.t, first.reference_state[:, 6 + i], "--", label=f"{label} reference")
    axes[0, 1].set(title=f"Case seed {first.case.seed}: attitude", xlabel="time (s)", ylabel="angle (rad)")
    axes[0, 1].legend(fontsize=7, ncol=2)
    floor = 1e-16
    for r in results:
        axes[1, 0].semilogy(r.t, np.maximum(r.position_error, floor), lw=0.8)
        axes[1, 1].semilogy(r.t, np.maximum(r.attitude_error, floor), lw=0.8)
    axes[1, 0].axhline(POSITION_TOLERANCE, color="k", ls=":", label="tolerance")
    axes[1, 1].axhline(ATTITUDE_TOLERANCE, color="k", ls=":", label="tolerance")
    axes[1, 0].set(title=f"|position error|, {len(results)} cases", xlabel="time (s)", ylabel="error (m)")
    axes[1, 1].set(title=f"attitude error, {len(results)} cases", xlabel="time (s)", ylabel="error (rad)")
    axes[1, 0].legend()
    axes[1, 1].legend()
    fig.suptitle("MuJoCo model vs the paper's Newton-Euler equations (solve_ivp, DOP853, rtol 1e-11)")
    fig.savefig(out / "validation.png", dpi=110)
    plt.close(fig)

    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    lines = [
        "# Physics validation: MuJoCo vs reference",
        "",
        f"{summary['cases']} random cases of {summary['duration_s']:.1f} s, compared every 10 ms.",
        "",
        "| quantity | worst case | tolerance |",
        "|---|---|---|",
        f"| position error (m) | {summary['max_position_error_m']:.3e} | {POSITION_TOLERANCE:g} |",
        f"| attitude error (rad) | {summary['max_attitude_error_rad']:.3e} | {ATTITUDE_TOLERANCE:g} |",
        f"| Newton-Euler vs Lagrange, 200 random states (rad/s^2) | "
        f"{summary['newton_euler_vs_lagrange_rad_s2']:.3e} | 1e-09 |",
        f"| hover keyframe drift over 10 s (m) | {summary['hover_drift_10s_m']:.3e} | 1e-06 |",
        "",
        f"Result: {'PASS' if summary['passed'] else 'FAIL'}",
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines))
    return summary


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "__dataclass_fields__"):
        return asdict(value)
    raise TypeError(f"not JSON serialisable: {type(value)}")
