"""Airframes: presets and their sources, validation, the effectiveness matrix, the MJCF of any layout and its
dynamics against today's quad model and an independent N-rotor Newton-Euler integration."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from quadsim.physics.airframe import AIRFRAME_PRESETS, RPM, Airframe, presets_table, ring_positions
from quadsim.physics.airframe_model import (
    acting_thrusts,
    build_airframe_model,
    build_airframe_spec,
    rotor_actuator_names,
    set_rotor_thrusts,
    sync_rotor_momentum,
    write_airframe_model,
)
from quadsim.physics.mixer import ROTOR_SPIN, Mixer
from quadsim.physics.model import DRAG_ACTUATORS, DRAG_GROUP, build_model
from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant
from quadsim.physics.reference_nrotor import simulate_nrotor
from quadsim.physics.rotations import attitude_error, quat_from_euler

PRESETS = sorted(AIRFRAME_PRESETS)


def _lag(airframe: Airframe) -> str:
    return "exact" if airframe.tau_up == airframe.tau_down else "up"


# ---------------------------------------------------------------------- presets
@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_validates_and_cites_every_field(name):
    a = Airframe.preset(name)
    assert a.name == name
    assert a.n_rotors >= 4
    assert a.effectiveness().shape == (4, a.n_rotors)
    # Hover is held inside the rotor limits, exactly.
    hover = a.hover_thrusts()
    np.testing.assert_allclose(a.wrench(hover), a.hover_wrench, atol=1e-12 * a.hover_thrust)
    assert np.all(a.rotor_speeds(hover) < a.omega_max)
    cited = dict(a.sources)
    assert cited.get("preset"), "a preset names its source"
    for field in ("rotor_positions", "rotor_spins", "kf", "km", "omega_max", "mass", "inertia", "linear_drag"):
        assert cited.get(field), f"{name}: no source for {field}"
    # Frozen, hashable, equal by value; a dict (and a preset call) round-trips.
    assert Airframe.from_dict(a.to_dict()) == a
    assert hash(Airframe.preset(name)) == hash(a)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.mass = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", ["paper", "luukkonen"])
def test_paper_presets_are_todays_quad_params(name):
    a = Airframe.preset(name)
    params = QuadParams.preset(name)
    assert a.to_quad_params() == params
    assert Airframe.from_quad_params(params, name=name).to_quad_params() == params
    np.testing.assert_array_equal(a.spins, ROTOR_SPIN)


@pytest.mark.parametrize("name", ["paper", "luukkonen"])
def test_effectiveness_of_the_paper_quad_is_the_mixers_forward_map(name):
    """B equals eq (8) as Mixer.wrench applies it, bit for bit; so do the wrench and the net rotor speed."""
    a, mixer = Airframe.preset(name), Mixer(QuadParams.preset(name))
    np.testing.assert_array_equal(a.effectiveness(), mixer.matrix)
    thrusts = np.random.default_rng(0).uniform(0.0, QuadParams.preset(name).thrust_max, (50, 4))
    np.testing.assert_array_equal(a.wrench(thrusts), mixer.wrench(thrusts))
    np.testing.assert_allclose(a.net_rotor_speed(thrusts), mixer.omega_gamma(thrusts), rtol=1e-14)
    np.testing.assert_allclose(a.net_rotor_momentum(thrusts), a.rotor_inertia * mixer.omega_gamma(thrusts), rtol=1e-14)


def test_effectiveness_is_r_cross_f_plus_the_drag_torque():
    """An arbitrary layout's B against r x (0, 0, f) and -spin km/kf f computed independently."""
    positions = [(0.3, 0.1, 0.02), (-0.1, 0.25, 0.0), (-0.2, -0.2, -0.01), (0.05, -0.3, 0.0), (0.2, -0.05, 0.03)]
    a = Airframe(
        name="odd", rotor_positions=positions, rotor_spins="PNPNN", kf=[1e-6, 1.1e-6, 0.9e-6, 1e-6, 1.2e-6],
        km=2e-8, omega_max=3000.0, mass=0.5, inertia=[[0.01, 0.001, 0.0], [0.001, 0.012, 0.0], [0.0, 0.0, 0.02]],
    )  # fmt: skip
    f = np.array([1.0, 2.0, 0.5, 1.5, 0.7])
    torque = sum(np.cross(p, [0.0, 0.0, fi]) for p, fi in zip(positions, f, strict=True))
    torque = torque - np.sum(a.spins * a.km_array / a.kf_array * f) * np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(a.wrench(f), [f.sum(), *torque], rtol=1e-14, atol=1e-16)


def test_crazyflie_values_are_the_urdfs_in_si_units():
    a = Airframe.preset("crazyflie2x")
    assert RPM == pytest.approx(2 * math.pi / 60)
    assert a.kf[0] == pytest.approx(3.16e-10 / RPM**2, rel=1e-14)
    assert a.km[0] == pytest.approx(7.94e-12 / RPM**2, rel=1e-14)
    assert a.thrust_to_weight == pytest.approx(2.25, rel=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a.positions, axis=1), 0.0397, rtol=1e-14)
    # The urdf's X: rotors at (+-0.028, +-0.028) m (rounded there), yaw torque -t0 + t1 - t2 + t3.
    np.testing.assert_allclose(a.positions[:, :2], 0.028 * np.array([[1, -1], [-1, -1], [-1, 1], [1, 1]]), atol=1e-4)
    np.testing.assert_allclose(a.effectiveness()[3], a.km[0] / a.kf[0] * np.array([-1, 1, -1, 1]), rtol=1e-14)
    # BaseAviary's hover speed sqrt(m g / 4 kf) in rpm.
    assert a.rotor_speeds(a.hover_thrusts())[0] / RPM == pytest.approx(math.sqrt(0.027 * 9.8 / (4 * 3.16e-10)))


def test_firefly_geometry_and_spins():
    a, b = Airframe.preset("firefly"), Airframe.preset("firefly_ppnnpn")
    np.testing.assert_allclose(np.linalg.norm(a.positions[:, :2], axis=1), 0.215, rtol=1e-14)
    np.testing.assert_allclose(a.positions[0], [0.215 * math.cos(math.pi / 6), 0.215 * 0.5, 0.037], rtol=1e-12)
    assert a.rotor_spins == (1, -1, 1, -1, 1, -1)
    assert b.rotor_spins == (1, 1, -1, -1, 1, -1)
    differ = {"name", "rotor_spins", "description", "sources"}
    assert {k: v for k, v in a.to_dict().items() if k not in differ} == {
        k: v for k, v in b.to_dict().items() if k not in differ
    }


def test_presets_table_lists_every_preset():
    table = presets_table()
    for name in PRESETS:
        assert f"`{name}`" in table


def test_other_layouts_are_not_quad_params():
    why = r"'hummingbird' is not the paper's plus quad \(rotor 1 is at \[0.17, 0.0, 0.01"
    with pytest.raises(ValueError, match=why):
        Airframe.preset("hummingbird").to_quad_params()
    with pytest.raises(ValueError, match="6 rotors"):
        Airframe.preset("firefly").to_quad_params()


# ---------------------------------------------------------------------- validation
BASE = {
    "name": "test", "rotor_positions": ring_positions(4, 0.2), "rotor_spins": "PNPN", "kf": 3e-6, "km": 1e-7,
    "omega_max": 1000.0, "mass": 0.5, "inertia": [5e-3, 5e-3, 9e-3],
}  # fmt: skip


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"mass": -1.0}, r"Airframe\.mass must be > 0 kg"),
        ({"mass": float("nan")}, r"Airframe\.mass must be finite"),
        ({"mass": "heavy"}, r"Airframe\.mass must be real numbers"),
        ({"rotor_positions": ring_positions(3, 0.2)}, r"Airframe\.rotor_positions .* N >= 4 rotors"),
        ({"rotor_positions": [(0.2, 0, 0), (0, 0.2, 0), (0.2, 0, 0), (0, -0.2, 0)]}, r"rotors 1 and 3 are both at"),
        ({"rotor_spins": "PNPX"}, r"Airframe\.rotor_spins"),
        ({"rotor_spins": (1, -1, 1)}, r"Airframe\.rotor_spins must be 4 values"),
        ({"rotor_spins": "PPPP"}, r"no rotor thrusts hold the hover wrench"),
        ({"kf": [3e-6, 3e-6]}, r"Airframe\.kf must be one number or 4"),
        ({"km": 0.0}, r"Airframe\.km must be > 0"),
        ({"omega_max": 100.0}, r"Airframe\.omega_max must exceed every rotor's hover speed"),
        ({"omega_min": 2000.0}, r"Airframe\.omega_max must be > omega_min"),
        ({"tau_up": -0.01}, r"Airframe\.tau_up must be >= 0 s"),
        ({"inertia": [5e-3, -5e-3, 9e-3]}, r"Airframe\.inertia: .* positive-definite"),
        ({"inertia": [[5e-3, 1e-3, 0], [0, 5e-3, 0], [0, 0, 9e-3]]}, r"Airframe\.inertia must be symmetric"),
        ({"inertia": [3e-3, 3e-3, 9e-3]}, r"Airframe\.inertia: .* I1 \+ I2 >= I3"),
        ({"rotor_inertia": 2e-3}, r"Airframe\.rotor_inertia: .* flywheel"),
        ({"linear_drag": [0.1, -0.1, 0.1]}, r"Airframe\.linear_drag must be \(Ax, Ay, Az\), each >= 0"),
        ({"g": 0.0}, r"Airframe\.g must be > 0"),
        ({"sources": {"colour": "red"}}, r"Airframe\.sources names unknown field"),
        ({"name": ""}, r"Airframe\.name"),
    ],
)
def test_invalid_values_name_the_field_and_range(change, match):
    Airframe(**BASE)  # the base itself is valid
    with pytest.raises(ValueError, match=match):
        Airframe(**(BASE | change))


def test_the_rotors_firefly_inertia_is_rejected_as_no_rigid_body():
    """RotorS prints Izz = 0.0977 > Ixx + Iyy: the preset documents its correction and the raw value is refused."""
    with pytest.raises(ValueError, match=r"Airframe\.inertia: .* I1 \+ I2 >= I3"):
        Airframe.preset("firefly", inertia=(0.0347563, 0.0458929, 0.0977))
    assert "0.0977" in Airframe.preset("firefly").source("inertia")


def test_from_dict_and_toml(tmp_path):
    path = tmp_path / "heavy.toml"
    path.write_text('preset = "firefly"\nname = "heavy"\nmass = 1.8\n[sources]\nmass = "weighed"\n')
    a = Airframe.from_toml(path)
    assert (a.name, a.mass, a.n_rotors, a.source("mass")) == ("heavy", 1.8, 6, "weighed")
    assert a.source("kf") == Airframe.preset("firefly").source("kf")
    full = tmp_path / "quad.toml"
    full.write_text(
        'name = "mine"\nrotor_positions = [[0.2, 0, 0], [0, -0.2, 0], [-0.2, 0, 0], [0, 0.2, 0]]\n'
        'rotor_spins = "PNPN"\nkf = 3e-6\nkm = 1e-7\nomega_max = 1000.0\nmass = 0.5\ninertia = [5e-3, 5e-3, 9e-3]\n'
    )
    b = Airframe.from_toml(full)
    assert b.rotor_spins == (1, -1, 1, -1) and b.kf == (3e-6,) * 4
    (tmp_path / "bad.toml").write_text('preset = "firefly"\ncolour = "red"\n')
    with pytest.raises(ValueError, match=r"unknown Airframe field\(s\) \['colour'\]"):
        Airframe.from_toml(tmp_path / "bad.toml")
    (tmp_path / "broken.toml").write_text("mass = \n")
    with pytest.raises(ValueError, match="not valid TOML"):
        Airframe.from_toml(tmp_path / "broken.toml")
    with pytest.raises(ValueError, match=r"missing field\(s\)"):
        Airframe.from_dict({"name": "x", "mass": 1.0})
    with pytest.raises(ValueError, match="unknown airframe preset 'octo'"):
        Airframe.preset("octo")
    assert Airframe.load("firefly") == Airframe.preset("firefly") and Airframe.load(path) == a
    with pytest.raises(ValueError, match=r"airframe must be a preset .* or a \.toml file, got 'octo'"):
        Airframe.load("octo")


# ---------------------------------------------------------------------- the MJCF
# Fields that hold names or visual geoms only: everything else of the compiled model must be today's.
_VISUAL = ("geom_", "name_", "names_map", "nnames", "nbuffer", "ngeom", "body_geomnum", "signature")


@pytest.mark.parametrize("motor_tau", [0.0, 0.03])
def test_paper_airframe_model_equals_todays_model(motor_tau):
    """Every physical field of the compiled paper model equals build_model(QuadParams)'s, bit for bit."""
    params = QuadParams.preset("paper", motor_tau=motor_tau)
    ours, today = build_airframe_model(Airframe.from_quad_params(params)), build_model(params)
    compared = 0
    for name in dir(today):
        value = getattr(today, name)
        if name.startswith("_") or name.startswith(_VISUAL) or not isinstance(value, np.ndarray | int | float):
            continue
        np.testing.assert_array_equal(getattr(ours, name), value, err_msg=name)
        compared += 1
    assert compared > 100
    assert [ours.actuator(i).name for i in range(ours.nu)] == [today.actuator(i).name for i in range(today.nu)]


@pytest.mark.parametrize(("preset", "motor_tau"), [("paper", 0.0), ("paper", 0.03), ("luukkonen", 0.0)])
def test_paper_airframe_model_flies_todays_trajectory(preset, motor_tau):
    """Same rotor thrusts into QuadPlant (today's model) and the airframe model: one trajectory, to 1e-12 over 1 s."""
    params = QuadParams.preset(preset, motor_tau=motor_tau)
    airframe = Airframe.from_quad_params(params)
    plant = QuadPlant(params, physics_dt=0.001)
    model = build_airframe_model(airframe, timestep=0.001)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    rng = np.random.default_rng(1)
    plant.set_state(position=[0, 0, 5], euler=[0.3, -0.2, 1.0], velocity=rng.uniform(-1, 1, 3),
                    body_rates=rng.uniform(-1, 1, 3))  # fmt: skip
    data.qpos[:7], data.qvel[:6] = plant.data.qpos[:7], plant.data.qvel[:6]
    set_rotor_thrusts(model, data, airframe, plant.thrusts)
    worst = 0.0
    for _ in range(20):
        thrusts = params.hover_thrust / 4 * (1 + 0.1 * rng.uniform(-1, 1, 4))
        plant.apply_thrusts(thrusts)
        set_rotor_thrusts(model, data, airframe, thrusts)
        for _ in range(50):
            plant.step(1)
            mujoco.mj_step(model, data)
            if motor_tau > 0:
                sync_rotor_momentum(model, data, airframe)
        worst = max(worst, np.abs(plant.data.qpos[:7] - data.qpos[:7]).max())
    assert plant.time == pytest.approx(1.0)
    assert worst <= 1e-12
    np.testing.assert_allclose(acting_thrusts(model, data, airframe), plant.thrusts, rtol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
def test_each_preset_compiles_with_its_rotors(name):
    a = Airframe.preset(name)
    model = build_airframe_model(a, motor_lag=_lag(a))
    n = a.n_rotors
    assert model.nu == n + len(DRAG_ACTUATORS)
    assert [model.actuator(i).name for i in range(n)] == list(rotor_actuator_names(n))
    gears = np.array([model.actuator(i).gear for i in range(n)])
    B = a.effectiveness()
    np.testing.assert_array_equal(gears[:, 2], 1.0)
    np.testing.assert_allclose(gears[:, 5], B[3], rtol=1e-15)
    for i in range(n):
        np.testing.assert_array_equal(model.site(f"rotor{i + 1}").pos, a.positions[i])
        np.testing.assert_allclose(model.actuator(i).ctrlrange, [a.thrust_min[i], a.thrust_max[i]])
    assert all(model.actuator(name_).group == DRAG_GROUP for name_ in DRAG_ACTUATORS)
    assert model.body_subtreemass[model.body("quad").id] == pytest.approx(a.mass, rel=1e-12)
    # The hover keyframe is an equilibrium: no acceleration.
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    set_rotor_thrusts(model, data, a, a.hover_thrusts())
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qacc[:6], 0.0, atol=1e-10)


def _fly(airframe: Airframe, seed: int, *, gyroscopic_reference: bool = True, duration: float = 1.0):
    """Random initial state, thrusts within +-5 % of hover held 50 ms: MuJoCo (RK4, 1 ms) against the reference."""
    dt, segment = 0.001, 0.05
    model = build_airframe_model(airframe, timestep=dt, motor_lag="none")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    quat = quat_from_euler(np.array([*rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi)]))
    velocity, rates = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    data.qpos[:7] = [0.0, 0.0, 10.0, *quat]
    data.qvel[:6] = [*velocity, *rates]
    thrusts = airframe.hover_thrusts() * (1 + 0.05 * rng.uniform(-1, 1, (round(duration / segment), airframe.n_rotors)))
    positions, quats = [data.qpos[:3].copy()], [data.qpos[3:7].copy()]
    for f in thrusts:
        set_rotor_thrusts(model, data, airframe, f)
        for _ in range(round(segment / dt)):
            mujoco.mj_step(model, data)
        positions.append(data.qpos[:3].copy())
        quats.append(data.qpos[3:7].copy())
    x0 = np.concatenate([[0.0, 0.0, 10.0], velocity, quat, rates])
    t, x = simulate_nrotor(airframe, x0, thrusts, segment, gyroscopic=gyroscopic_reference)
    assert t[-1] == pytest.approx(duration)
    return np.abs(np.array(positions) - x[:, :3]).max(), attitude_error(np.array(quats), x[:, 6:10]).max()


@pytest.mark.parametrize("name", PRESETS)
def test_mujoco_agrees_with_the_nrotor_reference(name):
    """The MJCF's rigid-body response to random rotor thrusts is the N-rotor Newton-Euler one, to 1e-9 m over 1 s."""
    airframe = Airframe.preset(name)
    position_error, attitude = _fly(airframe, seed=0)
    assert position_error <= 1e-9
    assert attitude <= 1e-9


def test_the_reference_comparison_sees_the_gyroscopic_term():
    """Not a comparison that cannot fail: dropping the rotor momentum from the reference shows far above 1e-9 m."""
    position_error, _ = _fly(Airframe.preset("firefly"), seed=0, gyroscopic_reference=False)
    assert position_error > 1e-6


def test_motor_lag_choices():
    a = Airframe.preset("hummingbird")
    with pytest.raises(ValueError, match=r"tau_up = 0.0125 s != tau_down = 0.025 s.*motor_lag='up', 'down' or 'none'"):
        build_airframe_spec(a)
    up, down, none = (build_airframe_model(a, motor_lag=lag) for lag in ("up", "down", "none"))
    assert up.actuator(0).dynprm[0] == 0.0125 and down.actuator(0).dynprm[0] == 0.025
    assert up.na == 4 and none.na == 0
    with pytest.raises(ValueError, match="motor_lag must be one of"):
        build_airframe_spec(a, motor_lag="fast")
    with pytest.raises(ValueError, match="timestep"):
        build_airframe_spec("paper", timestep=0.0)


def test_set_rotor_thrusts_refuses_out_of_range_commands():
    a = Airframe.preset("firefly")
    model = build_airframe_model(a, motor_lag="none")
    data = mujoco.MjData(model)
    with pytest.raises(ValueError, match="6 finite numbers within the rotor limits"):
        set_rotor_thrusts(model, data, a, np.full(6, 1e3))
    with pytest.raises(ValueError, match="6 finite numbers"):
        set_rotor_thrusts(model, data, a, np.ones(4))


def test_written_mjcf_loads_with_every_rotor(tmp_path):
    path = write_airframe_model("firefly_ppnnpn", tmp_path / "hex.xml", motor_lag="up")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 6 + len(DRAG_ACTUATORS)
    assert [model.actuator(i).name for i in range(6)] == list(rotor_actuator_names(6))
    np.testing.assert_allclose(
        model.actuator_gear[:6, 5], Airframe.preset("firefly_ppnnpn").effectiveness()[3], rtol=1e-6
    )
