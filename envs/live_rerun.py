"""Live episodes in Rerun: wrappers that stream every step of ``QuadFault-v0`` (single or vector) to a recording.

:class:`RerunLive` wraps the single env, :class:`RerunLiveVector` the native vector env; both log with the entity
layout of the offline recordings (:mod:`quadsim.simulation.recording`), the single env at the root, env i of a
vector env under ``vehicles/{i}/`` as in a batch recording (:mod:`quadsim.simulation.batch_recording`)::

    world/quad                   pose at each agent step; world/quad/thrust the rotor thrust arrows
    plots/outputs/<y>/...        reference, true (fault-free) and measured output
    plots/faults/<c>/...         true and estimated actuator fault of each estimated channel
    plots/thrusts/rotor<i>       rotor thrust (N)
    events/faults                each episode's start (its set-point and faults) and its end (termination)

Time: the timeline ``sim_time`` runs on across episodes (agent steps x ``agent_dt``), and the timeline
``episode`` numbers them. Where it goes: a ``rerun.RecordingStream`` of your own (``recording=``, e.g. one that
``rr.serve_grpc``/``connect_grpc``/``spawn`` feeds a viewer), or a file (``path=``), or a viewer this wrapper spawns
(``spawn=True``), or Rerun's web viewer served here for a machine without a display (``web=True``: the URL is
printed on stderr and kept in ``wrapper.web_viewer.url``; it listens on ``web_host``, 127.0.0.1 by default, and
stops at ``close()``; :mod:`quadsim.simulation.web_viewer`). Rows are buffered and sent every ``flush_every``
agent steps, at each call of ``reset()`` and at close, with ``send_columns``: a logging call per entity and step
would cost more than the step itself (``quadsim bench live_rerun``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import rerun as rr

from quadsim.physics.rotations import quat_wxyz_to_xyzw
from quadsim.simulation.batch_recording import batch_blueprint
from quadsim.simulation.recording import (
    _COLORS,
    _FAULT_UNITS,
    _OUTPUTS,
    _series,
    _time_column,
    blueprint,
    log_vehicle_geometry,
    send_thrust_arrows,
)

__all__ = ["DEFAULT_FLUSH_EVERY", "LiveLogger", "RerunLive", "RerunLiveVector"]

#: Agent steps buffered between sends (10 = 1 s of the paper's task).
DEFAULT_FLUSH_EVERY = 10


def _stream(recording, path, spawn, web, web_host, application_id, default_blueprint):
    """The stream to log to, and the web viewer started for it (or None)."""
    if sum((recording is not None, path is not None, bool(spawn), bool(web))) > 1:
        raise ValueError("RerunLive: give one of recording, path, spawn=True or web=True, not both")
    if recording is not None:
        return recording, None
    rec = rr.RecordingStream(application_id)
    viewer = None
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        rec.save(path, default_blueprint=default_blueprint)
    elif spawn:
        rec.spawn(default_blueprint=default_blueprint)
    elif web:
        from quadsim.simulation.web_viewer import serve_web_viewer

        viewer = serve_web_viewer(None, host=web_host)
        rec.connect_grpc(viewer.grpc_url, default_blueprint=default_blueprint)
        print(viewer.banner(), file=sys.stderr, flush=True)
    else:
        raise ValueError(
            "RerunLive: give a recording, a path (a .rrd file), spawn=True (a viewer) or web=True (a web viewer)"
        )
    return rec, viewer


class LiveLogger:
    """What both wrappers share: the rows of every env of an :class:`~quadsim.envs.axis_task.AxisTask`, buffered and
    sent to ``rec`` under ``roots[i]``."""

    def __init__(self, task, rec: rr.RecordingStream, roots: list[str], flush_every: int) -> None:
        if not (isinstance(flush_every, int) and flush_every >= 1):
            raise ValueError(f"flush_every must be an integer >= 1 (agent steps), got {flush_every!r}")
        self.task, self.rec, self.roots, self.flush_every = task, rec, roots, flush_every
        self.steps = 0
        self.episodes = np.zeros(task.n, dtype=np.int64)
        self._rows: list[dict[str, np.ndarray]] = []
        self._styled = False
        for root in roots:
            log_vehicle_geometry(rec, task.params, root=root)

    @property
    def time(self) -> float:
        return self.steps * self.task.agent_dt

    def event(self, i: int, text: str, level: str) -> None:
        self.rec.set_time("sim_time", duration=self.time)
        self.rec.set_time("episode", sequence=int(self.episodes[i]))
        self.rec.log(f"{self.roots[i]}events/faults", rr.TextLog(text, level=level))

    def started(self, ids) -> None:
        """Envs ``ids`` began an episode (after its reset): an event each (the rows stay buffered)."""
        for i in np.atleast_1d(ids).tolist():
            self.episodes[i] += 1
            setpoint, faults = self.task.setpoint[i], self.task.fault_names[i]
            self.event(i, f"episode {self.episodes[i]}: set-point {setpoint:+.3f}, faults {faults}", "INFO")

    def stepped(self) -> None:
        """An agent step of every env ended: buffer its row; ended episodes get an event."""
        self.steps += 1
        task, loop = self.task, self.task.loop
        y_true, y_meas, _ = loop.measure()
        signals = task.last_signals
        qpos = loop.plant.qpos
        self._rows.append({
            "t": np.full(task.n, self.time), "position": qpos[:, 0:3].copy(), "quat": qpos[:, 3:7].copy(),
            "reference": task.reference(), "y_true": y_true[:, :4].copy(), "y_meas": y_meas[:, :4].copy(),
            "thrusts": loop.plant.thrusts, "f_true": signals["f_actuator"][:, : len(task.estimated)].copy(),
            "f_hat": signals["f_hat"][:, : len(task.estimated)].copy(),
        })  # fmt: skip
        for i in np.nonzero(~np.equal(loop.terminated, None))[0].tolist():
            self.event(i, f"episode {self.episodes[i]} ended: {loop.terminated[i]}", "ERROR")
        if len(self._rows) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Send the buffered rows (one ``send_columns`` per entity and env)."""
        if not self._rows:
            return
        rows = {key: np.stack([r[key] for r in self._rows], axis=1) for key in self._rows[0]}  # (N, K, ...)
        self._rows = []
        style = not self._styled
        self._styled = True
        for i, root in enumerate(self.roots):
            times = _time_column(rows["t"][i])
            rec = self.rec
            rec.send_columns(f"{root}world/quad", indexes=[times], columns=rr.Transform3D.columns(
                translation=rows["position"][i], quaternion=quat_wxyz_to_xyzw(rows["quat"][i])))  # fmt: skip
            send_thrust_arrows(rec, times, rows["thrusts"][i], root=root)
            for j, (name, unit) in enumerate(_OUTPUTS):
                for key, what in (("reference", "reference"), ("y_true", "true"), ("y_meas", "measured")):
                    _series(rec, f"{root}plots/outputs/{name}/{what}", times, rows[key][i][:, j],
                            f"{name} {what} ({unit})", _COLORS[what], style=style)  # fmt: skip
            for j, channel in enumerate(self.task.estimated):
                unit = _FAULT_UNITS[channel]
                for key, what in (("f_true", "true"), ("f_hat", "estimated")):
                    _series(rec, f"{root}plots/faults/{channel}/{what}", times, rows[key][i][:, j],
                            f"{channel} fault {what} ({unit})", _COLORS[what], style=style)  # fmt: skip
            for r in range(4):
                _series(rec, f"{root}plots/thrusts/rotor{r + 1}", times, rows["thrusts"][i][:, r],
                        f"rotor {r + 1} thrust (N)", style=style)  # fmt: skip


def _finish(wrapper) -> None:
    """Send what is buffered; a stream the wrapper made is disconnected (a file gets its footer); a web viewer
    started for it stops."""
    wrapper.logger.flush()
    wrapper.rec.flush()
    if wrapper._own:
        wrapper.rec.disconnect()
    if wrapper.web_viewer is not None:
        wrapper.web_viewer.stop()


class RerunLive(gym.Wrapper):
    """Stream every step of a ``QuadFault-v0`` env to Rerun (module docstring).

    Parameters
    ----------
    env
        ``gym.make("quadsim:QuadFault-v0", ...)`` (any wrapping; its ``unwrapped`` is a QuadFaultEnv).
    recording, path, spawn, web
        Where the stream goes (one of them): a ``rerun.RecordingStream``, a ``.rrd`` file, a viewer spawned here, or
        Rerun's web viewer served here (its URL printed on stderr; ``self.web_viewer`` is the
        :class:`~quadsim.simulation.web_viewer.WebViewer`, stopped at ``close()``).
    web_host
        With ``web=True``: the IP address the web viewer listens on (default 127.0.0.1, this machine only).
    flush_every
        Agent steps buffered between sends.
    """

    def __init__(self, env: gym.Env, *, recording: rr.RecordingStream | None = None, path: str | Path | None = None,
                 spawn: bool = False, web: bool = False, web_host: str = "127.0.0.1",
                 flush_every: int = DEFAULT_FLUSH_EVERY) -> None:  # fmt: skip
        super().__init__(env)
        task = getattr(env.unwrapped, "task", None)
        if task is None or task.n != 1:
            raise ValueError("RerunLive wraps a QuadFault-v0 env (gym.make('quadsim:QuadFault-v0')); for a vector "
                             "env use RerunLiveVector")  # fmt: skip
        self.rec, self.web_viewer = _stream(recording, path, spawn, web, web_host, "quadsim-live", blueprint())
        self._own = recording is None  # a stream made here is closed here (a file's footer is written then)
        self.logger = LiveLogger(task, self.rec, [""], flush_every)

    def reset(self, **kwargs) -> tuple[Any, dict]:
        self.logger.flush()
        out = self.env.reset(**kwargs)
        self.logger.started([0])
        return out

    def step(self, action):
        out = self.env.step(action)
        self.logger.stepped()
        return out

    def close(self) -> None:
        _finish(self)
        super().close()


class RerunLiveVector(gym.vector.VectorWrapper):
    """Stream every step of the native vector env (``gym.make_vec("quadsim:QuadFault-v0", num_envs=N,
    vectorization_mode="vector_entry_point")``) to Rerun, env i under ``vehicles/{i}/`` (same arguments as
    :class:`RerunLive`). Each episode's end is logged at the step that ends it and its successor's start at its
    reset: the same step in ``SAME_STEP`` autoreset, the next step in ``NEXT_STEP`` (the default), the call of
    ``reset(options={"reset_mask": ...})`` in ``DISABLED``."""

    def __init__(self, env: gym.vector.VectorEnv, *, recording: rr.RecordingStream | None = None,
                 path: str | Path | None = None, spawn: bool = False, web: bool = False, web_host: str = "127.0.0.1",
                 flush_every: int = DEFAULT_FLUSH_EVERY) -> None:  # fmt: skip
        super().__init__(env)
        task = getattr(env.unwrapped, "task", None)
        if task is None:
            raise ValueError("RerunLiveVector wraps QuadFault-v0's native vector env (vector_entry_point)")
        ids = [str(i) for i in range(task.n)]
        self.rec, self.web_viewer = _stream(recording, path, spawn, web, web_host, "quadsim-live", batch_blueprint(ids))
        self._own = recording is None
        self.logger = LiveLogger(task, self.rec, [f"vehicles/{i}/" for i in ids], flush_every)
        self._mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self._pending = np.zeros(task.n, dtype=bool)  # NEXT_STEP: the envs the next step resets

    def reset(self, **kwargs):
        self.logger.flush()
        mask = (kwargs.get("options") or {}).get("reset_mask")  # read before a wrapper below pops it
        ids = np.arange(self.num_envs) if mask is None else np.nonzero(mask)[0]
        out = self.env.reset(**kwargs)
        self._pending[ids] = False
        self.logger.started(ids)
        return out

    def step(self, actions):
        out = self.env.step(actions)
        _, _, terminated, truncated, info = out
        self.logger.stepped()  # logs the terminations the loop still holds (NEXT_STEP, DISABLED)
        terminated, truncated = np.asarray(terminated), np.asarray(truncated)
        if self._mode is gym.vector.AutoresetMode.SAME_STEP:
            ended = np.nonzero(terminated | truncated)[0]
            if ended.size:  # reset within this step, so the loop already flies their next episode
                reasons = info.get("final_info", {}).get("termination", np.full(self.num_envs, None))
                for i in ended.tolist():
                    self.logger.event(i, f"episode {self.logger.episodes[i]} ended: {reasons[i] or 'time limit'}",
                                      "ERROR")  # fmt: skip
                self.logger.started(ended)
            return out
        restarted = np.nonzero(self._pending)[0]
        if restarted.size:  # NEXT_STEP: reset by this step instead of stepped
            self.logger.started(restarted)
        for i in np.nonzero(truncated & ~terminated)[0].tolist():
            self.logger.event(i, f"episode {self.logger.episodes[i]} ended: time limit", "ERROR")
        if self._mode is gym.vector.AutoresetMode.NEXT_STEP:
            self._pending = terminated | truncated
        return out

    def close(self, **kwargs) -> None:
        _finish(self)
        super().close(**kwargs)
