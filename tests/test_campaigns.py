"""Fault campaigns: spec validation and expansion, scoring, the runner (resume after SIGKILL, error rows, workers,
Ray), the report and the benchmark."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from quadsim.campaigns import load_campaign, load_results, parse_campaign, run_campaign
from quadsim.campaigns.benchmark import BENCHMARK, benchmark_text, leaderboard, quick_variant
from quadsim.campaigns.benchmark import main as benchmark_main
from quadsim.campaigns.command import main as campaign_main
from quadsim.campaigns.report import SCORE_COLUMNS, score_table, survival_figure, write_report
from quadsim.campaigns.results import CampaignFileError
from quadsim.campaigns.runner import chunks_of, run_chunk
from quadsim.campaigns.scoring import score
from quadsim.faults import FaultKind
from quadsim.simulation.loop import constant_reference, simulate_batch

from table_checks import same_table

SMALL = """
name = "small"
controllers = ["pid", "pid+ftc"]
chunk_size = 4

[flight]
duration = 4.0

[axes]
seed = [0, 1]

[[faults]]
kind = "none"

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = ["rotor1", "rotor2"]
magnitude = [0.2, 0.95]
onset = 1.0

[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = 2.0
onset = 1.0
"""


def small(**changes) -> dict:
    data = tomllib.loads(SMALL)
    data.update(changes)
    return data


# ---------------------------------------------------------------------- spec
@pytest.mark.parametrize(
    ("change", "path"),
    [
        ({"colour": 1}, "colour: unknown key"),
        ({"flight": {"duration": -1.0}}, "flight.duration"),
        ({"flight": {"wind": 1}}, "flight.wind: unknown key"),
        ({"controllers": ["pid", "pidd"]}, "controllers[1]"),
        ({"controllers": ["pid", "pid"]}, "controllers[1]: name 'pid'"),
        ({"controllers": ["pid+fast"]}, "controllers[0]: unknown suffix"),
        ({"controllers": ["ddpg:missing.zip"]}, "controllers[0]: no policy file"),
        ({"axes": {"vehicle.mass": [0.9]}}, "axes.vehicle.mass[0]: must lie in [-0.5, 0.5]"),
        ({"axes": {"wind.speed": {"low": 0.0, "high": 2.0}}}, "axes.samples: ranges"),
        ({"axes": {"seed": [0], "samples": 3}}, "axes.samples: given, but no axis"),
        ({"axes": {"seed": {"low": 0, "high": 3}, "samples": 2}}, "axes.seed"),
        ({"axes": {"noise.attitude": {"low": 2.0, "high": 1.0}, "samples": 2}}, "axes.noise.attitude: low"),
        ({"faults": [{"kind": "explode", "target": "T"}]}, "faults[0].kind: unknown fault kind"),
        ({"faults": [{"target": "T"}]}, "faults[0].kind: required"),
        ({"faults": [{"kind": "bias_gain"}]}, "faults[0].target: required"),
        ({"faults": [{"kind": "bias_gain", "target": ["T", "thrust"]}]}, "faults[0].target[1]"),
        ({"faults": [{"kind": "rotor_off", "target": "rotor1", "magnitude": 1.0}]}, "faults[0].magnitude"),
        ({"faults": [{"kind": "bias_gain", "target": "rotor1"}]}, "faults[0]: FaultSpec.kind"),
        ({"faults": [{"kind": "noise", "target": "z", "magnitude": -0.1}]}, "faults[0]: FaultSpec.sigma"),
        ({"faults": [{"kind": "delay", "target": "z", "onset": [1.0, 1.0]}]}, "are identical"),
        ({"faults": [{"kind": "none", "target": "z"}]}, "faults[0]: a healthy block"),
        ({"faults": [{"kind": "bias_gain", "target": "T", "magnitude": 1, "beta": 2}]}, "give magnitude or beta"),
        ({"chunk_size": 0}, "chunk_size"),
        ({"sampling": {"method": "sobol"}}, "sampling.method"),
        ({"metrics": {"detection": {"rotor1": 0.1}}}, "metrics.detection.rotor1"),
        ({"metrics": {"recovery_hold": -1.0}}, "metrics.recovery_hold: must lie in [0, 60]"),
    ],
)
def test_bad_spec_names_the_key_path(change: dict, path: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_campaign(small(**change))
    assert path in str(info.value)


def test_expansion_counts_order_and_stable_ids() -> None:
    spec = parse_campaign(small())
    # 2 controllers x (1 healthy + 2 rotors x 2 magnitudes + 1 bias) x 2 seeds
    assert len(spec.runs) == 2 * 6 * 2
    assert [r.index for r in spec.runs] == list(range(24))
    again = parse_campaign(small())
    assert [r.run_id for r in again.runs] == [r.run_id for r in spec.runs]
    assert again.digest == spec.digest
    assert len({r.run_id for r in spec.runs}) == 24
    first = spec.runs[2].parameters()
    assert (first["controller"], first["fault_kind"], first["fault_target"]) == (
        "pid",
        "loss_of_effectiveness",
        "rotor1",
    )
    assert first["fault_effectiveness"] == pytest.approx(0.8) and first["fault_magnitude"] == 0.2
    changed = parse_campaign(small(flight={"duration": 5.0}))
    assert changed.digest != spec.digest
    scored = parse_campaign(small(metrics={"recovery_hold": 0.5}))  # other scoring, the same flights
    assert scored.digest != spec.digest and [r.run_id for r in scored.runs] == [r.run_id for r in spec.runs]


def test_a_run_id_is_pinned() -> None:
    """The run id hashes the run's parameters: a change to what is hashed, or how, would rename every run (and orphan
    every campaign folder's chunks), so one id's exact value is fixed here."""
    spec = parse_campaign(small())
    run = spec.runs[2]
    assert (run.controller, run.family, dict(run.fault)["target"], dict(run.fault)["magnitude"]) == (
        "pid", "rotor-loss", "rotor1", 0.2,
    )  # fmt: skip
    assert run.run_id == "d485cad6a8b18fd0"
    assert load_campaign(BENCHMARK).runs[0].run_id == "92bd31e5770725a5"  # pid, healthy, seed 0


def test_sampled_axes_are_seeded_latin_hypercube_within_range() -> None:
    axes = {"seed": [0], "vehicle.mass": {"low": -0.2, "high": 0.1}, "wind.speed": {"low": 0, "high": 4}, "samples": 8}
    spec = parse_campaign(small(axes=axes, faults=[{"kind": "none"}], controllers=["pid"]))
    mass = np.array([dict(r.axes)["vehicle_mass"] for r in spec.runs])
    assert len(spec.runs) == 8 and mass.min() >= -0.2 and mass.max() <= 0.1
    # Latin hypercube: one sample in each of the 8 equal strata
    assert sorted(np.floor((mass + 0.2) / 0.3 * 8).astype(int).tolist()) == list(range(8))
    same = parse_campaign(small(axes=axes, faults=[{"kind": "none"}], controllers=["pid"]))
    assert [r.run_id for r in same.runs] == [r.run_id for r in spec.runs]
    other = parse_campaign(small(axes=axes, faults=[{"kind": "none"}], controllers=["pid"], sampling={"seed": 1}))
    assert [r.run_id for r in other.runs] != [r.run_id for r in spec.runs]


def test_run_config_perturbs_the_plant_not_the_design() -> None:
    axes = {"vehicle.mass": [0.1], "vehicle.inertia": [-0.2], "noise.attitude": [2.0], "wind.speed": [3.0]}
    spec = parse_campaign(small(axes=axes, faults=[{"kind": "none"}], controllers=["pid+ftc"]))
    config = spec.config(spec.runs[0])
    assert config.params == spec.params
    assert config.plant.m == pytest.approx(1.1 * spec.params.m)
    assert config.plant.Izz == pytest.approx(0.8 * spec.params.Izz)
    assert config.sensor_noise_std == pytest.approx((0.0, 0.006, 0.006, 0.016))
    assert config.wind is not None and config.observer and config.ftc
    assert config.observer_channels == ("T", "tau_phi", "tau_theta", "tau_psi")


def test_every_fault_kind_can_be_a_campaign_block() -> None:
    targets = {"loss_of_effectiveness": "rotor1", "rotor_off": "rotor2"}
    blocks = [{"kind": k.value, "target": targets.get(k.value, "tau_phi"), "onset": 1.0} for k in FaultKind]
    spec = parse_campaign(small(faults=blocks, controllers=["pid"], axes={"seed": [0]}))
    assert {r.parameters()["fault_kind"] for r in spec.runs} == {k.value for k in FaultKind}


def test_score_uses_the_metric_settings_and_wrapped_angles() -> None:
    """A hand-made 4-s rollout of a thrust-bias run (onset 1 s): phi 0.2 rad off until 3.5 s, psi one turn off
    its set-point the whole time."""
    data = small(metrics={"recovery_hold": 0.4})
    spec = parse_campaign(data)
    run = next(r for r in spec.runs if r.family == "thrust-bias" and r.controller == "pid")
    k = 400
    t = np.arange(k) * 0.01
    reference = np.tile([1.0, 0.0, 0.0, 0.5], (k, 1))
    y = reference.copy()
    y[:, 3] += 2 * np.pi
    y[t < 3.5, 1] = 0.2
    rollout = SimpleNamespace(
        t=t, reference=reference, y_true=y, terminated=None, channels=("T", "tau_phi", "tau_theta", "tau_psi"),
        f_hat=np.zeros((k, 4)), f_true=np.zeros((k, 4)), saturation=np.zeros((k, 4)),
    )  # fmt: skip
    row = score(spec, run, rollout)
    assert row["outcome"] == "survived" and row["flown_s"] == pytest.approx(4.0)
    assert row["recovery_time_s"] == pytest.approx(2.5)  # in the band from 3.5 s, for the last 0.5 s >= 0.4 s
    assert row["peak_psi"] == pytest.approx(0.0, abs=1e-9) and row["rmse_after_psi"] == pytest.approx(0.0, abs=1e-9)
    assert row["peak_phi"] == pytest.approx(0.2)
    assert row["rmse_after_attitude"] == pytest.approx(0.2 * math.sqrt(2.5 / 3.0))
    assert math.isnan(score(parse_campaign(small()), run, rollout)["recovery_time_s"])  # default hold: 1 s


# ---------------------------------------------------------------------- running
@pytest.fixture(scope="module")
def small_result(tmp_path_factory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("campaign") / "small"
    return out, run_campaign(parse_campaign(small()), out, workers=1, progress=False)


def test_campaign_table_outcomes_and_metrics(small_result) -> None:
    out, result = small_result
    rows = result.table.to_pylist()
    assert len(rows) == 24 and [r["index"] for r in rows] == list(range(24))
    assert (out / "results.csv").is_file() and same_table(pq.read_table(out / "results.parquet"), result.table)
    by = {(r["controller"], r["fault_family"], r["fault_target"], r["fault_magnitude"], r["seed"]): r for r in rows}
    for controller in ("pid", "pid+ftc"):
        healthy = next(r for r in rows if r["controller"] == controller and r["fault_kind"] == "none")
        assert healthy["outcome"] == "survived" and healthy["recovery_time_s"] == 0.0
        lost = by[(controller, "rotor-loss", "rotor1", 0.95, 0)]
        assert lost["outcome"] in ("crash", "flip") and math.isnan(lost["recovery_time_s"])
        assert by[(controller, "rotor-loss", "rotor1", 0.2, 0)]["outcome"] == "survived"
    with_ftc = by[("pid+ftc", "thrust-bias", "T", 2.0, 0)]
    without = by[("pid", "thrust-bias", "T", 2.0, 0)]
    assert with_ftc["rmse_after_z"] < 0.5 * without["rmse_after_z"]  # the compensation removes the thrust bias
    assert 0 < with_ftc["detection_delay_s"] < 0.5 and with_ftc["estimation_rmse"] < 0.05
    assert math.isnan(without["detection_delay_s"]) and math.isnan(without["estimation_rmse"])  # no observer
    assert all(r["error"] == "" for r in rows)


def test_existing_folder_needs_resume_and_the_same_spec(small_result, tmp_path) -> None:
    out, result = small_result
    with pytest.raises(CampaignFileError, match="--resume"):
        run_campaign(parse_campaign(small()), out, workers=1, progress=False)
    with pytest.raises(CampaignFileError, match="another campaign"):
        run_campaign(parse_campaign(small(name="other")), out, resume=True, workers=1, progress=False)
    again = run_campaign(parse_campaign(small()), out, resume=True, workers=1, progress=False)
    assert again.flown_runs == 0 and same_table(again.table, result.table)


def test_corrupt_chunk_is_named(small_result, tmp_path) -> None:
    out, _ = small_result
    copy = tmp_path / "copy"
    import shutil

    shutil.copytree(out, copy)
    chunk = sorted((copy / "chunks").glob("chunk-*.parquet"))[1]
    chunk.write_bytes(chunk.read_bytes()[:100])  # half-written
    with pytest.raises(CampaignFileError, match=chunk.name):
        run_campaign(parse_campaign(small()), copy, resume=True, workers=1, progress=False)


class Raises:
    """A controller that fails in flight (for the error-row test)."""

    def reset(self, ids=None) -> None:
        pass

    def virtual_acceleration(self, reference, y):
        raise ArithmeticError("controller exploded")


def raising_factory(*, params, control_dt, n):
    return Raises()


def not_a_controller(*, params, control_dt, n):
    return object()


def test_a_run_that_raises_becomes_an_error_row(tmp_path) -> None:
    data = small(controllers=["pid", "test_campaigns:raising_factory", "test_campaigns:not_a_controller"])
    result = run_campaign(parse_campaign(data), tmp_path / "c", workers=1, progress=False)
    rows = result.table.to_pylist()
    assert len(rows) == 36
    for row in rows:
        if row["controller"] == "pid":
            assert row["error"] == "" and row["outcome"] != "error"
        else:
            assert row["outcome"] == "error" and math.isnan(row["rmse_after_z"])
    assert "ArithmeticError: controller exploded" in rows[12]["error"]
    assert "lacks the Controller protocol" in rows[24]["error"]


def test_worker_processes_give_the_same_table(small_result, tmp_path) -> None:
    _, result = small_result
    parallel = run_campaign(parse_campaign(small()), tmp_path / "p", workers=2, nthread=1, progress=False)
    assert same_table(parallel.table, result.table)


def test_sigkill_then_resume_gives_the_uninterrupted_table(tmp_path) -> None:
    """A campaign killed with SIGKILL part-way resumes from its finished chunks to the same table."""
    data = small(chunk_size=2, flight={"duration": 8.0}, axes={"seed": [0, 1, 2]})
    spec_file = tmp_path / "spec.toml"
    text = SMALL.replace("chunk_size = 4", "chunk_size = 2").replace("duration = 4.0", "duration = 8.0")
    spec_file.write_text(text.replace("seed = [0, 1]", "seed = [0, 1, 2]"))
    assert parse_campaign(tomllib.loads(spec_file.read_text())).digest == parse_campaign(data).digest
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "quadsim.cli", "campaign", str(spec_file), "--out", str(out), "--workers", "1",
               "--quiet"]  # fmt: skip
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    n_chunks = len(chunks_of(parse_campaign(data)))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "chunks").glob("chunk-*.parquet"))) >= 2:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(list((out / "chunks").glob("chunk-*.parquet")))
    assert 2 <= finished < n_chunks, "the campaign must be killed part-way"
    assert not (out / "results.parquet").exists()
    resumed = run_campaign(parse_campaign(data), out, resume=True, workers=1, progress=False)
    assert resumed.resumed_chunks == finished
    whole = run_campaign(parse_campaign(data), tmp_path / "whole", workers=1, progress=False)
    assert same_table(resumed.table, whole.table)


def test_ray_backend_equals_local_row_for_row(small_result, tmp_path) -> None:
    pytest.importorskip("ray")
    _, result = small_result
    ray_result = run_campaign(parse_campaign(small()), tmp_path / "ray", backend="ray", workers=2, progress=False)
    assert same_table(ray_result.table, result.table)


# ---------------------------------------------------------------------- report, CLI, benchmark
def test_report_writes_markdown_and_figures(small_result) -> None:
    out, result = small_result
    path = write_report(out, heatmap=("fault_magnitude", "seed"))
    text = path.read_text()
    assert "| rotor-loss | pid+ftc |" in text and "survival_vs_magnitude.png" in text
    for name in ("survival_vs_magnitude.png", "rmse_distribution.png", "heatmap_fault_magnitude_seed.png"):
        assert (out / name).stat().st_size > 1000
    table = score_table(result.table)
    rows = {(r["fault_family"], r["controller"]): r for r in table}
    assert rows[("rotor-loss", "pid")]["survival_rate"] == 0.5  # magnitude 0.2 survives, 0.95 does not
    assert math.isnan(rows[("rotor-loss", "pid")]["median_detection_delay_s"])  # no observer
    # scores.json: the score table, one object per row, NaN as null
    scores = json.loads((out / "scores.json").read_text())
    families = ["none", "rotor-loss", "thrust-bias", "all"]
    assert [(r["fault_family"], r["controller"]) for r in scores] == [
        (f, c) for f in families for c in ("pid", "pid+ftc")
    ]
    for got, want in zip(scores, table, strict=True):
        assert list(got) == ["fault_family", "controller", *SCORE_COLUMNS]
        assert got == {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in want.items()}
    assert scores[2]["survival_rate"] == 0.5 and scores[2]["runs"] == 8
    assert scores[1]["false_alarm_rate"] == 0.0 and scores[0]["false_alarm_rate"] is None  # pid: no observer
    with pytest.raises(ValueError, match="heat-map axis 'colour'"):
        write_report(out, heatmap=("colour", "seed"))


def test_healthy_flights_stay_out_of_the_post_fault_scores(small_result) -> None:
    """A healthy flight has no onset (its "after" window is the whole flight): it counts in the survival rate and
    the false alarms, not in the post-fault medians."""
    _, result = small_result
    rows = {(r["fault_family"], r["controller"]): r for r in score_table(result.table)}
    table = result.table.to_pylist()
    for controller in ("pid", "pid+ftc"):
        healthy, everything = rows[("none", controller)], rows[("all", controller)]
        assert healthy["runs"] == 2 and healthy["survival_rate"] == 1.0
        for column in ("median_rmse_after_attitude", "median_rmse_after_z", "median_recovery_time_s", "recovered_rate"):
            assert math.isnan(healthy[column]), column
        faulty = [r for r in table if r["controller"] == controller and r["fault_kind"] != "none"]
        survivors = [r["rmse_after_attitude"] for r in faulty if r["outcome"] == "survived"]
        assert everything["median_rmse_after_attitude"] == pytest.approx(np.median(survivors))
        mine = [r for r in table if r["controller"] == controller]
        assert everything["runs"] == 12
        assert everything["survival_rate"] == pytest.approx(np.mean([r["outcome"] == "survived" for r in mine]))


def test_survival_figure_draws_every_family() -> None:
    """One panel per family, none empty: families with magnitudes against them, the stuck, rotor-off and healthy
    ones against their channels."""
    faults = [
        {"name": "healthy", "kind": "none"},
        {"name": "rotor-loss", "kind": "loss_of_effectiveness", "target": ["rotor1", "rotor2"],
         "magnitude": [0.2, 0.5, 0.9], "onset": 1.0},
        {"name": "stuck", "kind": "stuck", "target": ["T", "tau_phi", "tau_psi"], "onset": 1.0},
        {"name": "off", "kind": "rotor_off", "target": ["rotor1", "rotor3"], "onset": 1.0},
    ]  # fmt: skip
    spec = parse_campaign(small(faults=faults))
    rows = []
    for run in spec.runs:  # a made-up outcome per run: survived unless rotor 3 or magnitude 0.9 or tau_psi
        row = run.parameters()
        lost = row["fault_target"] in ("rotor3", "tau_psi") or row["fault_magnitude"] == 0.9
        row["outcome"] = "crash" if lost and row["controller"] == "pid" else "survived"
        rows.append(row)
    figure = survival_figure(pa.Table.from_pylist(rows))
    panels = {ax.get_title(): ax for ax in figure.axes}
    assert list(panels) == ["healthy", "rotor-loss", "stuck", "off"]
    for title, ax in panels.items():
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == ["pid", "pid+ftc"], title
        for line in lines:
            y = np.asarray(line.get_ydata(), dtype=float)
            assert y.size and np.all((0 <= y) & (y <= 1)), title
    labels = {t: [x.get_text() for x in ax.get_xticklabels()] for t, ax in panels.items()}
    assert labels["stuck"] == ["T", "tau_phi", "tau_psi"] and labels["off"] == ["rotor1", "rotor3"]
    assert labels["healthy"] == ["none"]
    pid = {t: ax.get_lines()[0] for t, ax in panels.items()}
    np.testing.assert_array_equal(pid["stuck"].get_ydata(), [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(pid["healthy"].get_ydata(), [1.0])
    np.testing.assert_array_equal(pid["rotor-loss"].get_xdata(), [0.2, 0.5, 0.9])
    np.testing.assert_array_equal(pid["rotor-loss"].get_ydata(), [1.0, 1.0, 0.0])
    import matplotlib.pyplot as plt

    plt.close(figure)


def board_table(scores: dict[str, tuple[list[str], float]]) -> pa.Table:
    """A result table with, per controller, faulty runs of these outcomes and one post-fault attitude RMSE."""
    rows = []
    for controller, (outcomes, rmse) in scores.items():
        for outcome in outcomes:
            rows.append({"controller": controller, "fault_family": "f", "fault_kind": "bias_gain", "observer": False,
                         "outcome": outcome, "rmse_after_attitude": rmse, "rmse_after_z": 0.01,
                         "recovery_time_s": 0.0, "detection_delay_s": math.nan})  # fmt: skip
    return pa.Table.from_pylist(rows)


def test_leaderboard_ranks_ties_as_ties() -> None:
    """Standard competition ranking: equal scores share a rank and the next rank skips (1, 2, 2, 4)."""
    table = board_table({
        "a": (["survived", "crash"], 0.02), "b": (["survived", "survived"], 0.03), "c": (["survived", "crash"], 0.02),
        "d": (["survived", "crash"], 0.01), "e": (["crash", "crash"], math.nan), "f": (["crash", "crash"], math.nan),
    })  # fmt: skip
    board = leaderboard(table)
    assert [(r["rank"], r["controller"]) for r in board] == [(1, "b"), (2, "d"), (3, "a"), (3, "c"), (5, "e"), (5, "f")]


def test_campaign_command_errors_name_the_key(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.replace('kind = "bias_gain"', 'kind = "bias-gain"'))
    assert campaign_main([str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "faults[2].kind: unknown fault kind 'bias-gain'" in capsys.readouterr().err
    assert campaign_main(["report", str(tmp_path / "nothing")]) == 2


def test_shipped_benchmark_covers_the_taxonomy() -> None:
    spec = load_campaign(BENCHMARK)
    assert (BENCHMARK, spec.name, spec.version) == ("quadsim-ftc-v1.1", "quadsim-ftc-v1.1", "1.1")
    kinds = {r.parameters()["fault_kind"] for r in spec.runs}
    assert kinds == {"none", *(k.value for k in FaultKind)}
    controllers = [c.name for c in spec.controllers]
    assert controllers == ["pid", "pid+ftc", "ddpg:shipped+ftc", "td3:shipped+ftc", "sac:shipped+ftc"]
    for block in tomllib.loads(benchmark_text())["faults"]:
        if "magnitude" in block:
            assert len(block["magnitude"]) >= 3, block["name"]
        else:  # all-or-nothing faults: off, and stuck where it holds the value at the onset
            assert block["kind"] in ("none", "rotor_off", "stuck"), block["name"]
        if block["kind"] != "none":
            assert block["onset"] == [5.0, 10.0]
    quick = parse_campaign(quick_variant(tomllib.loads(benchmark_text())))
    assert quick.name == "quadsim-ftc-v1.1-quick" and len(quick.runs) < len(spec.runs) / 5


def test_v1_1_flies_the_flights_of_v1_with_the_corrected_scoring() -> None:
    """Version 1.1 re-scores version 1: the same runs (ids, order, configs), other metric settings; v1 stays
    loadable by name."""
    v1, v11 = load_campaign("quadsim-ftc-v1"), load_campaign("quadsim-ftc-v1.1")
    assert v1.name == "quadsim-ftc-v1" and len(v1.runs) == len(v11.runs) == 4395
    assert v1.runs == v11.runs
    same = {"name": "", "version": "", "description": "", "metrics": None, "digest": ""}
    assert dataclasses.replace(v1, **same) == dataclasses.replace(v11, **same)
    assert v11.metrics.recovery_hold == 1.0 and dict(v11.metrics.detection)["tau_psi"] == 0.1
    assert v1.digest != v11.digest
    documents = [tomllib.loads(benchmark_text(name)) for name in ("quadsim-ftc-v1", "quadsim-ftc-v1.1")]
    assert {k for k in documents[0].keys() | documents[1].keys() if documents[0].get(k) != documents[1].get(k)} == {
        "name", "version", "description", "metrics",
    }  # fmt: skip


TINY = """
name = "tiny-benchmark"
version = "0"
controllers = ["pid", "pid+observer", "pid+ftc"]
chunk_size = 8

[flight]
duration = 3.0
reference = { z = 1.0, psi = 0.5 }

[axes]
seed = [0, 1]

[[faults]]
name = "healthy"
kind = "none"

[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = [2.0, -6.0, 4.0]
onset = [1.0, 2.0]

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = ["rotor1", "rotor2"]
magnitude = [0.2, 0.95, 0.5]
onset = 1.0
"""


def test_benchmark_command_writes_the_leaderboard(tmp_path) -> None:
    """``quadsim benchmark --benchmark FILE --quick``: the quick subset of a tiny benchmark, its leaderboard (ties
    share a rank) in the given Markdown file between the markers, and the campaign folder's files."""
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(TINY)
    doc = tmp_path / "BENCHMARK.md"
    doc.write_text("# Benchmark\n\nintro\n\n<!-- leaderboard:start -->\nold\n<!-- leaderboard:end -->\n\nend\n")
    out = tmp_path / "b"
    argv = ["--benchmark", str(spec_file), "--quick", "--out", str(out), "--quiet", "--leaderboard", str(doc)]
    assert benchmark_main(argv) == 0
    table = load_results(out)
    # the quick subset: seed 0, onset 1 s, the middle magnitude (-6 N; 0.95 lost) of every family
    rows = table.to_pylist()
    assert len(rows) == 3 * 4 and {r["seed"] for r in rows} == {0}
    assert {(r["fault_family"], r["fault_magnitude"]) for r in rows if r["fault_kind"] != "none"} == {
        ("thrust-bias", -6.0), ("rotor-loss", 0.95),
    }  # fmt: skip
    text = doc.read_text()
    assert text.startswith("# Benchmark\n\nintro\n") and text.endswith("end\n") and "old" not in text
    assert "`tiny-benchmark-quick` (version 0" in text and f"quadsim benchmark --benchmark {spec_file}" in text
    board = leaderboard(table)
    assert [r["runs"] for r in board] == [3, 3, 3]  # the faulty runs only
    for r in board:  # competition ranking over (survival rate, median attitude RMSE)
        key = (-r["survival_rate"], r["median_rmse_after_attitude"])
        assert r["rank"] == 1 + sum((-o["survival_rate"], o["median_rmse_after_attitude"]) < key for o in board)
    assert [r["rank"] for r in board] == sorted(r["rank"] for r in board)
    # the observer without the compensation does not change the flight: pid and pid+observer tie
    ranks = {r["controller"]: r["rank"] for r in board}
    assert ranks["pid"] == ranks["pid+observer"]
    assert f"| {ranks['pid']} | pid |" in text and f"| {ranks['pid']} | pid+observer |" in text
    assert (out / "leaderboard.md").read_text().startswith("# Leaderboard of tiny-benchmark-quick")
    for name in ("report.md", "scores.json", "survival_vs_magnitude.png", "results.csv"):
        assert (out / name).is_file(), name
    assert set(table.column("outcome").to_pylist()) <= {"survived", "crash", "flip", "fly_away", "non_finite"}
    assert benchmark_main(["--benchmark", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "m")]) == 2


def test_fly_away_is_a_box_around_the_start() -> None:
    """flight.fly_away bounds each world coordinate's distance from the start (BENCHMARK.md, versions 1 and 1.1):
    a vehicle blown diagonally is stopped when one coordinate is that far off, not when its distance is."""
    data = small(
        controllers=["pid"], faults=[{"kind": "none"}], flight={"duration": 3.0, "fly_away": 3.0},
        axes={"seed": [0], "wind.speed": 7.0, "wind.direction": 45.0},
    )  # fmt: skip
    spec = parse_campaign(data)
    [row] = run_chunk(spec, spec.runs)
    assert row["outcome"] == "fly_away"
    config = dataclasses.replace(spec.config(spec.runs[0]), fly_away=None)
    controller = spec.controller("pid").build(spec.params, spec.control_dt, 1)
    [free] = simulate_batch(
        [config], constant_reference(*spec.reference), controller=controller, record=("t", "position")
    )
    offset = np.abs(free.position - free.position[0])
    by_axis = free.t[np.argmax((offset > 3.0).any(axis=1))]  # 1.6 s; the distance passes 3 m at 1.3 s
    by_distance = free.t[np.argmax(np.linalg.norm(offset, axis=1) > 3.0)]
    assert by_distance < by_axis - 0.1  # the two readings differ here, so the test tells them apart
    assert abs(row["flown_s"] - by_axis) <= 0.03


def test_a_policy_controller_flies_with_the_observation_it_was_trained_with():
    from quadsim.campaigns.controllers import parse_controller
    from quadsim.physics.params import QuadParams

    policies = Path(__file__).resolve().parents[1] / "assets" / "policies"
    noise = parse_controller(f"ddpg:{policies / 'psi_ddpg_noise.zip'}").build(QuadParams(), 0.01, 2)
    paper = parse_controller("ddpg:shipped").build(QuadParams(), 0.01, 2)
    assert (noise.observation_mode, paper.observation_mode) == ("estimate", "measurement")
