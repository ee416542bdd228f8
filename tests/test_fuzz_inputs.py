"""Fuzzed inputs: every input either builds a valid object or raises ValueError naming the field and what is allowed.

Inputs: scenario TOML files, campaign specs, fault specs, fault distributions, QuadParams fields, QuadFault-v0
keyword arguments, actions and reset options, and CLI arguments. No other exception type may escape, and nothing
non-finite may leave the env, even under the most extreme valid faults (rotor off, stuck at the limits, sensor noise
at the observation bound). Counterexamples found by fuzzing are kept as explicit ``@example``s.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from quadsim.campaigns.spec import AXES as CAMPAIGN_AXES
from quadsim.campaigns.spec import parse_campaign
from quadsim.envs.axis_task import OBSERVATION_BOUND
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.faults import Channel, FaultKind, FaultSchedule, FaultSpec
from quadsim.faults.sampling import FaultDistribution
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop
from quadsim.simulation.scenario import load_scenario

from hypothesis_profiles import examples

CHANNELS = [c.value for c in Channel]
KINDS = [k.value for k in FaultKind]
PARAM_FIELDS = [f.name for f in dataclasses.fields(QuadParams)]
FAULT_FIELDS = [f.name for f in dataclasses.fields(FaultSpec)]
#: Words of a message that says what is allowed.
ALLOWED = re.compile(
    r"allowed|must|expected|needs?|required|unknown|give |more than|shorter|not both|no policy file|already|repeats"
)

# ---------------------------------------------------------------------- value strategies
#: Anything TOML can hold, small: the junk a user can type in a file.
toml_scalar = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet="abcxyzT_:.0123", max_size=6),
)
toml_junk = st.one_of(
    toml_scalar,
    st.lists(toml_scalar, max_size=3),
    st.dictionaries(st.sampled_from(["a", "kind", "t"]), toml_scalar, max_size=2),
)
#: Anything Python can pass: None, complex, objects, numpy scalars and arrays as well.
py_junk = st.one_of(
    toml_junk,
    st.none(),
    st.complex_numbers(allow_nan=True, allow_infinity=True),
    st.builds(object),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
    st.lists(st.floats(-5, 5), min_size=0, max_size=5).map(np.array),
)


def number(lo: float, hi: float) -> st.SearchStrategy:
    """A plausible number (often valid) or junk."""
    return st.one_of(st.floats(lo, hi), st.integers(math.floor(lo), math.ceil(hi)), toml_junk)


def maybe(keys: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """A table with any subset of ``keys``, sometimes an unknown key too."""
    return st.fixed_dictionaries({}, optional={**keys, "bogus": toml_scalar})


def key_path_of(message: str) -> str:
    """The key path an error message starts with: ``faults.list[0].onset: ...`` -> ``faults.list[0].onset``."""
    return re.split(r"[: ]", message, maxsplit=1)[0]


def assert_names_a_key(message: str, document: dict, required: tuple[str, ...] = ()) -> None:
    """The message starts with a key path of the document (its first key is one of the document's, a required key
    or a whole-document error) and says what is allowed."""
    path = key_path_of(message)
    head = re.split(r"[.\[]", path, maxsplit=1)[0]
    assert head in document or head in (*required, "runs", "the"), (message, sorted(document))
    assert ALLOWED.search(message), message


# ---------------------------------------------------------------------- TOML text
def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_document(data: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in data.items())


# ---------------------------------------------------------------------- scenario files
fault_table = maybe(
    {
        "target": st.one_of(st.sampled_from(CHANNELS), toml_junk),
        "kind": st.one_of(st.sampled_from(KINDS), toml_junk),
        "onset": number(0, 2),
        "end": number(0, 4),
        "alpha": number(0, 2),
        "beta": number(-3, 3),
        "value": number(-5, 5),
        "rate": number(-1, 1),
        "sigma": number(0, 1),
        "period": number(0, 1),
        "duty": number(0, 1),
        "effectiveness": number(0, 1),
        "delay": number(0, 0.1),
    }
)
wind_table = st.one_of(
    st.fixed_dictionaries({"kind": st.just("constant"), "velocity": st.one_of(st.lists(number(-5, 5), max_size=4))}),
    st.fixed_dictionaries(
        {"kind": st.just("dryden")}, optional={"wind_speed_6m": number(0, 10), "altitude": number(0, 10)}
    ),
    st.fixed_dictionaries(
        {"kind": st.sampled_from(["gust", "none", "breeze"])},
        optional={"amplitude": st.lists(number(-3, 3), max_size=3), "onset": number(0, 2), "duration": number(0, 2)},
    ),
    toml_scalar,
)
scenario_document = maybe(
    {
        "name": st.one_of(st.just("fuzz"), toml_scalar),
        "seed": number(-2, 5),
        "vehicle": maybe(
            {
                "preset": st.one_of(st.sampled_from(["paper", "luukkonen", "heavy"]), toml_scalar),
                "overrides": st.dictionaries(st.sampled_from([*PARAM_FIELDS, "mass"]), number(0, 2), max_size=2),
            }
        ),
        "timing": maybe(
            {
                "duration": number(0, 30),
                "physics_dt": st.one_of(st.sampled_from([0.01, 0.005, 0.001, 1e-12]), toml_scalar),
                "control_dt": st.one_of(st.sampled_from([0.01, 0.02, 0.003]), toml_scalar),
            }
        ),
        "reference": maybe(
            {
                "z": number(-1, 3),
                "psi": number(-4, 4),
                "steps": st.lists(maybe({"t": number(0, 5), "psi": number(-1, 1), "z": number(0, 2)}), max_size=2),
            }
        ),
        "faults": st.one_of(
            maybe({"preset": st.sampled_from(["paper-1", "paper-3", "paper-9"]), "time_shift": number(-60, 5)}),
            maybe({"list": st.lists(st.one_of(fault_table, toml_scalar), max_size=2), "time_shift": number(-1, 1)}),
        ),
        "disturbances": maybe(
            {
                "wind": st.one_of(wind_table, st.lists(wind_table, max_size=2)),
                "sensor_noise_std": st.one_of(
                    st.just("default"), st.lists(number(0, 0.05), min_size=3, max_size=5), toml_scalar
                ),
            }
        ),
        "controller": maybe({"psi": st.one_of(st.sampled_from(["pid", "ddpg:", "ddpg:no-such.zip", "lqr"]))}),
        "sensors": maybe(
            {
                "extra": st.one_of(st.lists(st.sampled_from(["x", "y", "z_baro", "psi_mag", "gps"]), max_size=3)),
                "noise_std": st.one_of(
                    st.just("default"), st.dictionaries(st.sampled_from(["x", "y", "q"]), number(0, 1))
                ),
            }
        ),
        "observer": maybe(
            {
                "enabled": st.one_of(st.booleans(), toml_scalar),
                "channels": st.lists(st.one_of(st.sampled_from(CHANNELS), toml_scalar), max_size=2),
                "model": st.one_of(st.sampled_from(["paper", "full", "huge"]), toml_scalar),
                "method": st.one_of(st.sampled_from(["place", "lqr", "kalman", "guess"]), toml_scalar),
            }
        ),
        "ftc": maybe({"enabled": st.one_of(st.booleans(), toml_scalar)}),
    }
)


@settings(max_examples=examples(150), suppress_health_check=[HealthCheck.too_slow])
@given(document=scenario_document)
@example(document={"faults": {"list": [{"target": "T", "onset": [1]}]}})  # float([1]): TypeError
@example(document={"faults": {"list": [{"target": "T", "end": "soon"}]}})  # ValueError without the key path
@example(document={"disturbances": {"sensor_noise_std": 5}})  # tuple(5): TypeError
@example(document={"disturbances": {"sensor_noise_std": True}})
@example(document={"reference": {"z": math.nan}})  # was accepted: a NaN set-point
@example(document={"reference": {"steps": [{"t": math.nan, "psi": 0.1}]}})  # was accepted
@example(document={"seed": -1})  # was accepted; default_rng(-1) raised later, in the loop
@example(document={"timing": {"physics_dt": 1e-12}})  # was accepted: 1e10 physics steps per control period
@example(document={"timing": {"duration": 1e300}})  # was accepted: an allocation of 1e302 periods
@example(document={"observer": {"channels": [1]}})  # was accepted; failed later in the loop
@example(document={"faults": {"preset": "paper-1", "time_shift": -1e9}})  # error named no key
@example(document={"observer": {"enabled": False}})  # named SimulationConfig.ftc, not the key
def test_scenario_file_builds_or_names_the_key(document: dict) -> None:
    """A fuzzed scenario file loads as a Scenario whose loop flies, or raises ValueError naming the file, the key
    path and what is allowed."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.toml"
        path.write_text(toml_document(document))
        try:
            scenario = load_scenario(path)
        except ValueError as exc:
            message = str(exc)
            assert message.startswith(f"{path}: "), message
            assert_names_a_key(message.removeprefix(f"{path}: "), document)
            event("rejected")
            return
    event("valid scenario")
    config = scenario.config
    assert all(math.isfinite(v) for v in (config.duration, config.physics_dt, config.control_dt))
    assert all(np.isfinite(r).all() for _, r in scenario.reference_steps)
    if scenario.policy_axis is not None:
        return
    try:  # the fault channels' observability is checked when the observer is designed
        loop = ClosedLoop(config, nthread=1)
    except ValueError as exc:
        assert "observer_channels" in str(exc) or "estimat" in str(exc), exc
        return
    reference = scenario.reference()
    for _ in range(3):
        loop.step(reference(float(loop.t[0])), keep=())
    assert loop.k[0] == 3 or loop.terminated[0] is not None


# ---------------------------------------------------------------------- campaign specs
block = maybe(
    {
        "name": st.one_of(st.just("fam"), toml_scalar),
        "kind": st.one_of(st.sampled_from([*KINDS, "none", "meltdown"]), toml_scalar),
        "target": st.one_of(st.sampled_from(CHANNELS), st.lists(st.sampled_from(CHANNELS), max_size=3), toml_junk),
        "magnitude": st.one_of(
            number(-1, 1),
            st.lists(number(0, 1), max_size=3),
            st.fixed_dictionaries({"low": number(0, 1), "high": number(0, 1)}),
        ),
        "magnitude_is": st.one_of(st.sampled_from(["alpha", "beta", "loss", "size"]), toml_scalar),
        "onset": st.one_of(number(0, 10), st.lists(number(-1, 10), max_size=2)),
        "duration": number(0, 5),
        "samples": st.one_of(st.integers(-2, 4), st.just(10**9)),
        "alpha": number(0, 2),
    }
)
axis_value = st.one_of(
    number(-1, 1),
    st.lists(number(-1, 1), max_size=3),
    st.fixed_dictionaries({"low": number(-1, 1), "high": number(-1, 1)}),
)
campaign_document = maybe(
    {
        "version": st.one_of(st.just("1"), toml_scalar),
        "controllers": st.one_of(
            st.lists(
                st.sampled_from(["pid", "pid+ftc", "pid+observer", "pid+magic", "lqr", "ddpg:", "ddpg:nope.zip"]),
                max_size=3,
            ),
            toml_scalar,
        ),
        "chunk_size": st.one_of(st.integers(-1, 5000), toml_scalar),
        "flight": maybe(
            {
                "duration": number(0, 30),
                "control_dt": number(0, 0.05),
                "physics_dt": number(0, 0.05),
                "fly_away": number(-1, 60),
                "preset": st.sampled_from(["paper", "nope"]),
                "overrides": st.dictionaries(st.sampled_from(PARAM_FIELDS), number(0, 1), max_size=1),
                "reference": maybe({"z": number(-1, 2), "psi": st.one_of(st.just(math.nan), number(-1, 1))}),
            }
        ),
        "sampling": maybe({"method": st.sampled_from(["latin_hypercube", "uniform", "sobol"]), "seed": number(-3, 3)}),
        "metrics": maybe(
            {
                "band": maybe({"z": number(-1, 1), "psi": number(0, 1)}),
                "detection": st.dictionaries(st.sampled_from(["T", "psi", "q"]), number(-1, 1), max_size=2),
                "detection_window": number(-1, 100),
                "settle": number(-1, 5),
            }
        ),
        "axes": st.fixed_dictionaries(
            {},
            optional={
                **{name: axis_value for name in CAMPAIGN_AXES},
                "samples": st.integers(-1, 3),
                "bogus": axis_value,
            },
        ),
        "faults": st.one_of(st.lists(st.one_of(block, toml_scalar), max_size=2), toml_scalar),
    }
)


@settings(max_examples=examples(150), suppress_health_check=[HealthCheck.too_slow])
@given(document=campaign_document, named=st.booleans())
@example(document={"axes": {"seed": [0.0, 0.0]}}, named=True)  # identical runs: named by their index
@example(document={"axes": {"vehicle.mass": {"low": 0.0, "high": 0.0}}}, named=True)  # "need samples"
@example(document={"flight": {"control_dt": 0.03125}}, named=True)  # accepted; SimulationConfig raised per run
@example(document={"flight": {"reference": {"psi": math.nan}}}, named=True)  # was accepted: a NaN set-point
@example(document={"sampling": {"seed": -1}}, named=True)  # SeedSequence's error, no key path
@example(document={"axes": {"vehicle.mass": {"low": 0.0, "high": 0.1}, "samples": 10**9}}, named=True)  # no hang
def test_campaign_spec_builds_or_names_the_key(document: dict, named: bool) -> None:
    """A fuzzed campaign spec parses into runs whose configs build, or raises ValueError naming the key path."""
    if named:
        document = {"name": "fuzz", **document}
    try:
        spec = parse_campaign(document)
    except ValueError as exc:
        assert_names_a_key(str(exc), document, required=("name",))
        event("rejected")
        return
    event(f"valid campaign ({min(len(spec.runs), 10)} runs or more)" if len(spec.runs) >= 10 else "valid campaign")
    assert spec.runs and 1 <= spec.chunk_size <= 4096
    assert all(math.isfinite(v) for v in spec.reference)
    for run in spec.runs[:3]:
        config = spec.config(run)
        assert math.isfinite(config.duration) and config.duration >= config.control_dt


# ---------------------------------------------------------------------- fault specs and distributions
@settings(max_examples=examples(200))
@given(fields=st.dictionaries(st.sampled_from(FAULT_FIELDS[1:]), st.one_of(number(-2, 70), py_junk), max_size=4),
       target=st.one_of(st.sampled_from(CHANNELS), py_junk))  # fmt: skip
@example(fields={"alpha": 1e308}, target="T")  # was accepted: alpha u = inf reached the env's info
@example(fields={"kind": "stuck", "value": -1e300}, target="rotor1")  # was accepted
def test_fault_spec_builds_or_names_the_field(fields: dict, target: Any) -> None:
    """A FaultSpec is built with every parameter finite and in its range (:data:`FAULT_RANGES`), or raises
    ValueError naming the field; a number out of range is refused with the range it must lie in."""
    try:
        spec = FaultSpec(target=target, **fields)
    except ValueError as exc:
        names = re.findall(r"FaultSpec\.(\w+)", str(exc))
        assert names and names[0] in {"target", "kind", *fields}, exc
        assert ALLOWED.search(str(exc)) or "lie in" in str(exc) or "real number" in str(exc), exc
        out_of_range = re.match(r"FaultSpec\.(\w+) must lie in (.+), got ", str(exc))
        if out_of_range:
            assert out_of_range.group(2) == FAULT_RANGES[out_of_range.group(1)], exc
        return
    for name, (lo, hi) in FAULT_BOUNDS.items():
        value = getattr(spec, name)
        if name == "value" and value is None:  # hold the nominal value
            continue
        assert math.isfinite(value) and lo <= value <= hi, (name, value)
    assert spec.period > 0 and spec.duty > 0
    assert isinstance(spec.is_active(spec.onset), bool)


#: The range of each numeric FaultSpec field, as its error message gives it, and as numbers.
FAULT_RANGES = {
    "onset": "[0, inf]", "alpha": "[0, 1000]", "beta": "[-1e+06, 1e+06]", "value": "[-1e+06, 1e+06]",
    "rate": "[-1e+06, 1e+06]", "sigma": "[0, 1e+06]", "period": "(0, inf]", "duty": "(0, 1]",
    "effectiveness": "[0, 1]", "delay": "[0, 60]",
}  # fmt: skip
FAULT_BOUNDS = {
    "onset": (0.0, math.inf), "alpha": (0.0, 1e3), "beta": (-1e6, 1e6), "value": (-1e6, 1e6), "rate": (-1e6, 1e6),
    "sigma": (0.0, 1e6), "period": (0.0, math.inf), "duty": (0.0, 1.0), "effectiveness": (0.0, 1.0),
    "delay": (0.0, 60.0),
}  # fmt: skip


@pytest.mark.parametrize(
    ("target", "kind", "field", "value"),
    [
        ("rotor1", "stuck", "value", -1e300),  # the fuzzer's counterexample: was accepted
        ("T", "stuck", "value", 1.5e6),
        ("T", "bias_gain", "alpha", 1e308),
        ("T", "bias_gain", "alpha", -0.1),
        ("T", "bias_gain", "beta", -2e6),
        ("T", "drift", "rate", 1e7),
        ("phi", "noise", "sigma", -1e-3),
        ("T", "intermittent", "period", 0.0),
        ("T", "intermittent", "duty", 1.5),
        ("rotor2", "loss_of_effectiveness", "effectiveness", 1.01),
        ("z", "delay", "delay", 61.0),
        ("T", "bias_gain", "onset", -1.0),
    ],
)
def test_fault_spec_out_of_range_names_the_field_and_its_range(target, kind, field, value):
    with pytest.raises(ValueError, match=rf"^FaultSpec\.{field} must lie in {re.escape(FAULT_RANGES[field])}, got "):
        FaultSpec(target=target, kind=kind, **{field: value})


@settings(max_examples=examples(150))
@given(
    kwargs=st.fixed_dictionaries(
        {},
        optional={
            "channels": st.one_of(st.lists(st.sampled_from(CHANNELS), max_size=5), py_junk),
            "probability": st.one_of(st.floats(0, 1), py_junk),
            "max_faults": st.one_of(st.integers(-1, 5), py_junk),
            "alpha": st.one_of(st.tuples(st.floats(0, 2), st.floats(0, 2)), py_junk),
            "beta_fraction": st.one_of(st.floats(0, 1e308), py_junk),
            "onset": st.one_of(st.tuples(st.floats(0, 100), st.floats(0, 1e308)), py_junk),
        },
    ),
    seed=st.integers(0, 2**32),
)
@example(kwargs={"probability": "0.5"}, seed=0)  # '<=' between float and str: TypeError
@example(kwargs={"alpha": 5}, seed=0)  # cannot unpack: TypeError
@example(kwargs={"beta_fraction": "x"}, seed=0)  # np.isfinite('x'): TypeError
@example(kwargs={"max_faults": 1.5}, seed=0)  # was accepted
@example(kwargs={"beta_fraction": 1e308, "probability": 1.0}, seed=0)  # OverflowError in sample()
@example(kwargs={"channels": ["T", "T"], "max_faults": 2, "probability": 1.0}, seed=0)  # two faults on one channel
@example(kwargs={"beta_fraction": -0.0, "probability": 1.0}, seed=0)  # sample(): uniform(-0.0, 0.0) raised
def test_fault_distribution_builds_and_samples_or_names_the_field(kwargs: dict, seed: int) -> None:
    """A FaultDistribution either raises ValueError naming its field, or every draw is a valid schedule."""
    try:
        dist = FaultDistribution(**kwargs)
    except ValueError as exc:
        field = re.match(r"FaultDistribution\.(\w+)", str(exc))
        # max_faults is bounded by the number of channels given
        assert field and field.group(1) in {*kwargs, "max_faults" if "channels" in kwargs else ""}, exc
        event("rejected")
        return
    event("valid distribution")
    rng = np.random.default_rng(seed)
    for _ in range(5):
        schedule = dist.sample(rng)
        assert isinstance(schedule, FaultSchedule) and len(schedule.faults) <= dist.max_faults


@settings(max_examples=examples(200))
@given(changes=st.dictionaries(st.sampled_from(PARAM_FIELDS), st.one_of(st.floats(), st.floats(1e-9, 2), py_junk),
                               max_size=3))  # fmt: skip
@example(changes={"omega_max": 1.3407807929942597e154})  # was accepted: thrust_max raised OverflowError
@example(changes={"b": 1e308, "k": 1e-300})  # b / k = inf
def test_quad_params_build_or_name_the_field(changes: dict) -> None:
    try:
        params = QuadParams.preset("paper", **changes)
    except ValueError as exc:
        field = re.match(r"QuadParams\.(\w+)", str(exc))
        # cross-field checks name the field of the bound they protect: omega_max (hover speed), Ir (flywheel),
        # or the field of a derived quantity that overflows (thrust_max = k omega_max^2, b / k, m g)
        assert field and field.group(1) in {*changes, "omega_max", "omega_min", "Ir", "b", "m"}, exc
        assert re.search(r"must (be|exceed|keep)", str(exc)), exc
        return
    assert params.hover_omega < params.omega_max and math.isfinite(params.thrust_max)
    assert all(math.isfinite(getattr(params, f)) for f in PARAM_FIELDS)


# ---------------------------------------------------------------------- the env
ENV_KWARGS = {
    "axis": st.one_of(st.sampled_from(["z", "phi", "theta", "psi", "x"]), py_junk),
    "reward": st.one_of(st.sampled_from(["paper", "dense", "sparse"]), py_junk),
    "agent_dt": st.one_of(st.sampled_from([0.1, 0.05, 0.015, 1e3]), py_junk),
    "control_dt": st.one_of(st.sampled_from([0.01, 0.005]), py_junk),
    "physics_dt": st.one_of(st.sampled_from([0.01, 0.005, 1e-12]), py_junk),
    "episode_steps": st.one_of(st.integers(-1, 5), py_junk),
    "setpoint_range": st.one_of(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), py_junk),
    "sensor_noise_std": st.one_of(st.tuples(*[st.floats(0, 1)] * 4), py_junk),
    "tolerance": st.one_of(st.floats(0, 1), py_junk),
    "integral_limit": st.one_of(st.floats(0, 1e40), py_junk),
    "observer": st.one_of(st.booleans(), py_junk),
    "ftc": st.one_of(st.booleans(), py_junk),
    "faults": st.one_of(st.sampled_from([None, "paper-1", "paper-4"]), py_junk),
    "params": st.one_of(st.none(), st.just(QuadParams.preset("luukkonen")), py_junk),
    "wind": st.one_of(st.none(), wind_table),
    "sensors": st.one_of(st.just(("z", "phi", "theta", "psi", "x", "y")), py_junk),
    "observer_model": st.one_of(st.sampled_from(["paper", "full"]), py_junk),
}
#: The keyword a cross-field error names when only its partner was passed: ftc=True (the default) needs observer.
PARTNERS = {"ftc": {"observer"}, "control_dt": {"agent_dt", "physics_dt"}, "physics_dt": {"control_dt"}}


def named_keyword(message: str) -> str | None:
    """The keyword an env error names first: ``QuadFaultEnv: NAME ...``, ``QuadFaultEnv: NAME.key: ...`` (a wind
    table) or ``SimulationConfig.NAME ...`` (a keyword passed on to the loop's config)."""
    match = re.match(r"(?:QuadFaultEnv: |SimulationConfig\.)(\w+)", message)
    return match.group(1) if match else None


def assert_names_the_keyword(message: str, kwargs: dict) -> None:
    """The message names a keyword that was passed (or the partner of a cross-field check) and what is allowed."""
    name = named_keyword(message)
    assert name is not None and (name in kwargs or PARTNERS.get(name, set()) & set(kwargs)), (message, sorted(kwargs))
    assert ALLOWED.search(message) or "one of" in message, message


def finite_everywhere(value: Any) -> bool:
    """Whether every number in a (nested) observation, reward or info is finite."""
    if isinstance(value, dict):
        return all(finite_everywhere(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(finite_everywhere(v) for v in value)
    if isinstance(value, np.ndarray | float | int | np.floating):
        return bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
    return True  # strings, None, bools


@settings(max_examples=examples(60), suppress_health_check=[HealthCheck.too_slow])
@given(kwargs=st.fixed_dictionaries({}, optional=ENV_KWARGS), actions=st.lists(st.floats(-3, 3), max_size=3))
@example(kwargs={"tolerance": "0.01"}, actions=[])  # np.isfinite('0.01'): TypeError
@example(kwargs={"integral_limit": None}, actions=[])  # TypeError
@example(kwargs={"setpoint_range": "ab"}, actions=[])  # TypeError
@example(kwargs={"sensor_noise_std": 5}, actions=[])  # TypeError
@example(kwargs={"params": "paper"}, actions=[])  # AttributeError
@example(kwargs={"sensors": 5}, actions=[])  # TypeError
@example(kwargs={"episode_steps": True}, actions=[])  # was accepted as 1
@example(kwargs={"physics_dt": 1e-12}, actions=[])  # was accepted: 1e10 physics steps per period
@example(kwargs={"integral_limit": 1e39}, actions=[])  # float32 observation bound: inf
def test_env_keywords_build_or_name_the_keyword(kwargs: dict, actions: list[float]) -> None:
    """QuadFault-v0 keyword arguments: an env whose observations, rewards and infos are finite and inside the
    observation space, or a ValueError naming the keyword."""
    try:
        env = QuadFaultEnv(**kwargs)
    except ValueError as exc:
        assert_names_the_keyword(str(exc), kwargs)
        event("rejected")
        return
    event("valid env")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and finite_everywhere(info)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        assert env.observation_space.contains(obs), obs
        assert finite_everywhere([obs, reward, info]), info
        if terminated or truncated:
            break
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tolerance": 0.0}, "QuadFaultEnv: tolerance must be a finite number > 0, got 0.0"),
        ({"tolerance": "0.01"}, "QuadFaultEnv: tolerance must be a finite number > 0, got '0.01'"),
        ({"integral_limit": 1e39}, "QuadFaultEnv: integral_limit must be <= 1e+09, got 1e+39"),
        ({"integral_limit": None}, "QuadFaultEnv: integral_limit must be a finite number > 0, got None"),
        ({"episode_steps": 0}, "QuadFaultEnv: episode_steps must be an integer >= 1, got 0"),
        ({"episode_steps": True}, "QuadFaultEnv: episode_steps must be an integer >= 1, got True"),
        ({"agent_dt": -0.1}, "QuadFaultEnv: agent_dt must be a finite number > 0 s, got -0.1"),
        ({"agent_dt": 0.015}, "QuadFaultEnv: agent_dt (0.015) must be a positive multiple of control_dt (0.01), at "
                              "most 10000 times it"),
        ({"control_dt": float("nan")}, "QuadFaultEnv: control_dt must be a finite number > 0 s, got nan"),
        ({"physics_dt": 1e-12}, "QuadFaultEnv: physics_dt must be >= control_dt / 10000 = 1e-06 s, got 1e-12"),
        ({"target_range": 30.0}, "QuadFaultEnv: target_range must be a number in (0, 25] m, got 30.0"),
        ({"period": 0.0}, "QuadFaultEnv: period must be a finite number > 0 s, got 0.0"),
        ({"success_band": -1.0}, "QuadFaultEnv: success_band must be a finite number > 0 or None, got -1.0"),
        ({"setpoint_range": (2.0, 1.0)}, "QuadFaultEnv: setpoint_range must be finite (low, high) with low <= high"),
        ({"sensor_noise_std": 5}, "QuadFaultEnv: sensor_noise_std must be 4 numbers >= 0 (m, rad) on [z, phi, "
                                  "theta, psi], got 5"),
        ({"sensor_noise_std": (0, 0, -1, 0)}, "SimulationConfig.sensor_noise_std must be 4 numbers >= 0"),
        ({"axis": "x"}, "QuadFaultEnv: axis must be one of ('z', 'phi', 'theta', 'psi'), got 'x'"),
        ({"reward": "sparse"}, "QuadFaultEnv: reward must be one of ('paper', 'dense')"),
        ({"observer_model": "huge"}, "SimulationConfig.observer_model must be one of ['paper', 'full']"),
        ({"observer": False}, "SimulationConfig.ftc needs observer=True"),
        ({"params": "paper"}, "QuadFaultEnv: params must be a QuadParams or None, got str"),
        ({"wind": {"kind": "breeze"}}, "QuadFaultEnv: wind.kind: unknown kind 'breeze'; allowed: "),
        ({"faults": 5}, "QuadFaultEnv: faults must be None, a preset name, a FaultSchedule"),
    ],
)  # fmt: skip
def test_env_keyword_errors_name_the_keyword_and_its_range(kwargs: dict, message: str) -> None:
    """Each keyword's error names the keyword and the range (or the choices) the code allows."""
    with pytest.raises(ValueError) as exc:
        QuadFaultEnv(**kwargs)
    assert str(exc.value).startswith(message), exc.value
    assert_names_the_keyword(str(exc.value), kwargs)


def test_env_faults_error_names_faults() -> None:
    with pytest.raises(ValueError, match=r"^QuadFaultEnv: faults='paper-9': .*paper-1"):  # and the known presets
        QuadFaultEnv(faults="paper-9")


@pytest.fixture(scope="module")
def env() -> QuadFaultEnv:
    return QuadFaultEnv(axis="z", episode_steps=5)


@settings(max_examples=examples(100), suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(action=py_junk, setpoint=st.one_of(st.floats(-5, 5), py_junk))
@example(action=object(), setpoint=0.0)  # float(object()): TypeError
@example(action=1j, setpoint=0.0)  # complex: TypeError
@example(action=0.0, setpoint=[1.0])  # float([1.0]): TypeError
def test_actions_and_reset_options_step_or_raise_value_error(env, action: Any, setpoint: Any) -> None:
    try:
        env.reset(seed=1, options={"setpoint": setpoint})
    except ValueError as exc:
        assert "options['setpoint']" in str(exc), exc
        return
    try:
        obs, reward, *_, info = env.step(action)
    except ValueError as exc:
        assert str(exc).startswith("QuadFaultEnv.step: action must"), exc
        return
    assert env.observation_space.contains(obs) and finite_everywhere([reward, info])


def extreme_faults(params: QuadParams) -> st.SearchStrategy:
    """Valid faults at their limits: rotors off or stuck at the thrust limits, actuators stuck or biased at the
    largest allowed magnitudes, sensors stuck far off, drifting at the largest rate."""
    big = 1e6
    limits = (params.thrust_min, params.thrust_max)
    rotor = st.builds(
        lambda i, kind, hi: FaultSpec(target=f"rotor{i}", kind=kind, onset=0.05,
                                      value=limits[hi] if kind == "stuck" else None),
        st.integers(1, 4), st.sampled_from(["rotor_off", "stuck"]), st.integers(0, 1),
    )  # fmt: skip
    actuator = st.builds(
        lambda c, kind, sign: FaultSpec(target=c, kind=kind, onset=0.05, alpha=1e3 if kind == "bias_gain" else 1.0,
                                        beta=sign * big if kind == "bias_gain" else 0.0,
                                        value=sign * big if kind == "stuck" else None,
                                        rate=sign * big if kind == "drift" else 0.0),
        st.sampled_from(["T", "tau_phi", "tau_theta", "tau_psi"]), st.sampled_from(["bias_gain", "stuck", "drift"]),
        st.sampled_from([-1.0, 1.0]),
    )  # fmt: skip
    sensor = st.builds(
        lambda c, sign: FaultSpec(target=c, kind="stuck", onset=0.0, value=sign * big),
        st.sampled_from(["z", "phi", "theta", "psi"]), st.sampled_from([-1.0, 1.0]),
    )  # fmt: skip
    return st.lists(st.one_of(rotor, actuator, sensor), min_size=1, max_size=3, unique_by=lambda f: f.target)


PAPER = QuadParams.preset("paper")


@settings(max_examples=examples(30), suppress_health_check=[HealthCheck.too_slow])
@given(
    faults=extreme_faults(PAPER),
    axis=st.sampled_from(["z", "phi", "theta", "psi"]),
    noisy=st.booleans(),
    reward=st.sampled_from(["paper", "dense"]),
    actions=st.lists(st.sampled_from([-1.0, 1.0, 0.0]), min_size=1, max_size=8),
)
def test_nothing_non_finite_leaves_the_env_under_extreme_valid_faults(faults, axis, noisy, reward, actions) -> None:
    """Rotor off, stuck at the limits, the largest biases and drifts, sensor noise at the observation bound: the
    observation stays in its space, the reward and every info entry are finite, until the episode ends."""
    bound = OBSERVATION_BOUND
    noise = (bound["z"], bound["phi"], bound["theta"], bound["psi"]) if noisy else (0.0, 0.0, 0.0, 0.0)
    env = QuadFaultEnv(axis=axis, faults=faults, sensor_noise_std=noise, reward=reward, episode_steps=len(actions))
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and finite_everywhere(info)
    for a in actions:
        obs, r, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        assert env.observation_space.contains(obs), obs
        assert finite_everywhere([r, info]), info
        if terminated or truncated:
            break
    env.close()


def test_unhashable_wind_kind_is_a_value_error() -> None:
    from quadsim.simulation.disturbances import wind_from_config

    with pytest.raises(ValueError, match="kind"):
        wind_from_config({"kind": ["dryden"]}, dt=0.01)
