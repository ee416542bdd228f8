"""``quadsim steps``, ``train`` and ``evaluate`` end to end with tiny budgets, and fuzzed command lines: a command
either runs or exits with status 2 and a one-line error, never with a traceback."""

from __future__ import annotations

import contextlib
import io
import json
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.cli import build_parser, main

from hypothesis_profiles import examples


def test_steps_prints_the_step_response_table(capsys):
    """One row per axis (z, phi, theta, psi and the position hold's x, y), every number finite, no saturation."""
    assert main(["steps"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if re.match(r"\| (z|phi|theta|psi|x|y) \|", line)]
    assert [r.split("|")[1].strip() for r in rows] == ["z", "phi", "theta", "psi", "x", "y"]
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        overshoot, settling = float(cells[2].split()[0]), float(cells[3].split()[0])
        assert 0.0 <= overshoot < 25.0 and 0.0 < settling < 10.0, row
        assert cells[5] == "0", row  # no saturated period


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    code = main(["train", "--config", "fast", "--total-steps", "60", "--seed", "3", "--out", str(out), "--no-progress"])
    return code, out


def test_train_with_a_tiny_budget_writes_its_outputs(trained, capsys):
    code, out = trained
    assert code == 0
    for name in ("config.json", "summary.json", "final_model.zip", "checkpoint.zip", "state.json"):
        assert (out / name).stat().st_size > 0, name
    config = json.loads((out / "config.json").read_text())
    assert config["seed"] == 3 and config["algo"] == "ddpg"
    assert json.loads((out / "summary.json").read_text())["env_steps"] == 60


def test_evaluate_scores_pid_and_the_trained_policy(trained, tmp_path, capsys):
    _, out = trained
    policy = out / "final_model.zip"
    args = ["evaluate", "--policy", str(policy), "--axes", "psi", "--seeds", "1", "--setpoints", "1",
            "--duration", "6", "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    report = json.loads((tmp_path / "evaluation.json").read_text())
    table = (tmp_path / "evaluation.md").read_text()
    assert "| psi |" in table and "pid" in table and "policy" in table
    assert str(policy) in json.dumps(report)


# ---------------------------------------------------------------------- fuzzed command lines
COMMANDS = ["reproduce", "run", "scenarios", "view", "validate", "params", "model", "steps", "bench", "nope"]
TOKENS = [
    "--out",
    "--preset",
    "paper",
    "luukkonen",
    "heavy",
    "--seeds",
    "--cases",
    "0",
    "-1",
    "3",
    "nan",
    "x",
    "--duration",
    "--quiet",
    "--rrd",
    "--sweep-dt",
    "physics",
    "--workers",
    "--policy",
    "-v",
    "--help",
]


@settings(max_examples=examples(150))
@given(command=st.sampled_from(COMMANDS), tokens=st.lists(st.sampled_from(TOKENS), max_size=5))
def test_fuzzed_command_lines_parse_or_exit_with_usage(command, tokens):
    """The top-level parser: a Namespace, or SystemExit 0 (--help) / 2 with 'usage:' and 'error:' on stderr."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            args = build_parser().parse_args([command, *tokens])
    except SystemExit as exc:
        err = stderr.getvalue()
        if exc.code == 0:
            return
        assert exc.code == 2 and "usage:" in err and "error:" in err, err
        assert "Traceback" not in err
        return
    assert args.command == command and callable(args.func)


#: A bad number on the command line, the field its error names and the range it gives.
BAD_NUMBERS = [
    (["train", "--total-steps", "-5"], "total_steps", ">= 1"),
    (["train", "--n-envs", "0"], "n_envs", ">= 1"),
    (["evaluate", "--seeds", "0"], "seeds", ">= 1"),
    (["evaluate", "--duration", "nan", "--seeds", "1", "--setpoints", "1", "--axes", "psi"], "duration", "> 0"),
    (["reproduce", "--duration", "-1"], "duration", "> 0"),
    (["reproduce", "--step-duration", "nan"], "step_duration", "> 0"),
]  # fmt: skip


def assert_one_error_line(err: str, *words: str) -> str:
    """stderr is exactly quadsim's own one-line ``error: ...`` (not argparse's ``usage:`` and ``prog: error:``
    lines), naming each of ``words``."""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for word in words:
        assert word in lines[0], (word, err)
    return lines[0]


@pytest.mark.parametrize(("argv", "name", "allowed"), BAD_NUMBERS)
def test_a_bad_number_exits_with_a_one_line_error(argv, name, allowed, tmp_path, capsys):
    """Exit status 2, one ``error:`` line naming the field and its range, nothing on stdout, no output folder."""
    with pytest.raises(SystemExit) as exc:
        code = main([*argv, "--out", str(tmp_path / "out")])
        raise SystemExit(code)
    out, err = capsys.readouterr()
    assert exc.value.code == 2
    assert_one_error_line(err, name, allowed)
    assert out == "" and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ("[timing]\nduration = -5.0\n", ("timing.duration", "> 0")),
        ('[[faults.list]]\ntarget = "rotor2"\nkind = "loss_of_effectiveness"\neffectiveness = 1.5\n',
         ("faults.list[0]", "effectiveness", "[0, 1]")),
        ("[reference]\nz = nan\n", ("reference.z", "finite")),
    ],
)  # fmt: skip
def test_run_with_an_out_of_range_field_flies_nothing(table, words, tmp_path, capsys):
    """``quadsim run FILE`` with a field out of range: exit 2, one ``error:`` line naming the file, the field's key
    path and its range, nothing on stdout, and no output folder (nothing was flown or written)."""
    scenario = tmp_path / "bad.toml"
    scenario.write_text('name = "bad"\n' + table)
    out_dir = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out_dir), "--quiet"]) == 2
    out, err = capsys.readouterr()
    assert_one_error_line(err, str(scenario), *words)
    assert out == "" and not out_dir.exists()
