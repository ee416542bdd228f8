"""Videos of rollouts: an mp4 of a flown :class:`~quadsim.simulation.Rollout`, rendered offscreen by MuJoCo.

:func:`save_video` replays the rollout's recorded poses (``position``, ``quat``) in the vehicle's model, one frame
every ``1 / fps`` s of simulated time, through :class:`mujoco.Renderer` (headless with ``MUJOCO_GL=egl``), and
writes them with imageio's ffmpeg writer. It needs the ``video`` extra (``pip install 'quadsim[video]'``: moviepy,
which Gymnasium's ``RecordVideo`` also uses, and imageio-ffmpeg with its own ffmpeg); without it a clear
``ImportError`` says so. ``quadsim evaluate --video DIR`` writes one per evaluated episode.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import mujoco
import numpy as np

from quadsim.physics.model import build_model
from quadsim.physics.params import QuadParams
from quadsim.simulation.loop import Rollout

__all__ = ["DEFAULT_FPS", "render_frames", "save_video"]

#: Frames per second of simulated time.
DEFAULT_FPS = 30


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  the writer's ffmpeg
    except ImportError as exc:
        raise ImportError(
            f"writing videos needs the video extra: pip install 'quadsim[video]' (moviepy, imageio-ffmpeg); {exc}"
        ) from None
    return imageio


def render_frames(
    rollout: Rollout,
    *,
    params: QuadParams | None = None,
    fps: int = DEFAULT_FPS,
    width: int = 320,
    height: int = 240,
    camera: str = "chase",
) -> np.ndarray:
    """(F, height, width, 3) uint8 frames of ``rollout`` seen from ``camera`` (``chase`` follows the vehicle,
    ``overview`` is fixed), one every ``1 / fps`` s of simulated time."""
    if rollout.t.size == 0 or rollout.position.shape[0] != rollout.t.size:
        raise ValueError("render_frames: the rollout must have recorded t, position and quat (record them)")
    if not (isinstance(fps, int) and fps >= 1):
        raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
    model = build_model(params)
    data = mujoco.MjData(model)
    try:
        camera_id = model.camera(camera).id
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"camera must be one of {names}, got {camera!r}") from None
    times = np.arange(rollout.t[0], rollout.t[-1] + 1e-12, 1.0 / fps)
    rows = np.minimum(np.searchsorted(rollout.t, times - 1e-12), rollout.t.size - 1)
    frames = np.empty((rows.size, height, width, 3), dtype=np.uint8)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for f, k in enumerate(rows):
            data.qpos[0:3] = rollout.position[k]
            data.qpos[3:7] = rollout.quat[k]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera_id)
            frames[f] = renderer.render()
    return frames


def save_video(
    rollout: Rollout,
    path: str | Path,
    *,
    params: QuadParams | None = None,
    fps: int = DEFAULT_FPS,
    width: int = 320,
    height: int = 240,
    camera: str = "chase",
) -> Path:
    """Write the mp4 of ``rollout`` (:func:`render_frames`) to ``path`` (its folder created), atomically: a
    temporary file beside it replaces ``path`` only once complete. Returns ``path``."""
    imageio = _imageio()
    frames = render_frames(rollout, params=params, fps=fps, width=width, height=height, camera=camera)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp.mp4")
    try:
        with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=8) as writer:
            for frame in frames:
                writer.append_data(frame)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
