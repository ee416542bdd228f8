"""Rerun for batches: one recording, one entity tree per vehicle, a 3D view of all; campaigns record chosen runs.
Recordings are read back through Rerun's reader (rerun_checks): values, not how the file is laid out."""

from __future__ import annotations

import dataclasses
import os
import tomllib

import numpy as np
import pytest
import rerun as rr

from quadsim.campaigns.command import main as campaign_main
from quadsim.campaigns.recording import chosen_runs
from quadsim.campaigns.spec import parse_campaign
from quadsim.faults import preset
from quadsim.simulation import Rollout, SimulationConfig, simulate_batch
from quadsim.simulation.batch_recording import batch_blueprint, save_batch_rrd, thinned
from quadsim.simulation.recording import check_rrd

from rerun_checks import TIMELINE, entities, entity, layout, read_rows, read_series, read_static, timelines

CAMPAIGN = """
name = "tiny"
controllers = ["pid+ftc"]
chunk_size = 4
[flight]
duration = 2.0
[axes]
seed = [0, 1]
[[faults]]
kind = "none"
[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = 2.0
onset = 1.0
"""


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    env = {"XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return env


@pytest.fixture(scope="module")
def batch():
    configs = [
        SimulationConfig(duration=1.0, seed=0),
        SimulationConfig(duration=1.0, seed=1, faults=preset("paper-1", time_shift=-49.5)),
        SimulationConfig(duration=1.0, seed=2, plant_params=SimulationConfig().params.replace(m=0.3)),
    ]
    return configs, simulate_batch(configs)


SCALARS = rr.Scalars.descriptor_scalars()
POSES = rr.InstancePoses3D.descriptor_translations()
QUATERNIONS = rr.InstancePoses3D.descriptor_quaternions()
STRIPS = rr.LineStrips3D.descriptor_strips()
TRAIL_LABELS = rr.LineStrips3D.descriptor_labels()


def _plots(path, vehicle: str) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and the (K, series) values of a vehicle's ``plots`` entity."""
    return read_series(path, entity("vehicles", vehicle, "plots"), SCALARS)


def _events(path, vehicle: str) -> tuple[list[float], list[str], list[str]]:
    """Times (s), levels and texts of a vehicle's events, one per row."""
    path_ = entity("vehicles", vehicle, "events", "faults")
    t, texts = read_rows(path, path_, rr.TextLog.descriptor_text())
    t_levels, levels = read_rows(path, path_, rr.TextLog.descriptor_level())
    np.testing.assert_array_equal(t, t_levels)
    assert all(len(row) == 1 for row in texts + levels)
    return t.tolist(), [row[0] for row in levels], [row[0] for row in texts]


def test_one_recording_holds_a_tree_per_vehicle_and_every_value(batch, tmp_path):
    configs, rollouts = batch
    path = save_batch_rrd(rollouts, tmp_path / "batch.rrd", ids=["a", "b", "c"], schedules=[c.faults for c in configs])
    check_rrd(path, application_id="quadsim")
    found = entities(path)
    for name in ("a", "b", "c"):
        for leaf in ("plots", "summary"):
            assert f"/vehicles/{name}/{leaf}" in found, leaf
    assert "/vehicles/b/events/faults" in found  # paper-1's onsets, shifted into the flight
    assert "/vehicles/a/events/faults" not in found
    assert timelines(path) == {TIMELINE}
    # Each vehicle's plots hold every series at each period, in the order of its series names.
    for name, r in zip("abc", rollouts, strict=True):
        t, values = _plots(path, name)
        names = read_static(path, entity("vehicles", name, "plots"), rr.SeriesLines.descriptor_names())
        np.testing.assert_allclose(t, r.t, atol=1e-9)
        assert values.shape == (r.t.size, 20 + 2 * len(r.channels)) and len(names) == values.shape[1]
        np.testing.assert_array_equal(values[:, 0:4], r.reference)
        np.testing.assert_array_equal(values[:, 4:8], r.y_true[:, :4])
        np.testing.assert_array_equal(values[:, 8:12], r.y_meas[:, :4])
        np.testing.assert_array_equal(values[:, 12:16], r.thrusts)
        np.testing.assert_array_equal(values[:, 16:20], r.saturation != 0)
        np.testing.assert_array_equal(values[:, 20:], np.hstack([r.f_true, r.f_hat]))
    names = read_static(path, "/vehicles/b/plots", rr.SeriesLines.descriptor_names())
    assert names[0] == "z reference (m)" and names[12] == "rotor 1 thrust (N)" and names[20] == "T fault true (N)"
    times, levels, texts = _events(path, "b")
    assert times == [pytest.approx(0.5)] and levels == ["WARN"] and texts[0].startswith("fault onset: T ")
    (summary,) = read_static(path, "/vehicles/b/summary", rr.TextDocument.descriptor_text())
    assert "vehicle b" in summary and "paper-1" in summary and "survived" in summary
    # The 3D scene: one trail and one mesh instance per vehicle, labelled with its outcome.
    assert read_static(path, "/world/trails", TRAIL_LABELS) == ["a: survived", "b: survived", "c: survived"]
    for strip, r in zip(read_static(path, "/world/trails", STRIPS), rollouts, strict=True):
        np.testing.assert_allclose(strip, r.position, rtol=1e-6)
    t, translations = read_series(path, "/world/fleet", POSES)  # (K, vehicles, 3)
    np.testing.assert_allclose(t, rollouts[0].t, atol=1e-9)
    assert translations.shape == (rollouts[0].t.size, 3, 3)
    for i, r in enumerate(rollouts):
        np.testing.assert_allclose(translations[:, i], r.position, rtol=1e-6)
    vertices = np.array(read_static(path, "/world/fleet", rr.Mesh3D.descriptor_vertex_positions()))
    assert vertices.ndim == 2 and vertices.shape[1] == 3 and len(vertices) > 0


def test_vehicles_that_stop_early_keep_their_last_pose(batch, tmp_path):
    _, rollouts = batch
    stopped = dataclasses.replace(
        rollouts[2],
        terminated="crash",
        **{f.name: getattr(rollouts[2], f.name)[:40] for f in dataclasses.fields(Rollout)
           if isinstance(getattr(rollouts[2], f.name), np.ndarray) and len(getattr(rollouts[2], f.name)) == 100},
    )  # fmt: skip
    path = save_batch_rrd([rollouts[0], stopped], tmp_path / "x.rrd", ids=["ok", "a b:c"], every=3)
    check_rrd(path, entities=[entity("vehicles", "a b:c", "plots")])  # one entity path part of the id
    kept, cut = thinned(rollouts[0], 3), thinned(stopped, 3)
    assert kept.t.size == 34 and cut.t.size == 14
    for name, r in (("ok", kept), ("a b:c", cut)):
        t, values = _plots(path, name)
        np.testing.assert_allclose(t, r.t, atol=1e-9)
        np.testing.assert_array_equal(values[:, 12:16], r.thrusts)
    times, levels, texts = _events(path, "a b:c")
    assert texts == ["stopped early: crash"] and levels == ["ERROR"] and times == [pytest.approx(stopped.t[-1])]
    t, translations = read_series(path, "/world/fleet", POSES)
    np.testing.assert_allclose(t, kept.t, atol=1e-9)  # every time of either vehicle
    assert translations.shape == (34, 2, 3)
    np.testing.assert_allclose(translations[:, 0], kept.position, rtol=1e-6)
    flying = t <= stopped.t[-1]
    np.testing.assert_allclose(translations[flying, 1], cut.position[np.searchsorted(cut.t, t[flying] + 1e-9) - 1],
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(translations[~flying, 1], np.broadcast_to(stopped.position[-1], (34 - flying.sum(), 3)),
                               rtol=1e-6)  # held after its stop  # fmt: skip
    assert read_static(path, "/world/trails", TRAIL_LABELS) == ["ok: survived", "a b:c: crash"]


def test_the_recording_does_not_depend_on_how_the_rollouts_sit_in_memory(batch, tmp_path):
    _, rollouts = batch  # simulate_batch's rollouts are columns of its (K, N, width) arrays
    copies = [
        dataclasses.replace(r, **{f.name: np.array(getattr(r, f.name)) for f in dataclasses.fields(Rollout)
                                  if isinstance(getattr(r, f.name), np.ndarray)})
        for r in rollouts
    ]  # fmt: skip
    assert not rollouts[0].thrusts.flags.c_contiguous and copies[0].thrusts.flags.c_contiguous
    found = []
    for name, batch_ in (("views", rollouts), ("copies", copies)):
        path = save_batch_rrd(batch_, tmp_path / f"{name}.rrd", every=7)
        plots = [_plots(path, str(i))[1] for i in range(3)]
        fleet = read_series(path, "/world/fleet", QUATERNIONS)[1]
        trails = read_static(path, "/world/trails", STRIPS)
        found.append((plots, fleet, trails))
    for a, b in zip(found[0][0], found[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(found[0][1], found[1][1])
    assert found[0][2] == found[1][2]
    r = thinned(rollouts[1], 7)  # 100 periods: every 7th and the last
    np.testing.assert_array_equal(found[0][0][1][:, 12:16], r.thrusts)
    np.testing.assert_allclose(found[0][1][:, 1], r.quat[:, [1, 2, 3, 0]], rtol=1e-6)


def test_blueprint_shows_all_vehicles_in_one_3d_view_and_a_tab_each(tmp_path):
    channels = [("T", "tau_phi")] * 20
    batch_blueprint([f"v{i}" for i in range(20)], plotted=3, channels=channels).save("quadsim", tmp_path / "batch.rbl")
    root = layout(tmp_path / "batch.rbl")  # as the viewer loads it
    views = root.views()
    (spatial,) = [v for v in views if v.kind == "3D"]
    assert spatial.origin == "world" and spatial.name == "20 vehicles (m)"
    (tabs,) = [n for n in root.walk() if n.kind == "Tabs"]
    assert [tab.name for tab in tabs.children] == ["vehicle v0", "vehicle v1", "vehicle v2"]
    for i, tab in enumerate(tabs.children):
        plots = tab.views()
        assert {v.origin for v in plots} == {f"vehicles/v{i}/plots"} and {v.kind for v in plots} == {"TimeSeries"}
        shown = {v.name: list(v.visible_series) for v in plots}
        assert shown["z (m)"] == [0, 4, 8] and shown["psi (rad)"] == [3, 7, 11]
        assert shown["rotor thrusts (N)"] == [12, 13, 14, 15] and shown["saturation (1 = clipped)"] == [16, 17, 18, 19]
        assert shown["faults: true vs estimated (T, tau_phi)"] == [20, 21, 22, 23]
    # Without channels: the tabs of a tree of one entity per series (the live vector env's).
    batch_blueprint(["0", "1"]).save("quadsim", tmp_path / "live.rbl")
    live = layout(tmp_path / "live.rbl").views()
    assert {v.origin for v in live} >= {"vehicles", "vehicles/0/plots/outputs/z", "vehicles/1/plots/thrusts"}


def test_thinning_keeps_every_kth_period_and_the_last(batch):
    _, rollouts = batch
    r = rollouts[0]
    t = thinned(r, 30)
    np.testing.assert_array_equal(t.t, np.append(r.t[::30], r.t[-1]))
    assert t.position.shape == (t.t.size, 3) and thinned(r, 1) is r
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        thinned(r, 0)


def test_bad_ids_raise(batch, tmp_path):
    _, rollouts = batch
    with pytest.raises(ValueError, match="one id per rollout"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a"])
    with pytest.raises(ValueError, match="distinct"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a", "a", "b"])
    with pytest.raises(ValueError, match="without '/'"):
        save_batch_rrd(rollouts, tmp_path / "x.rrd", ids=["a", "b/c", "d"])
    assert not (tmp_path / "x.rrd").exists()


def test_campaign_records_the_chosen_runs(tmp_path, capsys):
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(CAMPAIGN)
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    last = spec.runs[-1].run_id
    out = tmp_path / "out"
    assert campaign_main([str(spec_file), "--out", str(out), "--quiet", "--workers", "1",
                          "--record-runs", "1", "--record-ids", last]) == 0  # fmt: skip
    assert "recording.rrd" in capsys.readouterr().out
    path = out / "recording.rrd"
    check_rrd(path, application_id="quadsim-campaign-tiny")
    vehicles = {e.split("/")[2] for e in entities(path) if e.startswith("/vehicles/")}
    assert vehicles == {last, spec.runs[0].run_id}


def test_an_unknown_run_id_fails_before_the_campaign_flies(tmp_path, capsys):
    spec_file = tmp_path / "tiny.toml"
    spec_file.write_text(CAMPAIGN)
    out = tmp_path / "out"
    assert campaign_main([str(spec_file), "--out", str(out), "--quiet", "--record-ids", "nope"]) == 2
    assert "no run of campaign 'tiny' has the id(s) ['nope']" in capsys.readouterr().err
    assert not (out / "results.parquet").exists()
    spec = parse_campaign(tomllib.loads(CAMPAIGN))
    assert [r.run_id for r in chosen_runs(spec, count=2, run_ids=[spec.runs[3].run_id])] == [
        spec.runs[3].run_id, spec.runs[0].run_id, spec.runs[1].run_id,
    ]  # fmt: skip
    assert os.environ["XDG_CONFIG_HOME"]
