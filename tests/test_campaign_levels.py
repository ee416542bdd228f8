"""Campaigns score controllers at every command level: a user's module commanding virtual accelerations, thrust and
body rates, or rotor thrusts; SB3 policies of any registered env id (``ALGO:PATH@ENV_ID`` or a table's ``env``), fed
the observation their env builds, bit for bit the env's flight; bad entries refused by field."""

from __future__ import annotations

import tomllib

import gymnasium as gym
import numpy as np
import pytest
from hover_controllers import RatesHover, RotorHover
from stable_baselines3 import PPO

import quadsim  # noqa: F401  (registers the env ids)
from quadsim.assets import rotor_fault_policy, shipped_policy
from quadsim.campaigns import parse_campaign, run_campaign
from quadsim.campaigns.controllers import parse_controller
from quadsim.campaigns.policy_controller import EnvPolicyController, load_env_policy
from quadsim.campaigns.runner import chunks_of, run_chunk
from quadsim.envs import ENV_IDS
from quadsim.envs.axis_task import ACTUATOR_CHANNELS
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.params import QuadParams
from quadsim.simulation import FLY_AWAY, SimulationConfig, constant_reference, simulate

TINY = """
name = "levels"
chunk_size = 4

[flight]
duration = 2.0

[axes]
seed = [0]

[[faults]]
kind = "none"

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = "rotor2"
magnitude = 0.7
onset = 1.0
"""


def tiny(controllers: list) -> dict:
    data = tomllib.loads(TINY)
    data["controllers"] = controllers
    return data


# ---------------------------------------------------------------------- a user's controllers, one per level
class AccelHover:
    """Virtual accelerations: a PD on every channel (the Controller protocol)."""

    def reset(self, ids=None):
        pass

    def virtual_acceleration(self, reference, y, *, gyro=None):
        v = 4.0 * (reference - y)
        v[:, 1:] = 30.0 * (reference[:, 1:] - y[:, 1:]) - 10.0 * gyro
        return v


def accel_factory(*, params, control_dt, n):
    return AccelHover()


def rates_factory(*, params, control_dt, n):
    return RatesHover(params.m)


def rotors_factory(*, params, control_dt, n):
    return RotorHover(params)


def not_a_controller(*, params, control_dt, n):
    return object()


def test_a_users_controller_at_each_command_level_is_scored() -> None:
    spec = parse_campaign(
        tiny(["test_campaign_levels:accel_factory", "test_campaign_levels:rates_factory",
              {"name": "rotors", "controller": "test_campaign_levels:rotors_factory", "level": "rotors"}])
    )  # fmt: skip
    assert [c.command_level for c in spec.controllers] == [None, None, "rotors"]
    levels = {}
    for chunk in chunks_of(spec):
        for row in run_chunk(spec, chunk.runs):
            assert row["outcome"] == "survived", row
            levels.setdefault(row["controller"], set()).add(row["command_level"])
            if row["fault_family"] == "none":  # each holds the hover: it commands what it declares, and it flies
                assert row["rmse_after_z"] < 0.05 and row["rmse_after_attitude"] < 0.05
    assert levels == {
        "test_campaign_levels:accel_factory": {"virtual_acceleration"},
        "test_campaign_levels:rates_factory": {"thrust_rates"},
        "rotors": {"rotors"},
    }


def test_a_factory_without_either_protocol_or_off_its_declared_level_is_an_error_row() -> None:
    spec = parse_campaign(
        tiny(["test_campaign_levels:not_a_controller",
              {"name": "liar", "controller": "test_campaign_levels:rates_factory", "level": "rotors"}])
    )  # fmt: skip
    rows = [row for chunk in chunks_of(spec) for row in run_chunk(spec, chunk.runs)]
    assert {row["outcome"] for row in rows} == {"error"}
    broken = [row for row in rows if row["controller"] == "test_campaign_levels:not_a_controller"]
    assert all("Controller protocol" in r["error"] and "CommandController protocol" in r["error"] for r in broken)
    assert all(r["command_level"] == "" for r in broken)  # not known: it never built a controller
    liar = [row for row in rows if row["controller"] == "liar"]
    assert all("level 'rotors' declared" in r["error"] and "'thrust_rates'" in r["error"] for r in liar)
    assert all(r["command_level"] == "rotors" for r in liar)


# ---------------------------------------------------------------------- policies of other env ids
def test_the_shipped_rotor_policy_enters_a_campaign_at_the_rotor_level(tmp_path) -> None:
    entry = "ppo:shipped@QuadFaultRotors-v0"
    spec = parse_campaign(tiny([entry]))
    (c,) = spec.controllers
    assert (c.kind, c.algo, c.env, c.command_level) == ("env_policy", "ppo", "QuadFaultRotors-v0", "rotors")
    assert c.policy == str(rotor_fault_policy())
    assert (c.observer, c.ftc) == (True, False)  # the env's: the policy sees the observer's estimates, no FTC
    assert c.fingerprint()["env"] == "QuadFaultRotors-v0" and c.fingerprint()["command_level"] == "rotors"
    (chunk,) = chunks_of(spec)  # both runs in one batch
    rows = run_chunk(spec, chunk.runs)
    assert [r["command_level"] for r in rows] == ["rotors", "rotors"]
    assert [r["outcome"] for r in rows] == ["survived", "survived"]  # through a 30 % loss of rotor 2
    # the same numbers whatever the chunking (the policy sees one vehicle a call)
    alone = run_campaign(parse_campaign({**tiny([entry]), "chunk_size": 1}), tmp_path / "one", workers=1,
                         progress=False).table.to_pylist()  # fmt: skip
    for row, single in zip(rows, alone, strict=True):
        assert all(row[k] == v or (v != v and row[k] != row[k]) for k, v in single.items()), (row, single)


@pytest.fixture(scope="module")
def track_policy(tmp_path_factory):
    """An untrained PPO of QuadFaultTrack-v0 (thrust and body rates, the figure-eight), saved: its flights are
    the env's whatever its weights."""
    env = gym.make("QuadFaultTrack-v0")
    path = tmp_path_factory.mktemp("policy") / "track_ppo.zip"
    PPO("MlpPolicy", env, seed=0, device="cpu").save(path)
    return path


def test_a_policy_of_another_env_id_from_a_table(track_policy) -> None:
    spec = parse_campaign(tiny([{"name": "track", "controller": f"ppo:{track_policy}", "env": "QuadFaultTrack-v0",
                                 "ftc": False, "observer": True}]))  # fmt: skip
    (c,) = spec.controllers
    assert (c.env, c.command_level, c.observer, c.ftc) == ("QuadFaultTrack-v0", "thrust_rates", True, False)
    rows = [row for chunk in chunks_of(spec) for row in run_chunk(spec, chunk.runs)]
    assert [r["command_level"] for r in rows] == ["thrust_rates", "thrust_rates"]
    assert all(r["outcome"] != "error" for r in rows)


def test_the_one_axis_entries_keep_their_digests() -> None:
    """The fingerprint holds env and command_level only off the one-axis defaults: earlier campaigns' digests stand."""
    for entry in ("pid+ftc", "ddpg:shipped+ftc", "ddpg:shipped@QuadFault-v0+ftc"):
        fingerprint = parse_controller(entry).fingerprint()
        assert "env" not in fingerprint and "command_level" not in fingerprint
    assert parse_controller("ddpg:shipped@QuadFault-v0").kind == parse_controller("ddpg:shipped").kind == "policy"


def test_a_policy_path_without_env_takes_the_env_of_its_json() -> None:
    rotors = parse_controller(f"ppo:{rotor_fault_policy()}")  # rotors_ppo.json beside it: QuadFaultRotors-v0
    assert (rotors.kind, rotors.env, rotors.command_level) == ("env_policy", "QuadFaultRotors-v0", "rotors")
    yaw = parse_controller(f"sac:{shipped_policy('sac')}")  # no env_id beside it: the one-axis QuadFault-v0
    assert (yaw.kind, yaw.env, yaw.command_level) == ("policy", None, "virtual_acceleration")


# ---------------------------------------------------------------------- bit for bit: the adapter flies as the env
def env_thrusts(env_id: str, model, faults: FaultSchedule, steps: int, **kwargs) -> tuple[np.ndarray, object]:
    """The rotor thrusts of every control period of ``steps`` agent steps of ``env_id`` (deterministic policy)."""
    env = gym.make(env_id, faults=faults, **kwargs)
    obs, _ = env.reset(seed=3)
    task = env.unwrapped.task
    thrusts = []
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=True)
        task.begin_step(np.asarray(action).reshape(1, -1))
        for _ in range(task.control_periods):
            task.run_period()
            thrusts.append(task.loop.plant.ctrl[0, : task.n_rotors].copy())
        obs = task.end_step()[0][0]
    return np.array(thrusts), task.loop.configs[0]


@pytest.mark.parametrize(
    ("env_id", "airframe", "steps"),
    [("QuadFaultRotors-v0", None, 250), ("QuadFaultTrack-v0", None, 60), ("QuadFaultTrack-v0", "crazyflie2x", 60)],
)
def test_the_adapter_flies_the_envs_flight_bit_for_bit(env_id, airframe, steps, track_policy) -> None:
    """The same policy, faults and vehicle in the env and through the adapter in simulate: the same thrusts."""
    if env_id == "QuadFaultRotors-v0":
        model = load_env_policy(rotor_fault_policy(), algo="ppo")
    else:
        model = load_env_policy(track_policy, algo="ppo")
    faults = FaultSchedule(
        [FaultSpec(kind="loss_of_effectiveness", target="rotor2", onset=1.0, effectiveness=0.65)], seed=0
    )
    expected, env_config = env_thrusts(env_id, model, faults, steps, **({} if airframe is None else
                                                                         {"airframe": airframe}))  # fmt: skip
    settings = ENV_IDS[env_id]
    design = env_config.design
    vehicle = {"params": design} if isinstance(design, QuadParams) else {"airframe": design}
    config = SimulationConfig(
        **vehicle, duration=steps * settings["agent_dt"], control_dt=0.01, observer=True,
        ftc=settings.get("ftc", True), observer_channels=ACTUATOR_CHANNELS, faults=faults, fly_away=FLY_AWAY,
    )  # fmt: skip
    controller = EnvPolicyController(model, env_id=env_id, design=design, control_dt=0.01)
    flown = simulate(config, constant_reference(1.0, 0.0, 0.0, 0.0), controller=controller, record=("thrusts",))
    assert flown.thrusts.shape == expected.shape
    assert np.array_equal(flown.thrusts, expected)
    assert np.ptp(expected, axis=0).max() > 0.05 * expected.mean()  # the thrusts move: not a comparison of constants


# ---------------------------------------------------------------------- bad entries
@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("ppo:shipped@QuadFaultRotor-v0", "env: must be one of"),
        ({"name": "x", "controller": "ppo:shipped", "env": "Nope-v0"}, "env: must be one of"),
        ("a2c:shipped@QuadFaultRotors-v0", r"algo: 'a2c' of .* is not one of \['ppo', 'sac', 'td3', 'ddpg'\]"),
        ("ppo:shipped", "name the env id"),
        ("ppo:shipped@QuadFault-v0", "a policy of QuadFault-v0 is one of"),
        ("sac:shipped@QuadFaultRotors-v0", "ships no sac policy of QuadFaultRotors-v0; shipped: "),
        ({"name": "x", "controller": "mypkg:make", "level": "torques"}, "level: must be one of"),
        ({"name": "x", "controller": "ppo:shipped@QuadFaultRotors-v0", "level": "rotors"}, "level: declares"),
        ({"name": "x", "controller": "mypkg:make", "env": "QuadFaultRotors-v0"}, "algo: 'mypkg'"),
        ({"name": "x", "controller": "pid", "env": "QuadFaultRotors-v0"}, "env: names the env id of a policy"),
        ({"name": "x", "controller": "ppo:shipped@QuadFaultRotors-v0", "env": "QuadFaultRotors-v0"}, "given twice"),
    ],
)
def test_bad_entries_are_refused_by_field(entry, message) -> None:
    with pytest.raises(ValueError, match=message):
        parse_controller(entry)


def test_a_policy_whose_spaces_are_not_its_envs_is_refused(track_policy) -> None:
    model = load_env_policy(track_policy, algo="ppo")
    with pytest.raises(ValueError, match=r"observation shape \(22,\) .* QuadFaultRotors-v0 .* \(26,\)"):
        EnvPolicyController(model, env_id="QuadFaultRotors-v0")
    with pytest.raises(ValueError, match="commands virtual accelerations"):
        EnvPolicyController(model, env_id="QuadFault-v0")
    with pytest.raises(ValueError, match="control_dt: the policy of QuadFaultTrack-v0 was trained at"):
        EnvPolicyController(model, env_id="QuadFaultTrack-v0", control_dt=0.005)
    with pytest.raises(ValueError, match="not a sac one"):
        load_env_policy(track_policy, algo="sac")
