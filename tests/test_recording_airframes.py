"""Recordings of an airframe's rollout: R rotors drawn at the airframe's hubs, R thrust and saturation series,
read back through Rerun's reader (rerun_checks)."""

from __future__ import annotations

import numpy as np
import pytest
import rerun as rr

from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.recording import save_rrd

from rerun_checks import entities, read_series, read_static

pytestmark = pytest.mark.usefixtures("rerun_home")


@pytest.fixture(scope="module")
def firefly():
    return simulate(SimulationConfig(airframe="firefly", duration=0.5), np.array([1.2, 0.0, 0.0, 0.3]))


@pytest.fixture(scope="module")
def rrd(firefly, tmp_path_factory):
    return save_rrd(firefly, tmp_path_factory.mktemp("rrd") / "firefly.rrd")


def test_a_firefly_recording_has_six_thrust_and_saturation_series(rrd, firefly):
    assert firefly.thrusts.shape == (50, 6)
    plots = {e for e in entities(rrd) if e.startswith(("/plots/thrusts/", "/plots/saturation/"))}
    assert plots == {f"/plots/{g}/rotor{i}" for g in ("thrusts", "saturation") for i in range(1, 7)}
    for i in range(6):
        t, values = read_series(rrd, f"/plots/thrusts/rotor{i + 1}", rr.Scalars.descriptor_scalars())
        np.testing.assert_allclose(t, firefly.t, atol=1e-9)
        np.testing.assert_array_equal(values[:, 0], firefly.thrusts[:, i])
        label = read_static(rrd, f"/plots/thrusts/rotor{i + 1}", rr.SeriesLines.descriptor_names())
        assert label == [f"rotor {i + 1} thrust (N)"]
    t, arrows = read_series(rrd, "/world/quad/thrust", rr.Arrows3D.descriptor_vectors())  # (K, 6 rotors, 3)
    assert arrows.shape == (50, 6, 3)
    np.testing.assert_allclose(arrows[..., 2], 0.05 * firefly.thrusts, rtol=1e-6)


def test_the_firefly_is_drawn_at_its_rotor_hubs(rrd):
    hubs = Airframe.preset("firefly").positions
    np.testing.assert_allclose(read_static(rrd, "/world/quad/rotors", rr.Boxes3D.descriptor_centers()), hubs,
                               rtol=1e-6, atol=1e-7)  # fmt: skip
    labels = read_static(rrd, "/world/quad/rotors", rr.Boxes3D.descriptor_labels())
    assert labels == [f"rotor {i}" for i in range(1, 7)]
    np.testing.assert_allclose(read_static(rrd, "/world/quad/thrust", rr.Arrows3D.descriptor_origins()), hubs,
                               rtol=1e-6, atol=1e-7)  # fmt: skip
    arms = np.array(read_static(rrd, "/world/quad/arms", rr.LineStrips3D.descriptor_strips()))
    assert arms.shape == (6, 2, 3)
    np.testing.assert_allclose(arms[:, 1], hubs, rtol=1e-6, atol=1e-7)
    assert not arms[:, 0].any()


def test_a_vehicle_of_other_rotors_than_the_rollout_is_refused(firefly, tmp_path):
    for params in (QuadParams.preset("paper"), Airframe.preset("crazyflie2x")):
        with pytest.raises(ValueError, match="6 rotor thrust columns"):
            save_rrd(firefly, tmp_path / "bad.rrd", params=params)
    assert not (tmp_path / "bad.rrd").exists()
    # a custom airframe is given explicitly
    heavy = Airframe.preset("firefly").replace(name="heavy", mass=1.8)
    assert save_rrd(firefly, tmp_path / "heavy.rrd", params=heavy).stat().st_size > 0


def test_a_batch_recording_of_hexacopters_has_six_rotor_series(tmp_path):
    """save_batch_rrd of two firefly rollouts: each vehicle's plots hold 6 thrusts and 6 clipped flags after the
    12 outputs, the fleet mesh has an arm and a rotor box at each of the 6 hubs, the tabs show rotors 1-6."""
    from quadsim.simulation import simulate_batch
    from quadsim.simulation.batch_recording import save_batch_rrd

    from rerun_checks import entity, layout

    configs = [SimulationConfig(airframe="firefly", duration=0.3, seed=s) for s in (0, 1)]
    rollouts = simulate_batch(configs, np.array([1.1, 0.0, 0.0, 0.2]))
    path = save_batch_rrd(rollouts, tmp_path / "fleet.rrd", ids=["a", "b"])
    for name, r in zip("ab", rollouts, strict=True):
        t, values = read_series(path, entity("vehicles", name, "plots"), rr.Scalars.descriptor_scalars())
        np.testing.assert_allclose(t, r.t, atol=1e-9)
        assert values.shape == (30, 24 + 2 * len(r.channels))
        np.testing.assert_array_equal(values[:, 12:18], r.thrusts)
        np.testing.assert_array_equal(values[:, 18:24], r.saturation != 0)
        np.testing.assert_array_equal(values[:, 24:], np.hstack([r.f_true, r.f_hat]))
    names = read_static(path, "/vehicles/a/plots", rr.SeriesLines.descriptor_names())
    assert names[12] == "rotor 1 thrust (N)" and names[17] == "rotor 6 thrust (N)" and names[23].startswith("rotor 6")
    vertices = np.array(read_static(path, "/world/fleet", rr.Mesh3D.descriptor_vertex_positions()))
    assert len(vertices) == (6 + 6) * 24  # 6 arms and 6 rotor boxes, 24 vertices a box
    hubs = Airframe.preset("firefly").positions
    reach = np.linalg.norm(vertices[:, :2], axis=1).max()
    assert np.linalg.norm(hubs[:, :2], axis=1).max() < reach < 1.5 * np.linalg.norm(hubs[:, :2], axis=1).max()
    views = {v.name: list(v.visible_series) for v in layout(path).views() if v.visible_series is not None}
    assert views["rotor thrusts (N)"] == list(range(12, 18)) and views["saturation (1 = clipped)"] == list(
        range(18, 24)
    )


def test_a_batch_of_other_rotor_counts_is_refused(tmp_path):
    from quadsim.simulation import simulate_batch
    from quadsim.simulation.batch_recording import save_batch_rrd

    rollouts = simulate_batch([SimulationConfig(airframe="firefly", duration=0.1), SimulationConfig(duration=0.1)])
    with pytest.raises(ValueError, match="has 4 rotors, vehicle 0 6"):
        save_batch_rrd(rollouts, tmp_path / "mixed.rrd")
