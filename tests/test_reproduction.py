"""A shortened reproduction end to end: every output exists and parses, and reruns give identical numbers."""

from __future__ import annotations

import csv
import json

import pytest

from quadsim.cli import main
from quadsim.experiments.reproduction import ReproductionConfig, default_policy

SHORT = ["--seeds", "1", "--duration", "12", "--time-shift", "-44", "--step-duration", "4", "--quiet"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    policy = default_policy()
    args = [*SHORT, "--policy", str(policy) if policy else "none"]
    first, second = tmp_path_factory.mktemp("repro1"), tmp_path_factory.mktemp("repro2")
    assert main(["reproduce", "--out", str(first), *args]) == 0
    assert main(["reproduce", "--out", str(second), *args, "--workers", "1"]) == 0
    return first, second, policy


def test_every_output_exists_and_parses(runs):
    out, _, policy = runs
    for name in ("fig4a_loss_of_effectiveness", "fig4b_pid_vs_drl", "fig4cd_fault_estimates", "fig5_ftc_vs_no_ftc"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    rows = list(csv.DictReader((out / "numbers.csv").open()))
    tables = {r["table"] for r in rows}
    assert tables == {"tracking", "estimation", "loss", "pid_vs_drl"}
    scenarios = {"paper-1", "paper-2", "paper-3", "paper-3-full"}
    assert {r["scenario"] for r in rows if r["table"] == "tracking"} == scenarios
    full = {r["quantity"] for r in rows if r["table"] == "estimation" and r["scenario"] == "paper-3-full"}
    assert full == {"fault T", "fault tau_phi", "fault theta", "fault psi"}  # the sensor faults, estimated
    drl_rows = [r for r in rows if r["table"] == "pid_vs_drl" and r["quantity"].startswith("DRL")]
    assert len(drl_rows) == (3 if policy else 0)
    markdown = (out / "numbers.md").read_text()
    assert markdown.startswith("# Reproduction") and "| scenario |" in markdown
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seeds"] == 1 and meta["wall_time_s"] > 0
    assert meta["altitude_rate"] is True  # the command flies the z PID's climb-rate term
    assert "climb rate (altitude_rate)" in markdown
    for scenario in scenarios:
        assert (out / "recordings" / f"{scenario}.rrd").stat().st_size > 0


def test_reruns_give_identical_numbers(runs):
    first, second, _ = runs
    assert (first / "numbers.csv").read_text() == (second / "numbers.csv").read_text()


def test_bad_config():
    with pytest.raises(ValueError, match="seeds must be >= 1"):
        ReproductionConfig(seeds=0)


def test_ftc_on_survives_and_ftc_off_is_lost(runs):
    """The reproduction's own numbers (Fig. 5) on paper-1, whose faults the shortened run flies (6 s after the
    onset): with FTC every run flies to the end and tracks after the faults as before them (RMSE of a few mrad,
    below 1 cm / 0.01 rad); without it the vehicle is lost: errors of the order of the set-point itself (z, phi
    RMSE above 0.1 m and 0.1 rad, a hundred times the FTC run's) even where it has not yet hit the floor."""
    out, _, _ = runs
    rows = [r for r in csv.DictReader((out / "numbers.csv").open()) if r["table"] == "tracking"]
    after = {(r["ftc"], r["quantity"]): float(r["after_faults"].split()[0]) for r in rows if r["scenario"] == "paper-1"}
    lost = {r["ftc"]: r["terminated_runs"] for r in rows if r["scenario"] == "paper-1"}
    assert lost["True"] == "0/1"
    for axis in ("z", "phi", "theta", "psi"):
        assert after[("True", f"RMSE {axis}")] <= 0.01, after
    for axis in ("z", "phi"):
        assert after[("False", f"RMSE {axis}")] >= max(0.1, 100 * after[("True", f"RMSE {axis}")]), after


def test_altitude_rate_reaches_every_run(tmp_path):
    """ReproductionConfig.altitude_rate (on by default, unlike SimulationConfig's) is passed to every flight's
    SimulationConfig; off, the reproduction flies the z PID's differentiated height estimate."""
    from quadsim.experiments import reproduction
    from quadsim.simulation import SimulationConfig

    assert ReproductionConfig().altitude_rate is True and SimulationConfig().altitude_rate is False
    for flag in (False, True):
        jobs = reproduction._jobs(ReproductionConfig(seeds=1, sweep=False, altitude_rate=flag), tmp_path)
        assert jobs and all(job["altitude_rate"] is flag for job in jobs)


def test_no_altitude_rate_reaches_the_config(monkeypatch, tmp_path):
    """``quadsim reproduce --no-altitude-rate`` flies the z PID's differentiated height estimate."""
    import quadsim.experiments.reproduction as reproduction

    seen = {}

    def fake(out, config, progress=True):
        seen["config"] = config
        return {"runs": 0, "wall_time_s": 0.0}

    monkeypatch.setattr(reproduction, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path), "--quiet", "--no-altitude-rate"]) == 0
    assert seen["config"].altitude_rate is False
    assert main(["reproduce", "--out", str(tmp_path), "--quiet"]) == 0
    assert seen["config"].altitude_rate is True
