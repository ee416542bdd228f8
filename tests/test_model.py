"""The compiled MJCF: agreement with QuadParams, naming, drag and gyroscopic terms, hover keyframe."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN
from quadsim.physics.model import DRAG_ACTUATORS, DRAG_GROUP, ROTOR_ACTUATORS, build_model, build_spec
from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant
from quadsim.physics.reference import body_rate_derivative

# Every named object type of a compiled model, with the count field that goes with it.
NAMED_OBJECTS = {
    mujoco.mjtObj.mjOBJ_BODY: "nbody",
    mujoco.mjtObj.mjOBJ_JOINT: "njnt",
    mujoco.mjtObj.mjOBJ_GEOM: "ngeom",
    mujoco.mjtObj.mjOBJ_SITE: "nsite",
    mujoco.mjtObj.mjOBJ_CAMERA: "ncam",
    mujoco.mjtObj.mjOBJ_LIGHT: "nlight",
    mujoco.mjtObj.mjOBJ_MATERIAL: "nmat",
    mujoco.mjtObj.mjOBJ_TEXTURE: "ntex",
    mujoco.mjtObj.mjOBJ_ACTUATOR: "nu",
    mujoco.mjtObj.mjOBJ_SENSOR: "nsensor",
    mujoco.mjtObj.mjOBJ_KEY: "nkey",
}


def test_every_element_is_named():
    model = build_model()
    for objtype, count in NAMED_OBJECTS.items():
        names = [mujoco.mj_id2name(model, objtype, i) for i in range(getattr(model, count))]
        assert all(names), f"unnamed {objtype.name}: {names}"
        assert len(set(names)) == len(names), f"duplicate {objtype.name} names: {names}"


def test_compiled_model_agrees_with_params(params):
    """Mass, effective inertia, geometry, gears, limits, drag and gravity all come from the dataclass."""
    model = build_model(params)
    quad, fly = model.body("quad").id, model.body("flywheel").id
    assert model.body_subtreemass[quad] == pytest.approx(params.m, rel=1e-12)
    # The flywheel's transverse inertia completes the body's; about z it spins freely (see quadsim.physics.model).
    inertia = model.body_inertia[quad] + model.body_inertia[fly] * [1, 1, 0]
    np.testing.assert_allclose(inertia, params.inertia, rtol=1e-12)
    assert model.body_inertia[fly][2] == pytest.approx(params.Ir)
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -params.g])
    for i, name in enumerate(ROTOR_ACTUATORS):
        act = model.actuator(name)
        np.testing.assert_allclose(model.site(name).pos, params.L * ROTOR_DIRECTIONS[i], atol=1e-15)
        np.testing.assert_allclose(act.gear, [0, 0, 1, 0, 0, -ROTOR_SPIN[i] * params.b / params.k])
        np.testing.assert_allclose(act.ctrlrange, [params.thrust_min, params.thrust_max])
        assert act.ctrllimited
    coefficients = [params.Ax, params.Ay, params.Az, params.Ar, params.Ar, params.Ar]
    for name, c in zip(DRAG_ACTUATORS, coefficients, strict=True):
        act = model.actuator(name)
        np.testing.assert_allclose(act.biasprm[:3], [0, 0, -c])
        assert act.group == DRAG_GROUP


def test_effective_yaw_inertia_is_izz(params):
    """A pure yaw torque accelerates the body by tau / Izz: the free flywheel does not add to yaw inertia."""
    plant = QuadPlant(params)
    plant.model.opt.disableactuator |= 1 << DRAG_GROUP
    hover = params.hover_thrust / 4
    dyaw = 0.1
    plant.apply_thrusts([hover - dyaw, hover + dyaw, hover - dyaw, hover + dyaw])
    mujoco.mj_forward(plant.model, plant.data)
    tau_psi = params.b / params.k * 4 * dyaw
    assert plant.data.qacc[5] == pytest.approx(tau_psi / params.Izz, rel=1e-9)


def _random_state(plant, rng):
    plant.set_state(
        position=[0, 0, 5],
        euler=[*rng.uniform(-1.2, 1.2, 2), rng.uniform(-np.pi, np.pi)],
        velocity=rng.uniform(-3, 3, 3),
        body_rates=rng.uniform(-3, 3, 3),
    )


@pytest.mark.parametrize("seed", range(5))
def test_drag_is_minus_A_v_world_and_minus_Ar_omega_body(params, seed):
    plant = QuadPlant(params)
    rng = np.random.default_rng(seed)
    _random_state(plant, rng)
    ids = [plant.model.actuator(n).id for n in DRAG_ACTUATORS]
    force = plant.data.actuator_force[ids]
    np.testing.assert_allclose(force[:3], -np.array(params.translational_drag) * plant.velocity, rtol=1e-12)
    np.testing.assert_allclose(force[3:], -params.Ar * plant.body_rates, rtol=1e-12)
    # With the rotors at zero thrust the drag is the only force beside gravity: zeta_ddot = -g e3 - A v / m.
    plant.apply_thrusts(np.zeros(4))
    mujoco.mj_forward(plant.model, plant.data)
    expected = -np.array(params.translational_drag) * plant.velocity / params.m - [0, 0, params.g]
    np.testing.assert_allclose(plant.data.qacc[:3], expected, rtol=1e-9, atol=1e-12)


def test_drag_group_switches_off(params):
    plant = QuadPlant(params)
    rng = np.random.default_rng(3)
    _random_state(plant, rng)
    plant.set_drag(False)
    assert not plant.drag_enabled
    plant.apply_thrusts(np.zeros(4))
    mujoco.mj_forward(plant.model, plant.data)
    np.testing.assert_allclose(plant.data.qacc[:3], [0, 0, -params.g], atol=1e-12)
    plant.set_drag(True)
    assert plant.drag_enabled


@pytest.mark.parametrize("seed", range(5))
def test_gyroscopic_torque_sign_and_magnitude(params, seed):
    """MuJoCo's body angular acceleration equals eq (12): -I_r omega x e3 Omega_Gamma included."""
    rng = np.random.default_rng(seed)
    plant = QuadPlant(params)
    bare = QuadPlant(params, gyroscopic=False)
    hover = params.hover_thrust / 4
    thrusts = hover * (1 + rng.uniform(-0.3, 0.3, 4))
    state = {"position": [0, 0, 5], "euler": rng.uniform(-0.5, 0.5, 3), "body_rates": rng.uniform(-3, 3, 3)}
    for p in (plant, bare):
        p.set_state(**state)
        p.apply_thrusts(thrusts)
        mujoco.mj_forward(p.model, p.data)
    omega = plant.body_rates
    omega_gamma = float(plant.mixer.omega_gamma(thrusts))
    tau = plant.mixer.wrench(thrusts)[1:]
    np.testing.assert_allclose(plant.data.qacc[3:6], body_rate_derivative(omega, tau, omega_gamma, params), rtol=1e-9)
    gyro = plant.data.qacc[3:6] - bare.data.qacc[3:6]
    expected = -params.Ir * omega_gamma * np.cross(omega, [0, 0, 1]) / np.array(params.inertia)
    np.testing.assert_allclose(gyro, expected, rtol=1e-9, atol=1e-12)


def test_gyroscopic_sign_by_hand(params):
    """Rotors 1, 3 faster (Omega_Gamma > 0) and pitch rate q > 0: eq (13) gives p_dot = -I_r q Omega_Gamma/Ixx < 0."""
    plant = QuadPlant(params)
    plant.set_drag(False)
    plant.set_state(position=[0, 0, 5], euler=[0, 0, 0], body_rates=[0, 1.0, 0])
    f = np.array([1.3, 1.0, 1.3, 1.0])
    plant.apply_thrusts(f)
    mujoco.mj_forward(plant.model, plant.data)
    omega_gamma = plant.mixer.omega_gamma(f)
    assert omega_gamma > 0
    assert plant.data.qacc[3] == pytest.approx(-params.Ir * 1.0 * omega_gamma / params.Ixx, rel=1e-9)
    assert plant.data.qacc[3] < 0


def test_gyroscopic_momentum_conserved_over_a_control_period(params):
    """Between command changes the flywheel keeps h = I_r Omega_Gamma while the body rotates."""
    plant = QuadPlant(params)
    plant.set_state(position=[0, 0, 5], euler=[0.2, -0.1, 0.3], body_rates=[1.0, -2.0, 3.0])
    f = np.array([1.3, 1.0, 1.2, 0.9])
    plant.apply_thrusts(f)
    plant.step(50)
    dof = plant.model.joint("flywheel").dofadr[0]
    absolute_spin = plant.data.qvel[dof] + plant.body_rates[2]
    assert absolute_spin == pytest.approx(plant.mixer.omega_gamma(f), rel=1e-9)


def test_hover_keyframe_holds(params):
    plant = QuadPlant(params)
    start = plant.position
    plant.step(round(10.0 / plant.physics_dt))
    assert plant.time == pytest.approx(10.0)
    assert np.max(np.abs(plant.position - start)) <= 1e-6
    assert np.max(np.abs(plant.euler)) <= 1e-9


def test_apply_thrusts_rejects_bad_commands(params):
    plant = QuadPlant(params)
    with pytest.raises(ValueError, match=r"thrusts must be 4 finite numbers in \[0, 2.98\] N"):
        plant.apply_thrusts([1.0, 1.0, 1.0, np.nan])
    with pytest.raises(ValueError, match=r"saturate with Mixer\.mix"):
        plant.apply_thrusts([1.0, 1.0, 1.0, 5.0])
    with pytest.raises(ValueError, match="thrusts must be 4 finite numbers"):
        plant.apply_thrusts([1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="euler must be 3 finite numbers"):
        plant.set_state(position=[0, 0, 1], euler=[0, np.inf, 0])


def test_motor_lag_is_first_order(params):
    lagged = params.replace(motor_tau=0.05)
    plant = QuadPlant(lagged, physics_dt=0.001)  # steps of 1 ms: 50 of them are one time constant
    hover = lagged.hover_thrust / 4
    plant.apply_thrusts(np.full(4, hover + 0.2))
    plant.step(50)  # one time constant
    fraction = (plant.thrusts - hover) / 0.2
    # 1 - 1/e after one time constant; RK4's staging of the activation costs about 0.6 % here.
    np.testing.assert_allclose(fraction, 1 - np.exp(-1), rtol=1e-2)
    plant.step(200)  # five time constants in all
    np.testing.assert_allclose((plant.thrusts - hover) / 0.2, 1 - np.exp(-5), rtol=1e-3)


def test_bad_model_options():
    with pytest.raises(ValueError, match="integrator must be one of"):
        build_spec(integrator="midpoint")
    with pytest.raises(ValueError, match="timestep must be a finite number > 0"):
        build_spec(timestep=0.0)


def test_luukkonen_preset_compiles_without_rotational_drag():
    model = build_model(QuadParams.preset("luukkonen"))
    np.testing.assert_allclose(model.actuator("drag_p").biasprm[:3], [0, 0, 0])
