"""A campaign driver killed part-way leaves no process behind: the local backend's workers and a local Ray instance
end with it (quadsim.simulation.lifetime), and ``--resume`` still gives the uninterrupted table."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
import uuid
from pathlib import Path

import pytest

from quadsim.campaigns import parse_campaign, run_campaign
from quadsim.simulation.lifetime import LocalRayHead, die_with_parent

from table_checks import same_table

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="walks /proc (Linux)")

TINY = """
name = "tiny-kill"
controllers = ["pid", "pid+ftc"]
chunk_size = 2

[flight]
duration = 8.0

[axes]
seed = [0, 1, 2]

[[faults]]
kind = "none"

[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = 2.0
onset = 1.0
"""
N_CHUNKS = 6  # 2 controllers x 2 fault cases x 3 seeds, 2 runs a chunk
GONE_WITHIN_S = 10.0


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, process group, session) of a process, or None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()
    except OSError:
        return None
    return fields[0].decode(), int(fields[2]), int(fields[3])


def campaign_processes(tag: str, groups: set[int]) -> dict[int, tuple[int, int]]:
    """The live (not zombie) processes of a campaign: those whose environment holds ``tag`` and those of the
    process groups or sessions ``groups`` (Ray gives its agents an environment of their own): pid -> (pgid, sid)."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        pid = int(entry)
        stat = _stat(pid)
        if stat is None or stat[0] == "Z":
            continue
        try:
            tagged = tag.encode() in Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            tagged = False
        if tagged or stat[1] in groups or stat[2] in groups:
            found[pid] = stat[1:]
    return found


def _chunks(out: Path) -> int:
    return len(list((out / "chunks").glob("chunk-*.parquet")))


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    return run_campaign(parse_campaign(tomllib.loads(TINY)), tmp_path_factory.mktemp("whole"), progress=False).table


def kill_part_way(spec_file: Path, out: Path, *options: str) -> tuple[dict, dict]:
    """Start ``quadsim campaign`` in a session of its own, SIGKILL it once a chunk is written; return the campaign's
    processes just before the kill and those still alive when they are all gone or GONE_WITHIN_S has passed."""
    tag = f"QUADSIM_KILL_TEST={uuid.uuid4().hex}"
    env = {**os.environ, "MUJOCO_GL": "egl", tag.split("=")[0]: tag.split("=")[1]}
    command = [sys.executable, "-m", "quadsim.cli", "campaign", str(spec_file), "--out", str(out), "--quiet", *options]
    driver = subprocess.Popen(
        command, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 300
        while driver.poll() is None and _chunks(out) == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        before = campaign_processes(tag, {driver.pid})
        driver.send_signal(signal.SIGKILL)
        driver.wait()
        groups = {driver.pid} | {g for pgid_sid in before.values() for g in pgid_sid}
        deadline = time.monotonic() + GONE_WITHIN_S
        while (left := campaign_processes(tag, groups)) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
    for pid in left:  # leave nothing behind whatever the outcome
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return before, left


def check_resume(spec_file: Path, out: Path, uninterrupted) -> None:
    finished = _chunks(out)
    assert 1 <= finished < N_CHUNKS, "the campaign must be killed part-way"
    assert not (out / "results.parquet").exists()
    resumed = run_campaign(parse_campaign(tomllib.loads(spec_file.read_text())), out, resume=True, progress=False)
    assert resumed.resumed_chunks == finished
    assert same_table(resumed.table, uninterrupted)


def test_sigkilled_driver_leaves_no_local_worker(spec_file, uninterrupted, tmp_path) -> None:
    out = tmp_path / "killed"
    before, left = kill_part_way(spec_file, out, "--workers", "2")
    assert len(before) >= 3, f"the driver and its two workers were running: {before}"
    assert not left, f"processes of the killed campaign still alive {GONE_WITHIN_S} s later: {left}"
    check_resume(spec_file, out, uninterrupted)


def test_sigkilled_driver_leaves_no_ray_process(spec_file, uninterrupted, tmp_path) -> None:
    pytest.importorskip("ray")
    out = tmp_path / "killed"
    before, left = kill_part_way(spec_file, out, "--backend", "ray", "--workers", "2")
    assert len(before) >= 4, f"the driver and a local Ray instance were running: {before}"
    assert not left, f"processes of the killed campaign still alive {GONE_WITHIN_S} s later: {left}"
    check_resume(spec_file, out, uninterrupted)


def test_a_cluster_joined_with_address_outlives_a_killed_driver(spec_file, tmp_path) -> None:
    """quadsim stops only the Ray instance it started: a cluster given with --address still runs tasks."""
    ray = pytest.importorskip("ray")
    with LocalRayHead(num_cpus=2) as cluster:  # the user's cluster, as `ray start --head` would run one
        _, left = kill_part_way(spec_file, tmp_path / "killed", "--backend", "ray", "--address", cluster.address)
        assert not left, f"processes of the killed driver still alive {GONE_WITHIN_S} s later: {left}"
        ray.init(address=cluster.address, log_to_driver=False, configure_logging=False)
        try:
            assert ray.get(ray.remote(lambda: os.getpid()).remote()) != os.getpid()
        finally:
            ray.shutdown()


# ---------------------------------------------------------------------- die_with_parent
@pytest.mark.parametrize("mechanism", ["auto", "watchdog"])
@pytest.mark.parametrize("parent_ends", ["after the call", "before the call"])
def test_a_process_dies_with_its_parent(mechanism: str, parent_ends: str) -> None:
    """A child that called die_with_parent ends when its parent does; a child whose parent had ended already ends
    in the call."""
    report_r, report_w = os.pipe()  # the child to this test: its pid, then the mechanism armed
    armed_r, armed_w = os.pipe()  # the child to its parent: armed, the parent may end
    parent = os.fork()
    if parent == 0:
        try:
            os.close(report_r)
            me = os.getpid()
            if os.fork() == 0:
                os.write(report_w, f"{os.getpid()}\n".encode())
                if parent_ends == "before the call":
                    while os.getppid() == me:
                        time.sleep(0.01)
                how = die_with_parent(me, mechanism=mechanism, interval=0.05)
                os.write(report_w, f"{how}\n".encode())
                os.write(armed_w, b"armed")
                time.sleep(30)
            elif parent_ends == "after the call":
                os.read(armed_r, 5)
        finally:
            os._exit(0)
    os.close(report_w)
    os.close(armed_w)
    os.waitpid(parent, 0)
    with os.fdopen(report_r) as report:
        child = int(report.readline())
        how = report.readline().strip()  # "" when the child ended in die_with_parent
    os.close(armed_r)
    deadline = time.monotonic() + GONE_WITHIN_S
    while (stat := _stat(child)) is not None and stat[0] != "Z" and time.monotonic() < deadline:
        time.sleep(0.02)
    alive = stat is not None and stat[0] != "Z"
    if alive:
        os.kill(child, signal.SIGKILL)
    assert not alive, f"the child outlived its parent by {GONE_WITHIN_S} s"
    if parent_ends == "before the call":
        assert how == "", "die_with_parent returned in a child whose parent had ended"
    else:
        assert how == ("prctl" if mechanism == "auto" else "watchdog")


def test_die_with_parent_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="mechanism must be one of"):
        die_with_parent(os.getppid(), mechanism="signal")
    with pytest.raises(ValueError, match=r"interval must lie in \(0, 60\]"):
        die_with_parent(os.getppid(), interval=0.0)
