"""Truncated, foreign and missing files: an error naming the file (a ValueError), one line from the CLI, and
nothing already written is overwritten by a failed save."""

from __future__ import annotations

import dataclasses
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from quadsim.agents.ddpg import PolicyController, PolicyLoadError, check_policy_archive, load_policy
from quadsim.assets import shipped_policy
from quadsim.campaigns.controllers import parse_controller
from quadsim.cli import main
from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.loop import Rollout, RolloutFileError
from quadsim.simulation.recording import RecordingFileError, check_rrd, save_rrd

POLICY = shipped_policy("ddpg")


pytestmark = pytest.mark.usefixtures("rerun_home")


@pytest.fixture(scope="module")
def rollout() -> Rollout:
    return simulate(SimulationConfig(duration=0.3, faults=preset("paper-1", time_shift=-49.9)))


def _one_error_line(capsys) -> str:
    """quadsim's one ``error: ...`` line, and no traceback (a library may log lines of its own to stderr)."""
    err = capsys.readouterr().err.strip().splitlines()
    ours = [line for line in err if line.startswith("error: ")]
    assert len(ours) == 1 and "Traceback" not in "\n".join(err), err
    return ours[0]


# ---------------------------------------------------------------------- policies
def _policy_variants(tmp_path: Path) -> dict[str, Path]:
    data = POLICY.read_bytes()
    out = {}
    out["truncated"] = tmp_path / "truncated.zip"
    out["truncated"].write_bytes(data[: len(data) // 2])
    out["empty"] = tmp_path / "empty.zip"
    out["empty"].write_bytes(b"")
    out["text"] = tmp_path / "notes.zip"
    out["text"].write_text("not a policy\n")
    out["foreign"] = tmp_path / "foreign.zip"
    with zipfile.ZipFile(out["foreign"], "w") as archive:
        archive.writestr("readme.txt", "another program's archive")
    # Whole central directory, damaged member: flip bytes inside the largest member's compressed data (the local
    # header's own name and extra lengths locate it, whatever the archive's layout).
    out["crc"] = tmp_path / "crc.zip"
    with zipfile.ZipFile(POLICY) as archive:
        info = max(archive.infolist(), key=lambda member: member.compress_size)
    name_len, extra_len = struct.unpack("<HH", data[info.header_offset + 26 : info.header_offset + 30])
    start = info.header_offset + 30 + name_len + extra_len + 64
    damaged = bytearray(data)
    damaged[start : start + 16] = bytes(b ^ 0xFF for b in damaged[start : start + 16])
    out["crc"].write_bytes(bytes(damaged))
    return out


@pytest.mark.parametrize("kind", ["truncated", "empty", "text", "foreign", "crc", "missing"])
def test_bad_policy_file_is_named(tmp_path, kind):
    path = tmp_path / "missing.zip" if kind == "missing" else _policy_variants(tmp_path)[kind]
    with pytest.raises(PolicyLoadError) as info:
        load_policy(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)
    with pytest.raises(PolicyLoadError, match=str(path)):
        PolicyController.from_path(path)


def test_shipped_policy_passes_the_archive_check():
    check_policy_archive(POLICY)
    assert load_policy(POLICY).observation_space.shape == (3,)


def test_campaign_controller_with_a_truncated_policy_fails_at_parse(tmp_path):
    path = _policy_variants(tmp_path)["truncated"]
    with pytest.raises(PolicyLoadError, match=str(path)):
        parse_controller(f"ddpg:{path.name}+ftc", base_dir=tmp_path)


def test_evaluate_with_a_corrupt_policy_is_one_line_and_writes_nothing(tmp_path, capsys):
    path = _policy_variants(tmp_path)["foreign"]
    out = tmp_path / "eval"
    out.mkdir()
    (out / "evaluation.json").write_text('{"old": true}')
    assert main(["evaluate", "--policy", str(path), "--out", str(out), "--seeds", "1", "--setpoints", "1"]) == 2
    line = _one_error_line(capsys)
    assert str(path) in line and "stable-baselines3" in line
    assert (out / "evaluation.json").read_text() == '{"old": true}'


# ---------------------------------------------------------------------- rollouts
def test_rollout_round_trip(rollout, tmp_path):
    rollout.save(tmp_path / "r")  # .npz appended, as numpy does
    back = Rollout.load(tmp_path / "r.npz")
    for field in dataclasses.fields(Rollout):
        a, b = getattr(rollout, field.name), getattr(back, field.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:
            assert a == b, field.name
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"], "temporary files left behind"


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.5, 0.99])
def test_truncated_rollout_is_named(rollout, tmp_path, fraction):
    path = tmp_path / "rollout.npz"
    rollout.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(RolloutFileError, match=str(path)) as info:
        Rollout.load(path)
    assert "truncated or corrupt" in str(info.value)


def test_foreign_npz_names_the_missing_fields(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, t=np.arange(3.0), weights=np.ones(4))
    with pytest.raises(RolloutFileError, match=r"lacks the field\(s\) \['position'"):
        Rollout.load(path)


def test_rollout_with_disagreeing_rows_names_the_field(rollout, tmp_path):
    path = tmp_path / "rollout.npz"
    rollout.save(path)
    with np.load(path) as archive:
        arrays = dict(archive)
    arrays["thrusts"] = arrays["thrusts"][:-1]
    np.savez(path, **arrays)
    with pytest.raises(RolloutFileError, match="'thrusts' has shape"):
        Rollout.load(path)


def test_missing_rollout_is_named(tmp_path):
    with pytest.raises(RolloutFileError, match="does not exist"):
        Rollout.load(tmp_path / "nothing.npz")


def test_failed_rollout_save_keeps_the_old_file(rollout, tmp_path, monkeypatch):
    path = tmp_path / "rollout.npz"
    rollout.save(path)
    before = path.read_bytes()

    def fail_half_way(fh, **arrays):
        fh.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", fail_half_way)
    with pytest.raises(OSError, match="disk full"):
        rollout.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["rollout.npz"]


# ---------------------------------------------------------------------- recordings
@pytest.fixture(scope="module")
def rrd(rollout, tmp_path_factory) -> Path:
    return save_rrd(rollout, tmp_path_factory.mktemp("rrd") / "rollout.rrd")


def test_saved_recording_passes_the_check(rrd):
    check_rrd(rrd)
    assert not list(rrd.parent.glob("*.tmp*")), "temporary recording left behind"


def _blank_recording(path: Path) -> None:
    """A whole Rerun recording that nothing was logged to (``rerun rrd verify`` accepts it)."""
    rec = rr.RecordingStream("quadsim", recording_id="blank")
    rec.save(path)
    rec.flush()
    rec.disconnect()


@pytest.mark.parametrize("kind", ["empty", "text", "npz", "truncated", "header-only", "no-footer", "blank"])
def test_bad_recording_is_named(rrd, rollout, tmp_path, kind):
    path = tmp_path / "bad.rrd"
    data = rrd.read_bytes()
    contents = {
        "empty": b"",
        "text": b"hello\n",
        "npz": b"PK\x03\x04" + bytes(100),
        "truncated": data[: len(data) // 2],
        "header-only": data[:64],
        "no-footer": data[:-10],  # every chunk, not the footer Rerun writes on closing the file
    }
    if kind == "blank":
        _blank_recording(path)
    else:
        path.write_bytes(contents[kind])
    with pytest.raises(RecordingFileError, match=str(path)):
        check_rrd(path)


def test_recording_of_another_application_or_without_an_entity_is_named(rrd):
    check_rrd(rrd, application_id="quadsim", entities=["/world/quad", "/plots/thrusts/rotor1"])
    with pytest.raises(RecordingFileError, match=rf"{rrd} holds no recording of application 'other'"):
        check_rrd(rrd, application_id="other")
    with pytest.raises(RecordingFileError, match=rf"{rrd} has no data on the entities \['/vehicles/0/plots'\]"):
        check_rrd(rrd, entities=["/world/quad", "/vehicles/0/plots"])


@pytest.mark.parametrize("kind", ["text", "truncated"])
def test_view_of_a_bad_recording_is_one_line(rrd, tmp_path, capfd, kind):
    path = tmp_path / "notes.rrd"
    if kind == "text":
        path.write_text("not a recording")
    else:
        data = rrd.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    assert main(["view", str(path)]) == 2
    line = _one_error_line(capfd)  # at the file descriptor: what the process's stderr shows
    assert str(path) in line and "Rerun recording" in line


def test_failed_recording_save_keeps_the_old_file(rrd, rollout, tmp_path):
    path = tmp_path / "rollout.rrd"
    path.write_bytes(rrd.read_bytes())
    with pytest.raises(ValueError, match="one label per onset"):
        save_rrd(rollout, path, onsets=(0.1,), fault_labels=())
    assert path.read_bytes() == rrd.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["rollout.rrd"]
