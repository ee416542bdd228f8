"""Rotor faults on every rotor of an airframe: rotor1..rotorN targets, refused where the vehicle has no such rotor."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from quadsim.faults import Channel, ChannelGroup, FaultSchedule, FaultSpec
from quadsim.faults.spec import rotor_channels
from quadsim.simulation import ClosedLoop, SimulationConfig, simulate


def test_rotor_channels_past_the_fourth_are_channels_of_the_rotor_group():
    c = Channel("rotor6")
    assert c.group is ChannelGroup.ROTOR and c.index == 5 and c.value == "rotor6"
    assert c is Channel.parse("rotor6") is Channel.of(ChannelGroup.ROTOR, 5)
    assert pickle.loads(pickle.dumps(c)) is c  # campaign workers receive configs pickled
    assert rotor_channels(6)[4:] == (Channel("rotor5"), Channel("rotor6"))
    assert rotor_channels(4) == (Channel.ROTOR1, Channel.ROTOR2, Channel.ROTOR3, Channel.ROTOR4)
    # the paper's sixteen channels are what the class lists
    assert len(Channel) == 16 and [c.value for c in Channel][-1] == "rotor4"


@pytest.mark.parametrize("name", ["rotor0", "rotor65", "rotor-1", "rotorx"])
def test_a_rotor_name_out_of_range_is_an_unknown_channel(name):
    with pytest.raises(ValueError, match=rf"FaultSpec\.target: unknown channel '{name}'; allowed: .*rotor5\.\.rotor64"):
        FaultSpec(target=name)
    with pytest.raises(ValueError, match="rotor_channels: n must be an integer in"):
        rotor_channels(0)


def test_schedule_applies_a_rotor6_fault_to_six_thrusts():
    schedule = FaultSchedule([FaultSpec(target="rotor6", kind="rotor_off", onset=1.0)])
    thrusts = np.arange(1.0, 7.0)
    before, fault = schedule.apply_rotor(0.5, thrusts)
    np.testing.assert_array_equal(before, thrusts)
    after, fault = schedule.apply_rotor(1.0, thrusts)
    np.testing.assert_array_equal(after, [1, 2, 3, 4, 5, 0])
    np.testing.assert_array_equal(fault, [0, 0, 0, 0, 0, -6])
    with pytest.raises(ValueError, match=r"rotor signal must have shape \(N,\), N >= 6 rotors"):
        schedule.apply_rotor(1.0, thrusts[:4])


@pytest.mark.parametrize(
    ("airframe", "rotor", "allowed"), [(None, "rotor5", 4), ("paper", "rotor5", 4), ("crazyflie2x", "rotor5", 4),
                                       ("firefly", "rotor7", 6)],
)  # fmt: skip
def test_a_fault_on_a_rotor_the_vehicle_lacks_names_its_rotors(airframe, rotor, allowed):
    faults = FaultSchedule([FaultSpec(target=rotor, kind="rotor_off", onset=1.0)])
    with pytest.raises(ValueError, match=rf"SimulationConfig\.faults: a fault on '{rotor}', which .* does not have; "
                       rf"allowed rotors: rotor1\.\.rotor{allowed}$"):  # fmt: skip
        SimulationConfig(airframe=airframe, faults=faults)


def test_a_reset_with_faults_on_a_missing_rotor_is_refused():
    loop = ClosedLoop(SimulationConfig(duration=1.0), nthread=1)
    bad = FaultSchedule([FaultSpec(target="rotor5", kind="rotor_off", onset=0.1)])
    with pytest.raises(ValueError, match=r"ClosedLoop\.reset: faults\[0\]: a fault on 'rotor5'.*rotor1\.\.rotor4"):
        loop.reset(faults=[bad])


@pytest.mark.parametrize("rotor", [5, 6])
def test_rotor5_and_rotor6_faults_act_on_their_rotor(rotor):
    """A hexacopter's fifth and sixth rotors fault like the first four: stopped at the onset, the others untouched,
    in the thrust record of six columns (named rotor1..rotor6)."""
    faults = FaultSchedule([FaultSpec(target=f"rotor{rotor}", kind="rotor_off", onset=0.5)])
    healthy = simulate(SimulationConfig(airframe="firefly", duration=0.5))
    r = simulate(SimulationConfig(airframe="firefly", duration=1.0, faults=faults, reallocate="oracle"))
    assert r.thrusts.shape == (100, 6) and r.saturation.shape == (100, 6)
    after = r.t >= 0.5
    np.testing.assert_array_equal(r.thrusts[after, rotor - 1], 0.0)
    assert np.all(r.thrusts[~after, rotor - 1] > 0)
    np.testing.assert_array_equal(r.thrusts[~after], healthy.thrusts)  # nothing changes before the onset
    weight = SimulationConfig(airframe="firefly").airframe.hover_thrust
    np.testing.assert_allclose(r.thrusts[-1].sum(), weight, rtol=0.02)  # the other five carry the vehicle
    assert f"thrusts_rotor{rotor}" in r.columns() and "saturation_rotor6" in r.columns()
