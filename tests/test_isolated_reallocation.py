"""Reallocation on isolation (SimulationConfig.reallocate="isolated"): the rotor the observer's estimate isolates,
period by period (quadsim.simulation.isolation.OnlineIsolator), leaves the allocation; FDI then reconfiguration,
with no knowledge of the fault schedule."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.simulation import ClosedLoop, SimulationConfig, constant_reference, simulate_batch
from quadsim.simulation.isolation import DEFAULT_THRESHOLDS, OnlineIsolator, isolate

ACT = ("T", "tau_phi", "tau_theta", "tau_psi")
REF = constant_reference()


def _off(rotor: int, onset: float = 1.0) -> FaultSchedule:
    return FaultSchedule([FaultSpec(target=f"rotor{rotor}", kind="rotor_off", onset=onset)])


def _fly(config: SimulationConfig, seconds: float) -> tuple[ClosedLoop, list[str]]:
    loop = ClosedLoop(config)
    seen = []
    for _ in range(round(seconds / config.control_dt)):
        loop.step(REF(float(loop.t[0])), keep=())
        seen.append(loop.isolated[0])
        if not loop.all_active:
            break
    return loop, seen


@pytest.mark.parametrize("rotor", [1, 4])
def test_a_hexacopter_isolates_the_lost_rotor_and_flies_on(rotor):
    """Firefly, rotor off at 1 s, pid+ftc on the four actuator channels: the isolator names the rotor well within
    a second of the onset (window 0.2 s, hold 0.3 s; measured 0.38 s), the allocation drops it and the vehicle keeps
    its height within 3 cm for 10 s; with no reallocation the same flight flips (tests/test_airframe_loop.py)."""
    config = SimulationConfig(airframe="firefly", duration=10.0, faults=_off(rotor), reallocate="isolated",
                              observer_channels=ACT)  # fmt: skip
    kept, lost = simulate_batch([config, SimulationConfig(**{**config.__dict__, "reallocate": None})])
    assert kept.terminated is None and len(kept.t) == 1000
    assert np.abs(kept.y_true[kept.t >= 1.0, 0] - 1.0).max() < 0.03
    assert lost.terminated is not None and lost.terminated.startswith("flip")
    _, seen = _fly(config, 2.0)
    first = seen.index(f"rotor{rotor}")
    assert set(seen[:first]) == {""}  # nothing before, the right rotor, and it stays
    assert 0.3 <= (first + 1) * 0.01 - 1.0 <= 0.7  # measured 0.38 s (rotor 1)
    assert set(seen[first:]) == {f"rotor{rotor}"}


def test_the_online_isolation_is_the_rollouts():
    """The isolator run period by period names the rotor at the period isolate() finds on the recorded estimates."""
    config = SimulationConfig(airframe="firefly", duration=2.0, faults=_off(2), observer_channels=ACT)
    rollout = simulate_batch([config])[0]
    B = config.design.effectiveness()
    found = isolate(rollout, onset=1.0, target="rotor2", thresholds=DEFAULT_THRESHOLDS, window=0.2, effectiveness=B)
    online = OnlineIsolator(rollout.channels, dt=0.01, effectiveness=B)
    k = next(k for k, f_hat in enumerate(rollout.f_hat) if online.update(f_hat))
    assert online.held == online.isolated
    assert found.correct and online.isolated == found.target == "rotor2"
    assert rollout.t[k] == pytest.approx(found.time)


def test_a_healthy_flight_drops_no_rotor_and_flies_as_without():
    """Sensor noise and no fault: no rotor is dropped in 10 s, and the rotors get the bits of reallocate=None (the
    Firefly's healthy thrust estimate is large enough to be blamed on T: a channel, which changes no allocation)."""
    noisy = dict(airframe="firefly", duration=10.0, observer_channels=ACT, sensor_noise_std=(0.01, 0.002, 0.002, 0.003))
    iso, plain = simulate_batch([SimulationConfig(**noisy, reallocate="isolated"), SimulationConfig(**noisy)])
    assert iso.terminated is None
    np.testing.assert_array_equal(iso.thrusts, plain.thrusts)
    _, seen = _fly(SimulationConfig(**noisy, reallocate="isolated"), 10.0)
    assert set(seen) == {""}


def test_the_isolator_checks_its_settings():
    with pytest.raises(ValueError, match="dt: must be a control period"):
        OnlineIsolator(ACT, dt=0.0)
    with pytest.raises(ValueError, match="hold: must be a time"):
        OnlineIsolator(ACT, dt=0.01, hold=-1.0)
    with pytest.raises(ValueError, match="no threshold for channels"):
        OnlineIsolator(("T", "wind"), dt=0.01)


def test_the_first_rotor_dropped_stays_dropped():
    """One rotor is dropped, the first isolated, for the rest of the flight: rotor 1 off at 1 s, then rotor 4
    losing 90 % of its thrust at 3 s (which the restarted estimates blame) leaves rotor 1 the one dropped."""
    faults = FaultSchedule([
        FaultSpec(target="rotor1", kind="rotor_off", onset=1.0),
        FaultSpec(target="rotor4", kind="loss_of_effectiveness", onset=3.0, effectiveness=0.1),
    ])  # fmt: skip
    config = SimulationConfig(airframe="firefly", duration=6.0, faults=faults, reallocate="isolated",
                              observer_channels=ACT)  # fmt: skip
    _, seen = _fly(config, 6.0)
    first = seen.index("rotor1")
    assert set(seen[first:]) == {"rotor1"} and len(seen) > 350  # flown past the second fault
