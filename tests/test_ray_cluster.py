"""A Ray cluster that loses a node part-way through a campaign still gives the table of an uninterrupted local run,
row for row: Ray flies the lost chunks again (the task options of quadsim.campaigns.ray_backend), and the driver's
chunk files hold what had finished.

The cluster is a real one of two nodes on this machine, each started by ``ray start --block`` in a session of its
own, with its own temporary folder and ports, one CPU each, so that chunks run on both. The second node is killed
(SIGKILL, every process of its session: ``ray stop`` cannot be pointed at one node, it stops every Ray process of
the machine) while it flies a chunk. Both nodes are ended in a ``finally`` and nothing of them, or of the driver, may
be left (the /proc scan of test_campaign_kill). Ray itself maps 127.0.0.1 to the machine's address on Linux
(``resolve_ip_for_localhost``) and its servers listen on every interface; the ports here are random free ones.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import uuid
from pathlib import Path

import pytest

from quadsim.campaigns import load_results, parse_campaign, run_campaign

pytest.importorskip("ray")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="walks /proc (Linux)"),
]

from test_campaign_kill import campaign_processes  # noqa: E402  the same /proc scan

from table_checks import same_table  # noqa: E402

SPEC = """
name = "two-nodes"
controllers = ["pid", "pid+ftc"]
chunk_size = 1

[flight]
duration = 20.0                         # long enough that a chunk is still flying when its node is killed

[axes]
seed = [0, 1, 2]

[[faults]]
kind = "none"

[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = [2.0, -2.0]
onset = 1.0
"""
N_CHUNKS = 18  # 2 controllers x 3 fault cases x 3 seeds, one run a chunk
START_WITHIN_S = 180.0
GONE_WITHIN_S = 15.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Node:
    """``ray start --block`` in a session of its own, tagged in its environment; its log in ``folder``."""

    def __init__(self, folder: Path, *options: str) -> None:
        self.folder = folder
        self.tag = f"QUADSIM_RAY_NODE={uuid.uuid4().hex}"
        self.log = folder / "ray-start.log"
        ports = {
            "--node-manager-port": free_port(), "--object-manager-port": free_port(),
            "--dashboard-agent-listen-port": free_port(), "--dashboard-agent-grpc-port": free_port(),
            "--runtime-env-agent-port": free_port(), "--metrics-export-port": free_port(),
        }  # fmt: skip
        command = [
            str(Path(sys.executable).with_name("ray")), "start", "--block", "--num-cpus", "1",
            "--node-ip-address", "127.0.0.1", "--temp-dir", str(folder / "ray"), "--disable-usage-stats",
            "--min-worker-port", "0", "--max-worker-port", "0",
            *(str(x) for kv in ports.items() for x in kv), *options,
        ]  # fmt: skip
        key, value = self.tag.split("=")
        with self.log.open("w") as log:
            self.process = subprocess.Popen(
                command, env={**os.environ, key: value}, start_new_session=True, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )  # fmt: skip

    def wait_started(self) -> None:
        deadline = time.monotonic() + START_WITHIN_S
        while "Ray runtime started" not in self.log.read_text():
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"ray start did not start:\n{self.log.read_text()[-3000:]}")
            time.sleep(0.2)

    def processes(self) -> dict[int, tuple[int, int]]:
        return campaign_processes(self.tag, {self.process.pid})

    def kill(self) -> dict[int, tuple[int, int]]:
        """SIGKILL every process of this node; return those still alive GONE_WITHIN_S later."""
        deadline = time.monotonic() + GONE_WITHIN_S
        while (left := self.processes()) and time.monotonic() < deadline:
            for pid in left:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            time.sleep(0.2)
        if self.process.poll() is None:
            self.process.wait(timeout=GONE_WITHIN_S)
        return left

    def stop(self) -> dict[int, tuple[int, int]]:
        """End the node as ``ray stop`` would (SIGTERM to ``ray start --block``, which stops its processes), then
        SIGKILL whatever is left of it; return what is still alive after that."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=GONE_WITHIN_S)
            except subprocess.TimeoutExpired:
                pass
        return self.kill()


def running_chunk(node: Node) -> bool:
    """Whether a Ray worker of ``node`` is flying a chunk (its process title names the task)."""
    for pid in node.processes():
        try:
            if b"_chunk_task" in Path(f"/proc/{pid}/cmdline").read_bytes():
                return True
        except OSError:
            pass
    return False


def chunks(out: Path) -> int:
    return len(list((out / "chunks").glob("chunk-*.parquet")))


def test_a_cluster_that_loses_a_node_gives_the_uninterrupted_table(tmp_path) -> None:
    spec_file = tmp_path / "two-nodes.toml"
    spec_file.write_text(SPEC)
    uninterrupted = run_campaign(parse_campaign(tomllib.loads(SPEC)), tmp_path / "local", progress=False).table
    assert uninterrupted.num_rows == N_CHUNKS
    root = Path(tempfile.mkdtemp(prefix="qs-ray-", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    port = free_port()
    nodes: list[Node] = []
    driver = None
    out = tmp_path / "cluster"
    driver_tag = f"QUADSIM_RAY_DRIVER={uuid.uuid4().hex}"
    stack = contextlib.ExitStack()
    try:
        (root / "head").mkdir()
        (root / "second").mkdir()
        head = Node(root / "head", "--head", "--port", str(port), "--include-dashboard", "false",
                    "--ray-client-server-port", str(free_port()))  # fmt: skip
        nodes.append(head)
        head.wait_started()
        second = Node(root / "second", "--address", f"127.0.0.1:{port}")
        nodes.append(second)
        second.wait_started()
        key, value = driver_tag.split("=")
        driver_log = stack.enter_context((tmp_path / "driver.log").open("w"))
        driver = subprocess.Popen(
            [sys.executable, "-m", "quadsim.cli", "campaign", str(spec_file), "--out", str(out), "--quiet",
             "--backend", "ray", "--address", f"127.0.0.1:{port}"],
            env={**os.environ, "MUJOCO_GL": "egl", key: value}, start_new_session=True,
            stdout=driver_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        )  # fmt: skip
        deadline = time.monotonic() + 600
        while not (chunks(out) >= 1 and running_chunk(second)):
            assert driver.poll() is None, f"the campaign ended before the second node flew a chunk:\n{log(tmp_path)}"
            assert time.monotonic() < deadline, f"no chunk ran on the second node:\n{log(tmp_path)}"
            time.sleep(0.1)
        assert second.processes() and not (set(second.processes()) & set(head.processes()))
        # part-way: chunks still to fly when the node goes, one of them on it (the head may finish the others while
        # the kill waits for the node's processes to end, so the count is taken before it)
        finished = chunks(out)
        assert finished < N_CHUNKS, "the node must be lost part-way"
        left = second.kill()
        assert not left, f"processes of the killed node still alive {GONE_WITHIN_S} s later: {left}"
        assert driver.wait(timeout=900) == 0, f"the campaign failed after losing a node:\n{log(tmp_path)}"
        assert same_table(load_results(out), uninterrupted)
    finally:
        if driver is not None and driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
        for node in nodes:
            node.stop()

        def alive() -> dict[int, tuple[int, int]]:
            found = campaign_processes(driver_tag, {driver.pid} if driver is not None else set())
            for node in nodes:
                found.update(node.processes())
            return found

        deadline = time.monotonic() + GONE_WITHIN_S
        while (stray := alive()) and time.monotonic() < deadline:
            time.sleep(0.2)
        for pid in stray:  # leave nothing behind whatever the outcome
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        shutil.rmtree(root, ignore_errors=True)
        stack.close()
    assert not stray, f"processes of the cluster or the driver left behind: {stray}"


def log(tmp_path: Path) -> str:
    path = tmp_path / "driver.log"
    return path.read_text()[-3000:] if path.is_file() else ""
