"""Recordings of an airframe's rollout: R rotors drawn at the airframe's hubs, R thrust and saturation series,
read back through Rerun's reader (rerun_checks)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import rerun as rr

from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.recording import save_rrd

from rerun_checks import entities, read_series, read_static


@pytest.fixture(scope="module", autouse=True)
def rerun_home(tmp_path_factory) -> Iterator[None]:
    """The SDK's config and data folders in a temp dir (it writes analytics settings there)."""
    home = tmp_path_factory.mktemp("rerun_home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CONFIG_HOME", str(home / "config"))
        mp.setenv("XDG_DATA_HOME", str(home / "data"))
        yield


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
