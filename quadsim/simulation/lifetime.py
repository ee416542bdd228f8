"""Helper processes that end with the campaign driver that started them, however it ends (SIGKILL too).

Left to themselves, two kinds of helper outlive a killed driver: the local backend's forked workers (reparented to
init, they finish their chunk and wait on their queue for good, ~450 MB each) and the processes of a local Ray
instance (Ray ties its GCS and raylet to the process that called ``ray.init``, but the raylet's agents,
``ray::DashboardAgent`` and ``ray::RuntimeEnvAgent``, stay about a minute after them).

:func:`die_with_parent`, called first in a forked worker, ties it to its parent: on Linux the kernel's parent-death
signal (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), elsewhere a watchdog thread that polls ``os.getppid()``.

:class:`LocalRayHead` starts a local Ray instance in a helper process of a new session of its own: this file run
as a script (it imports nothing but the standard library, and Ray in the helper). The helper calls ``ray.init``,
tells the driver the instance's address, and reads a pipe from the driver. On ``close()`` it shuts Ray down. When
the pipe closes without that (the driver ended: the kernel closes a dead process's pipes) or the driver is no longer
its parent, at once, even while Ray is still starting, it kills every other process of its session, which holds
the processes of that Ray instance and nothing else (a session is joined only by the descendants of the process
that made it), then its own process group, itself included. A cluster that quadsim joins (``address``) is never
touched.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

__all__ = ["MECHANISMS", "LocalRayHead", "die_with_parent"]

MECHANISMS = ("auto", "prctl", "watchdog")
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die() -> None:
    if hasattr(signal, "SIGKILL"):
        os.kill(os.getpid(), signal.SIGKILL)
    os._exit(1)


def _load_prctl():
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.restype = ctypes.c_int
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    return prctl


# looked up once, in the parent: a forked child only calls it (no dlopen after a fork)
_PRCTL = _load_prctl()


def _set_pdeathsig() -> bool:
    """Ask Linux to SIGKILL this process when the thread that forked it ends; False where prctl is not there."""
    return _PRCTL is not None and _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0


def _watch(parent: int, interval: float) -> None:
    while os.getppid() == parent:
        time.sleep(interval)
    _die()


def die_with_parent(parent: int, *, mechanism: str = "auto", interval: float = 0.5) -> str:
    """Make this process end (SIGKILL) when its parent, the process ``parent``, ends; return how.

    Call it first in a forked child, with the parent's pid read in the parent before the fork (``os.getpid()``
    there): a parent that ended before this call is seen, and this process ends at once.

    Parameters
    ----------
    parent
        The pid of the parent this process must not outlive.
    mechanism
        ``prctl``: Linux's ``PR_SET_PDEATHSIG``, immediate. The kernel sends it when the *thread* that forked this
        process ends, not the process: fork from a thread that outlives this child (the local backend forks its
        workers in the thread that runs the campaign, which waits for them). ``watchdog``: a daemon thread polls
        ``os.getppid()`` every ``interval`` seconds and kills this process when it changes (the parent ended and
        this process was reparented); portable. ``auto``: ``prctl`` where it is available, else ``watchdog``.
    interval
        The watchdog's polling period (s), in (0, 60].

    Returns
    -------
    str
        ``prctl`` or ``watchdog``: the mechanism armed.
    """
    if mechanism not in MECHANISMS:
        raise ValueError(f"die_with_parent: mechanism must be one of {list(MECHANISMS)}, got {mechanism!r}")
    if not 0.0 < interval <= 60.0:
        raise ValueError(f"die_with_parent: interval must lie in (0, 60] s, got {interval}")
    if mechanism != "watchdog" and _set_pdeathsig():
        if os.getppid() != parent:  # the parent ended before prctl: its death signal will never come
            _die()
        return "prctl"
    if mechanism == "prctl":
        raise ValueError("die_with_parent: mechanism 'prctl' needs Linux's prctl(PR_SET_PDEATHSIG)")
    if os.getppid() != parent:
        _die()
    threading.Thread(target=_watch, args=(parent, interval), name="quadsim-die-with-parent", daemon=True).start()
    return "watchdog"


# ---------------------------------------------------------------------- a local Ray instance of its own session
class LocalRayHead:
    """A local Ray instance in a helper process of its own session, ended with this process (module docstring).

    Parameters
    ----------
    num_cpus
        The CPUs the instance offers (None: Ray's default, every core).
    """

    def __init__(self, *, num_cpus: int | None = None) -> None:
        if num_cpus is not None and num_cpus < 1:
            raise ValueError(f"LocalRayHead: num_cpus must be >= 1, got {num_cpus}")
        command = [sys.executable, "-P", os.path.abspath(__file__), "--parent", str(os.getpid())]
        if num_cpus is not None:
            command += ["--num-cpus", str(num_cpus)]
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True)
        try:
            line = self._process.stdout.readline()
        except BaseException:  # Ctrl-C while Ray starts: the helper sees its pipes closed and ends its session
            self._process.stdin.close()
            self._process.stdout.close()
            raise
        try:
            reply = json.loads(line)
        except ValueError:
            reply = {"error": f"the Ray helper ended ({self._process.wait()}) before it started Ray"}
        if "address" not in reply:
            self.close()
            raise RuntimeError(f"could not start a local Ray instance: {reply.get('error')}")
        self.address: str = reply["address"]
        """The instance's GCS address, ``host:port``: ``ray.init(address=...)`` joins it."""

    @property
    def pid(self) -> int:
        """The helper's pid: also its session's and its process group's id."""
        return self._process.pid

    def close(self, *, timeout: float = 30.0) -> None:
        """Shut the instance down (gracefully, then SIGKILL what is left of the helper's session) and wait."""
        if self._process.poll() is None:
            try:
                self._process.stdin.write(b"stop\n")
                self._process.stdin.close()
            except OSError:  # the helper ended already
                pass
            try:
                self._process.wait(timeout)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self._process.pid, signal.SIGKILL)
                except OSError:
                    pass
                self._process.wait()
        self._process.stdout.close()

    def __enter__(self) -> LocalRayHead:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        pass
    try:
        import psutil

        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except Exception:  # psutil missing, or no such process
        return False


def _pids() -> list[int] | None:
    if os.path.isdir("/proc/self"):
        return [int(d) for d in os.listdir("/proc") if d.isdigit()]
    try:
        import psutil
    except ImportError:
        return None
    return psutil.pids()


def _kill_session(*, timeout: float = 10.0) -> None:
    """SIGKILL every other process of this process's session until none is left (or ``timeout`` s passed)."""
    me, sid = os.getpid(), os.getsid(0)
    deadline = time.monotonic() + timeout
    while True:
        pids = _pids()
        if pids is None:  # no way to list processes: the process group, this process last of all
            os.killpg(os.getpgrp(), signal.SIGKILL)
        left = []
        for pid in pids:
            try:
                if pid != me and os.getsid(pid) == sid and _alive(pid):
                    os.kill(pid, signal.SIGKILL)
                    left.append(pid)
            except OSError:  # ended meanwhile
                pass
        try:
            while os.waitpid(-1, os.WNOHANG)[0]:  # reap this process's own children
                pass
        except ChildProcessError:
            pass
        if not left or time.monotonic() > deadline:
            return
        time.sleep(0.02)


def _reap() -> None:
    """End this session: its other processes, then this process's group, this process with it (a group kill
    leaves no process that this one forks meanwhile, as ``ray.init`` may be doing in the main thread)."""
    _kill_session()
    os.killpg(os.getpgrp(), signal.SIGKILL)


def _helper(argv: list[str]) -> int:
    """The helper process (module docstring): ``lifetime.py --parent PID [--num-cpus N]``."""
    import argparse

    p = argparse.ArgumentParser(prog="quadsim-ray-head")
    p.add_argument("--parent", type=int, required=True)
    p.add_argument("--num-cpus", type=int)
    args = p.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver's Ctrl-C ends the driver; this follows it
    ended, stop = threading.Event(), threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: ended.set())

    def read() -> None:  # b"stop\n" then EOF from LocalRayHead.close(); EOF alone when the driver ended
        if sys.stdin.buffer.read().strip() == b"stop":
            stop.set()
        ended.set()

    def watch() -> None:  # from the start: a driver that ends while Ray starts takes it down at once
        while not ended.wait(0.25) and os.getppid() == args.parent:
            pass
        if not stop.is_set():
            _reap()

    reply = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # whatever Ray prints goes to stderr: stdout carries the one reply line
    threading.Thread(target=read, daemon=True).start()
    threading.Thread(target=watch, daemon=True).start()
    try:
        import ray

        # address "local": a new instance, even where RAY_ADDRESS or a running `ray start` cluster would be joined
        ray.init(
            address="local", num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False,
            configure_logging=False,
        )  # fmt: skip
        answer = {"address": ray.get_runtime_context().gcs_address}
    except BaseException as exc:
        answer = {"error": f"{type(exc).__name__}: {exc}"}
    try:
        reply.write(json.dumps(answer) + "\n")
        reply.close()
    except OSError:  # the driver ended while Ray started
        _reap()
    if "address" not in answer:
        _kill_session()
        return _exit(1)
    ended.wait()
    if not stop.is_set():  # the driver ended: the watch thread ends everything
        threading.Event().wait()
    try:  # a clean end: Ray stops its processes, then nothing is left to chance
        ray.shutdown()
    except BaseException:
        pass
    _kill_session()
    return _exit(0)


def _exit(code: int) -> int:
    """End the helper now: Ray's exit hooks would try to stop the processes just killed."""
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(_helper(sys.argv[1:]))
