"""Fault isolation (:mod:`quadsim.simulation.isolation`): which channel or rotor a flight's estimate blames, when,
and whether that is right; on hand-made estimates whose answer is known, on campaign rows of the plus quad with
pid+ftc (every rotor, actuator channels, a sensor fault the observer cannot estimate, healthy flights in turbulence
and noise), on the full model's observer for sensor faults, and in the report's isolation table."""

from __future__ import annotations

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest

from quadsim.campaigns import parse_campaign
from quadsim.campaigns.chunks import run_chunk
from quadsim.campaigns.report import ISOLATION_TABLE_COLUMNS, isolation_table
from quadsim.campaigns.results import row_schema
from quadsim.campaigns.scoring import ISOLATION_COLUMNS, METRIC_COLUMNS, error_row
from quadsim.campaigns.spec import DEFAULT_DETECTION
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.airframe import Airframe
from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate_batch
from quadsim.simulation.isolation import ISOLATION_HOLD, candidates, isolate
from quadsim.simulation.loop import constant_reference

CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
B = Mixer(QuadParams.preset("paper")).matrix
DT = 0.01
K = 300
T = np.arange(K) * DT
ONSET = 1.0
HOLD_PERIODS = round(ISOLATION_HOLD / DT)


def flight(f_hat: np.ndarray, channels=CHANNELS, thrusts: np.ndarray | None = None) -> SimpleNamespace:
    return SimpleNamespace(
        t=T, f_hat=f_hat, channels=channels, thrusts=np.zeros((0, 4)) if thrusts is None else thrusts
    )


def step(direction: np.ndarray, size: float, onset: float = ONSET) -> np.ndarray:
    """f_hat = size * direction from ``onset``, 0 before."""
    return np.where((T >= onset - 1e-9)[:, None], size * np.asarray(direction, dtype=float), 0.0)


def run(f_hat: np.ndarray, target: str, onset: float = ONSET, **kw):
    kw = {"thresholds": DEFAULT_DETECTION, "window": 0.2, "effectiveness": B} | kw
    return isolate(flight(f_hat, **{k: kw.pop(k) for k in ("channels", "thrusts") if k in kw}), onset=onset,
                   target=target, **kw)  # fmt: skip


# ---------------------------------------------------------------------- hand-made estimates
@pytest.mark.parametrize("rotor", [0, 1, 2, 3])
def test_a_rotor_direction_is_isolated_to_that_rotor_once_held(rotor: int) -> None:
    """An estimate along rotor i's column of B, 5 N of its thrust lost (far above the thresholds from the first
    period), from the onset: the blame is rotor i from the onset, held for the 30 periods of ISOLATION_HOLD: isolated at
    onset + 0.29 s; before the onset nothing."""
    found = run(step(B[:, rotor], -5.0), f"rotor{rotor + 1}")
    assert found.target == f"rotor{rotor + 1}" and found.correct is True
    assert found.delay == pytest.approx((HOLD_PERIODS - 1) * DT) and found.time == pytest.approx(ONSET + found.delay)
    assert not found.false_isolation


@pytest.mark.parametrize("channel", CHANNELS)
def test_a_channel_direction_is_isolated_to_its_channel_not_to_a_rotor(channel: str) -> None:
    """A bias on one actuator channel (10 thresholds) is that channel's, though every rotor's column has a component
    on it."""
    found = run(step(np.eye(4)[CHANNELS.index(channel)], 10 * DEFAULT_DETECTION[channel]), channel)
    assert (found.target, found.correct) == (channel, True)


def test_a_wrong_blame_is_counted_as_incorrect() -> None:
    """A tau_phi fault whose estimate shows on tau_theta: isolated, to tau_theta, incorrect; the same estimate on a
    healthy flight is a false isolation (correct is None: there is nothing to be right about)."""
    f_hat = step([0, 0, 1.0, 0], 1.0)
    found = run(f_hat, "tau_phi")
    assert found.target == "tau_theta" and found.correct is False and math.isfinite(found.delay)
    healthy = run(f_hat, "", onset=0.0)
    assert healthy.correct is None and healthy.false_isolation and healthy.false_target == "tau_theta"
    assert healthy.false_time == pytest.approx(ONSET + (HOLD_PERIODS - 1) * DT)


def test_below_the_thresholds_nothing_is_isolated() -> None:
    """An estimate on every channel at 0.9 of its threshold, and seeded noise whose trailing mean of |f_hat| stays
    below: no alarm, so no isolation, on a faulty flight (incorrect, NaN delay) and a healthy one."""
    scale = np.array([DEFAULT_DETECTION[c] for c in CHANNELS])
    f_hat = np.tile(0.9 * scale, (K, 1))
    noise = np.random.default_rng(0).normal(0, 0.3, (K, 4)) * scale
    for f in (f_hat, noise):
        found = run(f, "T")
        assert found.target == "" and found.correct is False and math.isnan(found.delay)
        assert not run(f, "", onset=0.0).false_isolation


def test_a_blame_shorter_than_the_hold_is_no_isolation_and_an_interruption_restarts_it() -> None:
    """rotor3's estimate for 0.05 s (its alarm and blame last 0.24 s with the trailing window: shorter than the
    0.3-s hold), nothing to 1.5 s, then from 1.5 s: isolated at 1.5 s + 0.29 s, not in the first stretch."""
    f_hat = step(B[:, 2], -5.0) - step(B[:, 2], -5.0, onset=1.05) + step(B[:, 2], -5.0, onset=1.5)
    found = run(f_hat, "rotor3")
    assert found.target == "rotor3" and found.time == pytest.approx(1.5 + (HOLD_PERIODS - 1) * DT)


def test_a_blame_before_the_onset_is_a_false_isolation_and_does_not_count_after_it() -> None:
    """tau_psi blamed over [0.2, 0.6) s, then a T fault from 1 s: a false isolation before the onset (tau_psi at
    0.49 s), and the isolation after it is T's, its hold counted from the onset."""
    f_hat = step([0, 0, 0, 5.0], 1.0, onset=0.2) * (T < 0.6 - 1e-9)[:, None] + step([-30.0, 0, 0, 0], 1.0)
    found = run(f_hat, "T")
    assert (found.false_target, found.target, found.correct) == ("tau_psi", "T", True)
    assert found.false_time == pytest.approx(0.2 + (HOLD_PERIODS - 1) * DT)
    assert found.delay == pytest.approx((HOLD_PERIODS - 1) * DT)


def test_zero_mean_noise_on_a_channel_is_isolated_to_it() -> None:
    """Noise on tau_theta (seeded, 5 thresholds RMS) from the onset: its mean is near 0, its energy is tau_theta's."""
    noise = np.random.default_rng(1).normal(0, 5 * DEFAULT_DETECTION["tau_theta"], K)
    f_hat = np.zeros((K, 4))
    f_hat[T >= ONSET - 1e-9, 2] = noise[T >= ONSET - 1e-9]
    assert run(f_hat, "tau_theta").target == "tau_theta"


def test_the_rotor_loss_is_estimated_from_the_thrusts() -> None:
    """Rotor 2 loses 40 % of a 2 N request: it gives 1.2 N, the estimate is the 0.8 N lost along its column."""
    thrusts = np.full((K, 4), 1.2)
    found = run(step(B[:, 1], -0.8), "rotor2", thrusts=thrusts)
    assert found.magnitude == pytest.approx(0.4)
    assert math.isnan(run(step(B[:, 1], -0.8), "rotor2").magnitude)  # no thrusts recorded


def test_candidates_are_the_estimated_channels_and_the_rotors_they_tell_apart() -> None:
    """Four actuator channels: the channels and the four rotors. T alone: every rotor's column is T's line, so the
    rotors are no candidates. A hexacopter's six rotors are six candidates."""
    names, units = candidates(CHANNELS, DEFAULT_DETECTION, B)
    assert names == (*CHANNELS, "rotor1", "rotor2", "rotor3", "rotor4")
    np.testing.assert_allclose(np.linalg.norm(units, axis=1), 1.0)
    assert candidates(("T",), DEFAULT_DETECTION, B)[0] == ("T",)
    assert candidates(("T", "z"), DEFAULT_DETECTION, B)[0] == ("T", "z")
    hexa = Airframe.preset("firefly").effectiveness()
    assert candidates(CHANNELS, DEFAULT_DETECTION, hexa)[0][4:] == tuple(f"rotor{i}" for i in range(1, 7))


def test_bad_input_names_its_field() -> None:
    with pytest.raises(ValueError, match=r"thresholds: no threshold for channels \['x'\]"):
        candidates(("T", "x"), DEFAULT_DETECTION)
    with pytest.raises(ValueError, match="thresholds: must be finite numbers > 0"):
        candidates(("T",), {"T": 0.0})
    with pytest.raises(ValueError, match="effectiveness: must be a finite 4 x R matrix"):
        candidates(CHANNELS, DEFAULT_DETECTION, np.ones((3, 4)))
    with pytest.raises(ValueError, match="hold: must be a time >= 0 s"):
        run(np.zeros((K, 4)), "T", hold=-1.0)
    with pytest.raises(ValueError, match="onset: must be a time >= 0 s"):
        run(np.zeros((K, 4)), "T", onset=math.nan)
    with pytest.raises(ValueError, match=r"f_hat: must be \(K, 4\)"):
        run(np.zeros((K, 3)), "T")


# ---------------------------------------------------------------------- campaign rows: the plus quad with pid+ftc
CAMPAIGN = """
name = "isolation"
controllers = ["pid+ftc"]

[flight]
duration = 5.0
reference = { z = 1.0, psi = 0.5 }

[axes]
seed = [0, 1, 2]
"wind.turbulence" = 3.0
"noise.attitude" = 1.0

[[faults]]
name = "healthy"
kind = "none"

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = ["rotor1", "rotor2", "rotor3", "rotor4"]
magnitude = 0.5
onset = 2.0

[[faults]]
name = "actuator-bias"
kind = "bias_gain"
target = "T"
magnitude = -2.0
onset = 2.0

[[faults]]
name = "actuator-bias-torque"
kind = "bias_gain"
target = ["tau_phi", "tau_theta"]
magnitude = 0.15
onset = 2.0

[[faults]]
name = "sensor-stuck"
kind = "stuck"
target = "phi"
onset = 2.0
"""


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    return run_chunk(spec, spec.runs)


def of(rows: list[dict], family: str, target: str = "") -> list[dict]:
    return [r for r in rows if r["fault_family"] == family and r["fault_target"] == target]


@pytest.mark.parametrize("rotor", ["rotor1", "rotor2", "rotor3", "rotor4"])
def test_a_rotor_loss_is_isolated_to_its_rotor(rows, rotor: str) -> None:
    """Half of one rotor's thrust lost at 2 s, in turbulence and sensor noise, three seeds: isolated to that rotor,
    within 0.3 s of hold + 0.3 s; before the onset nothing is isolated."""
    for row in of(rows, "rotor-loss", rotor):
        assert (row["isolated_target"], row["isolation_correct"]) == (rotor, True), row["seed"]
        assert ISOLATION_HOLD <= row["isolation_delay_s"] + DT <= ISOLATION_HOLD + 0.3
        assert row["false_isolation"] is False


@pytest.mark.parametrize(("family", "channel"), [("actuator-bias", "T"), ("actuator-bias-torque", "tau_phi"),
                                                ("actuator-bias-torque", "tau_theta")])  # fmt: skip
def test_an_actuator_channel_fault_is_isolated_to_its_channel(rows, family: str, channel: str) -> None:
    """A thrust bias of -2 N, a torque bias of 0.15 N m: isolated to its channel, not to a rotor."""
    rows = of(rows, family, channel)
    assert len(rows) == 3
    for row in rows:
        assert (row["isolated_target"], row["isolation_correct"]) == (channel, True), row["seed"]


def test_healthy_flights_are_not_isolated(rows) -> None:
    """Turbulence and sensor noise, three seeds, the start's heading step included: no isolation."""
    healthy = of(rows, "healthy")
    assert len(healthy) == 3
    for row in healthy:
        assert row["isolated_target"] == "" and row["false_isolation"] is False
        assert row["isolation_correct"] is None and math.isnan(row["isolation_delay_s"])


def test_a_sensor_fault_the_observer_does_not_estimate_is_not_isolated_to_it(rows) -> None:
    """phi's sensor stuck, with the actuator channels estimated: whatever is blamed is not phi: incorrect."""
    for row in of(rows, "sensor-stuck", "phi"):
        assert row["isolation_correct"] is False and row["isolated_target"] != "phi"


def test_the_isolation_columns_follow_the_metrics_and_fit_the_schema(rows) -> None:
    """Every row has the isolation columns; a run that raised has "", nulls and NaN there; they fit the result
    table's schema (a string, two nullable bools, a float)."""
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    error = error_row(spec.runs[0], RuntimeError("boom"))
    for row in [*rows, error]:
        assert set(METRIC_COLUMNS) | set(ISOLATION_COLUMNS) <= set(row)
    assert (error["isolated_target"], error["isolation_correct"], error["false_isolation"]) == ("", None, None)
    columns = list(ISOLATION_COLUMNS)
    table = pa.Table.from_pylist([{c: r[c] for c in columns} for r in [*rows, error]], schema=row_schema(columns))
    assert table.schema.field("isolation_correct").type == pa.bool_()


def test_without_an_observer_nothing_is_isolated() -> None:
    spec = parse_campaign(tomllib.loads(CAMPAIGN.replace('["pid+ftc"]', '["pid"]').replace("[0, 1, 2]", "[0]")))
    runs = [r for r in spec.runs if r.family == "rotor-loss"][:1]
    (row,) = run_chunk(spec, runs)
    assert (row["isolated_target"], row["isolation_correct"], row["false_isolation"]) == ("", None, None)


# ---------------------------------------------------------------------- sensor faults on the full model's observer
FULL_SENSORS = ("z", "phi", "theta", "psi", "x", "y", "z_baro")
FULL_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi", "z", "phi", "theta")


@pytest.fixture(scope="module")
def sensor_flights():
    """A z bias (0.3 m) and a phi bias (0.05 rad) at 2 s, and a healthy flight: on the full model's observer (the
    position fix and a barometer; the actuator channels, z, phi and theta estimated) with pid+ftc, and the phi
    bias on the paper's observer of the actuator channels, which cannot estimate it (a bias on an angle is a real
    attitude offset to the 8-state model)."""
    cases = {"z": FaultSpec(kind="bias_gain", target="z", beta=0.3, onset=2.0),
             "phi": FaultSpec(kind="bias_gain", target="phi", beta=0.05, onset=2.0), "": None}  # fmt: skip
    configs = [
        SimulationConfig(
            duration=5.0, faults=FaultSchedule([fault] if fault else []), sensors=FULL_SENSORS, observer_model="full",
            observer_channels=FULL_CHANNELS,
        )
        for fault in cases.values()
    ]  # fmt: skip
    configs.append(SimulationConfig(duration=5.0, faults=FaultSchedule([cases["phi"]]), observer_channels=CHANNELS))
    rollouts = simulate_batch(configs, constant_reference(z=1.0, psi=0.5))
    return dict(zip(["z", "phi", "", "paper-phi"], rollouts, strict=True))


@pytest.mark.parametrize("channel", ["z", "phi"])
def test_a_sensor_fault_is_isolated_to_its_channel_on_the_full_model(sensor_flights, channel: str) -> None:
    rollout = sensor_flights[channel]
    assert rollout.channels == FULL_CHANNELS and rollout.terminated is None
    found = isolate(rollout, onset=2.0, target=channel, thresholds=DEFAULT_DETECTION, window=0.2, effectiveness=B)
    assert (found.target, found.correct) == (channel, True)
    assert ISOLATION_HOLD <= found.delay + DT <= ISOLATION_HOLD + 0.3
    assert not found.false_isolation


def test_the_full_models_healthy_flight_is_not_isolated_and_the_paper_observer_misses_phi(sensor_flights) -> None:
    healthy = isolate(sensor_flights[""], onset=0.0, target="", thresholds=DEFAULT_DETECTION, window=0.2,
                      effectiveness=B)  # fmt: skip
    assert healthy.target == "" and not healthy.false_isolation
    paper = isolate(sensor_flights["paper-phi"], onset=2.0, target="phi", thresholds=DEFAULT_DETECTION, window=0.2,
                    effectiveness=B)  # fmt: skip
    assert paper.correct is False and paper.target != "phi"


# ---------------------------------------------------------------------- the report's isolation table
def test_the_isolation_table_counts_correct_wrong_and_false_isolations() -> None:
    """pid+ftc: two rotor-loss runs, one isolated right (0.4 s), one wrongly; two healthy flights, one with a false
    isolation; one faulty run isolated before its onset. pid (no observer) has no row."""
    rows = [
        {"controller": "pid+ftc", "observer": True, "fault_family": "rotor-loss", "fault_kind": "loss_of_effectiveness",
         "isolated_target": "rotor1", "isolation_correct": True, "isolation_delay_s": 0.4, "false_isolation": True},
        {"controller": "pid+ftc", "observer": True, "fault_family": "rotor-loss", "fault_kind": "loss_of_effectiveness",
         "isolated_target": "T", "isolation_correct": False, "isolation_delay_s": 0.9, "false_isolation": False},
        {"controller": "pid+ftc", "observer": True, "fault_family": "healthy", "fault_kind": "none",
         "isolated_target": "", "isolation_correct": None, "isolation_delay_s": math.nan, "false_isolation": False},
        {"controller": "pid+ftc", "observer": True, "fault_family": "healthy", "fault_kind": "none",
         "isolated_target": "tau_psi", "isolation_correct": None, "isolation_delay_s": 3.0, "false_isolation": True},
        {"controller": "pid", "observer": False, "fault_family": "rotor-loss", "fault_kind": "loss_of_effectiveness",
         "isolated_target": "", "isolation_correct": None, "isolation_delay_s": math.nan, "false_isolation": None},
    ]  # fmt: skip
    table = isolation_table(pa.Table.from_pylist(rows))
    assert [(r["fault_family"], r["controller"]) for r in table] == [
        ("rotor-loss", "pid+ftc"),
        ("healthy", "pid+ftc"),
        ("all", "pid+ftc"),
    ]
    loss, healthy, every = table
    assert set(ISOLATION_TABLE_COLUMNS) <= set(loss)
    assert (loss["runs"], loss["isolation_rate"], loss["wrong_isolation_rate"]) == (2, 0.5, 0.5)
    assert loss["median_isolation_delay_s"] == 0.4 and loss["false_before_onset_rate"] == 0.5
    assert math.isnan(loss["false_isolation_rate"])
    assert math.isnan(healthy["isolation_rate"]) and healthy["false_isolation_rate"] == 0.5
    assert every["runs"] == 4 and every["isolation_rate"] == 0.5 and every["false_isolation_rate"] == 0.5
    assert isolation_table(pa.Table.from_pylist([{k: v for k, v in rows[0].items() if "isol" not in k}])) == []


def test_a_campaign_folder_has_the_isolation_columns_and_its_report_the_isolation_table(tmp_path) -> None:
    """Through ``run_campaign`` and ``write_report``: the result table holds the isolation columns (a string, two
    nullable bools, a float), ``report.md`` the isolation section and ``isolation.json`` its rows, a rotor loss of
    50 % isolated on its four rotors, the healthy flight not."""
    import json

    from quadsim.campaigns import load_results, run_campaign
    from quadsim.campaigns.report import write_report

    data = tomllib.loads(CAMPAIGN)
    data["axes"]["seed"] = [0]
    data["flight"]["duration"] = 4.0
    out = tmp_path / "c"
    run_campaign(parse_campaign(data), out, workers=1, progress=False)
    table = load_results(out)
    types = {c: str(table.schema.field(c).type) for c in ISOLATION_COLUMNS}
    assert types == {"isolated_target": "string", "isolation_correct": "bool", "isolation_delay_s": "double",
                     "false_isolation": "bool"}  # fmt: skip
    text = write_report(out).read_text()
    assert "## Fault isolation" in text and "false_isolation_rate" in text
    rows = {r["fault_family"]: r for r in json.loads((out / "isolation.json").read_text())}
    assert rows["rotor-loss"]["isolation_rate"] == 1.0 and rows["rotor-loss"]["runs"] == 4
    assert rows["healthy"]["false_isolation_rate"] == 0.0 and rows["healthy"]["isolation_rate"] is None
