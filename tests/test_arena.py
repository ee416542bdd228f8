"""The composable vehicle (quadsim.physics.arena) and ScenePlant: N vehicles in one scene, each with its own loop."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadsim.faults import preset
from quadsim.physics.airframe import Airframe
from quadsim.physics.arena import build_arena, vehicle_spec
from quadsim.physics.model import build_model
from quadsim.physics.params import QuadParams
from quadsim.physics.scene_plant import ScenePlant, step_scene
from quadsim.simulation import ClosedLoop, SimulationConfig

USER_SCENE = """
<mujoco model="user arena">
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.1" rgba="0.3 0.5 0.3 1"/>
    <geom name="wall" type="box" pos="0 2 1" size="2 0.1 1" rgba="0.6 0.3 0.3 1"/>
  </worldbody>
</mujoco>
"""


def _vehicle_geoms(model: mujoco.MjModel, prefix: str) -> set[int]:
    return {g for g in range(model.ngeom) if model.geom(g).name.startswith(prefix)}


def test_three_vehicles_hover_each_with_its_own_loop_and_never_touch():
    arena = build_arena(3)
    assert arena.prefixes == ("quad0/", "quad1/", "quad2/")
    configs = [SimulationConfig(duration=5.0, seed=i) for i in range(3)]
    loop = ClosedLoop(configs, plant=arena.plant())
    reference = np.array([[1.0, 0.0, 0.0, 0.0], [1.5, 0.0, 0.0, 0.3], [0.8, 0.0, 0.0, -0.3]])
    touched = set()
    for _ in range(500):
        loop.step(reference)
        for c in arena.data.contact[: arena.data.ncon]:
            touched.add((int(c.geom1), int(c.geom2)))
    assert all(r is None for r in loop.terminated)
    final = loop.plant.qpos
    np.testing.assert_allclose(final[:, 2], reference[:, 0], atol=0.01)  # each at its own height
    np.testing.assert_allclose(loop.plant.euler[:, 2], reference[:, 3], atol=0.01)
    np.testing.assert_allclose(final[:, 0], [0.0, 1.0, 2.0], atol=1e-6)  # where each started
    assert touched == set()


def test_a_users_arena_from_an_mjcf_file_with_a_floor_and_an_obstacle(tmp_path):
    path = tmp_path / "arena.xml"
    path.write_text(USER_SCENE)
    arena = build_arena(positions=[(0.0, 0.0, 1.0), (1.0, -1.0, 1.0)], scene=path)
    assert arena.model.geom("wall").id >= 0 and arena.model.geom("ground").id >= 0
    loop = ClosedLoop([SimulationConfig(duration=3.0, seed=i) for i in range(2)], plant=arena.plant())
    # vehicle 0 pitches towards the wall (+y is -phi) and hits it; vehicle 1 hovers
    tilt = np.array([[1.0, -0.3, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    hit_wall = False
    wall = arena.model.geom("wall").id
    mine = _vehicle_geoms(arena.model, "quad0/")
    for _ in range(300):
        if not loop.active[0]:
            break
        loop.step(tilt)
        hit_wall |= any(
            {int(c.geom1), int(c.geom2)} & mine and wall in (c.geom1, c.geom2)
            for c in arena.data.contact[: arena.data.ncon]
        )
    assert hit_wall
    np.testing.assert_allclose(loop.plant.qpos[1, :3], [1.0, -1.0, 1.0], atol=0.02)


def test_a_vehicle_in_a_scene_flies_as_in_the_batch_bit_for_bit():
    config = SimulationConfig(duration=5.0, faults=preset("paper-1"), sensor_noise_std=(0, 1e-3, 1e-3, 2e-3), seed=3)
    batch = ClosedLoop(config)
    model = build_model(config.plant, timestep=config.physics_dt)
    scene = ClosedLoop(config, plant=ScenePlant(model, mujoco.MjData(model), config.plant))
    reference = np.array([1.0, 0.0, 0.0, 0.5])
    for _ in range(1000):
        a, b = batch.step(reference), scene.step(reference)
    np.testing.assert_array_equal(batch.plant.qpos, scene.plant.qpos)
    np.testing.assert_array_equal(a["f_hat"], b["f_hat"])


def test_partial_reset_puts_one_vehicle_back_and_leaves_the_others():
    arena = build_arena(2)
    loop = ClosedLoop([SimulationConfig(seed=i) for i in range(2)], plant=arena.plant())
    for _ in range(50):
        loop.step(np.array([1.5, 0.0, 0.0, 0.0]))
    before = loop.plant.qpos[1].copy()
    loop.reset([0])
    np.testing.assert_array_equal(loop.plant.qpos[0, :3], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(loop.plant.qpos[1], before)


def test_the_vehicle_spec_attaches_to_a_scene_of_ones_own():
    scene = mujoco.MjSpec()
    vehicle = vehicle_spec()
    scene.option.timestep, scene.option.integrator = vehicle.option.timestep, vehicle.option.integrator
    frame = scene.worldbody.add_frame(pos=[0.0, 0.0, 2.0])
    frame.attach_body(vehicle.body("quad"), "mine/", "")
    model = scene.compile()
    assert model.joint("mine/root").type == mujoco.mjtJoint.mjJNT_FREE
    assert model.actuator("mine/rotor1").id == 0 and model.sensor("mine/gyro").id >= 0
    np.testing.assert_allclose(model.body("mine/quad").mass + model.body("mine/flywheel").mass, QuadParams().m)


def test_bad_arenas_and_plants_raise_naming_the_field(tmp_path):
    with pytest.raises(ValueError, match="positions must be"):
        build_arena(positions=[(0.0, 1.0)])
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        build_arena(0)
    with pytest.raises(ValueError, match="cannot read the scene"):
        build_arena(1, scene=tmp_path / "missing.xml")
    with pytest.raises(ValueError, match="one gravity"):
        build_arena(2, params=[QuadParams(), QuadParams(g=9.7)])
    arena = build_arena(2)
    with pytest.raises(ValueError, match="no vehicle element"):
        ScenePlant(arena.model, arena.data, prefixes=("drone0/",))
    with pytest.raises(ValueError, match="plant must hold the 3 vehicles"):
        ClosedLoop([SimulationConfig()] * 3, plant=arena.plant())


def test_a_full_reset_clears_a_scene_instability():
    arena = build_arena(2)
    loop = ClosedLoop([SimulationConfig(seed=i) for i in range(2)], plant=arena.plant())
    arena.data.qvel[0] = np.nan  # MuJoCo resets the whole scene on its next step and counts a warning
    loop.step(np.array([1.0, 0.0, 0.0, 0.0]))
    # vehicle 0 went non-finite; MuJoCo may reset the whole scene with it, so the others end with it or fly on
    assert loop.plant.failed()[0] and loop.terminated[0] == "non-finite state"
    assert all(reason in (None, "non-finite state") for reason in loop.terminated[1:])
    loop.reset()
    assert not loop.plant.failed().any() and all(r is None for r in loop.terminated)
    loop.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert loop.active.all()


@pytest.mark.parametrize(("unit", "quarter_turn"), [("degree", "90"), ("radian", f"{np.pi / 2!r}")])
def test_a_users_scene_keeps_its_angle_unit(tmp_path, unit, quarter_turn):
    path = tmp_path / f"{unit}.xml"
    path.write_text(f'<mujoco><compiler angle="{unit}"/><worldbody><geom name="ground" type="plane" size="5 5 0.1"/>'
                    f'<body name="post" pos="2 2 0.5" euler="0 0 {quarter_turn}"><geom type="box" size="0.1 0.2 0.5"/>'
                    "</body></worldbody></mujoco>")  # fmt: skip
    arena = build_arena(1, scene=path)
    np.testing.assert_allclose(arena.model.body("post").quat, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], atol=1e-12)


def test_reset_drops_a_period_begun_and_not_ended():
    loop = ClosedLoop(SimulationConfig())
    loop.begin_period(np.array([1.0, 0.0, 0.0, 0.0]))  # e.g. a step interrupted between its halves
    loop.reset()
    loop.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert loop.k[0] == 1


#: The Crazyflie 2.x in the paper quad's world: the vehicles of one scene share one gravity (its preset has 9.8).
CRAZYFLIE = Airframe.preset("crazyflie2x", g=QuadParams().g)


def test_an_arena_of_a_crazyflie_a_plus_quad_and_a_hexacopter_flies_each_as_alone():
    """Three model layouts in one scene (X quad without flywheel, the paper's plus quad, the Firefly with motor lag):
    one plant and one loop each on the scene's one clock; each vehicle holds its own set-point and flies as it does
    alone in a batch (no contact between them)."""
    configs = [
        SimulationConfig(airframe=CRAZYFLIE, seed=1, sensor_noise_std=(0.0, 1e-3, 1e-3, 2e-3)),
        SimulationConfig(seed=2, faults=preset("paper-1", time_shift=-48.0)),  # faults from 2 s, FTC on
        SimulationConfig(airframe="firefly", seed=3),
    ]
    arena = build_arena(
        positions=[(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (2.0, 0.0, 1.0)], params=[c.plant for c in configs]
    )
    assert arena.groups == ((0,), (1,), (2,))
    with pytest.raises(ValueError, match=r"3 model layouts .* Arena.plants\(\)"):
        arena.plant()
    plants = arena.plants()
    assert [p.n_rotors for p in plants] == [4, 4, 6]
    loops = [ClosedLoop(c, plant=p) for c, p in zip(configs, plants, strict=True)]
    alone = [ClosedLoop(c) for c in configs]
    reference = np.array([[1.2, 0.0, 0.0, 0.3], [0.8, 0.0, 0.0, -0.3], [1.0, 0.0, 0.0, 0.2]])
    for _ in range(400):
        records = arena.step(loops, reference, keep=("thrusts",))
        for loop, r in zip(alone, reference, strict=True):
            loop.step(r)
        assert arena.data.ncon == 0
    assert [r["thrusts"].shape for r in records] == [(1, 4), (1, 4), (1, 6)]
    assert arena.data.time == pytest.approx(4.0)
    for i, (loop, single) in enumerate(zip(loops, alone, strict=True)):
        assert loop.terminated[0] is None
        np.testing.assert_allclose(loop.plant.qpos[0, 2], reference[i, 0], atol=0.01)
        np.testing.assert_allclose(loop.plant.euler[0, 2], reference[i, 3], atol=0.01)
        moved = loop.plant.qpos[0, :3] - arena.positions[i]
        np.testing.assert_allclose(moved, single.plant.qpos[0, :3] - single.plant.home[0], atol=1e-9)
        np.testing.assert_allclose(loop.plant.qpos[0, 3:], single.plant.qpos[0, 3:], atol=1e-9)


def test_in_a_mixed_arena_resetting_one_loop_leaves_the_others_vehicles():
    configs = [SimulationConfig(airframe=CRAZYFLIE), SimulationConfig()]
    arena = build_arena(params=[c.plant for c in configs])
    loops = [ClosedLoop(c, plant=p) for c, p in zip(configs, arena.plants(), strict=True)]
    for _ in range(50):
        arena.step(loops, [[1.5, 0.0, 0.0, 0.0], [1.5, 0.0, 0.0, 0.0]])
    quad = loops[1].plant.qpos.copy()
    loops[0].reset()
    np.testing.assert_array_equal(loops[0].plant.qpos[0, :3], arena.positions[0])
    np.testing.assert_array_equal(loops[1].plant.qpos, quad)
    loops[1].stop(np.array([True]), "stopped by the test")  # a loop whose vehicles stopped: the others fly on
    records = arena.step(loops, [[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    assert records[1] is None and records[0] is not None and loops[0].k[0] == 1
    loops[0].stop(np.array([True]), "stopped by the test")
    with pytest.raises(RuntimeError, match="every vehicle of every loop has stopped"):
        arena.step(loops, [[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])


@pytest.mark.parametrize("airframe", ["crazyflie2x", "firefly"])
def test_an_airframe_in_a_scene_flies_as_in_the_batch_bit_for_bit(airframe):
    """The airframe's vehicle spec has the batch plant's rotor dynamics, and the ScenePlant its motor lag (the
    Firefly's tau_up != tau_down): the same flight, bit for bit."""
    config = SimulationConfig(airframe=airframe, duration=5.0, sensor_noise_std=(0, 1e-3, 1e-3, 2e-3), seed=3)
    batch = ClosedLoop(config)
    scene = ClosedLoop(config, plant=build_arena(1, params=config.plant).plant())
    reference = np.array([1.0, 0.0, 0.0, 0.5])
    for _ in range(300):
        a, b = batch.step(reference), scene.step(reference)
    np.testing.assert_array_equal(batch.plant.qpos, scene.plant.qpos)
    np.testing.assert_array_equal(batch.plant.thrusts, scene.plant.thrusts)
    np.testing.assert_array_equal(a["thrusts"], b["thrusts"])


def test_bad_mixed_arenas_and_scene_steps_raise_naming_the_field():
    with pytest.raises(ValueError, match="one gravity"):
        build_arena(params=[Airframe.preset("crazyflie2x"), QuadParams()])
    with pytest.raises(ValueError, match="QuadParams or Airframes"):
        build_arena(params=[QuadParams(), "firefly"])
    arena = build_arena(params=[CRAZYFLIE, QuadParams()])
    with pytest.raises(ValueError, match=r"mixes QuadParams .* and Airframes"):
        ScenePlant(arena.model, arena.data, list(arena.params), prefixes=arena.prefixes)
    plants = arena.plants()
    with pytest.raises(ValueError, match="each plant once"):
        step_scene([plants[0], plants[0]])
    with pytest.raises(ValueError, match="nstep must be an integer >= 1"):
        step_scene(plants, 0)
    other = build_arena(1)
    with pytest.raises(ValueError, match="share one model and MjData"):
        step_scene([plants[0], other.plant()])
    with pytest.raises(ValueError, match=r"loops\[0\] does not fly a ScenePlant over this arena"):
        arena.step([ClosedLoop(SimulationConfig(), plant=other.plant())], [[1.0, 0.0, 0.0, 0.0]])
