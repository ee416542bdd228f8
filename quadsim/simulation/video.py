"""Videos of rollouts: an mp4 of a flown :class:`~quadsim.simulation.Rollout`, rendered offscreen by MuJoCo.

:func:`save_video` replays the rollout's recorded poses (``position``, ``quat``) in the vehicle's model, one frame
every ``1 / fps`` s of simulated time, through :class:`mujoco.Renderer` (headless with ``MUJOCO_GL=egl``), and
writes them with imageio's ffmpeg writer. Frames are ``DEFAULT_WIDTH`` x ``DEFAULT_HEIGHT`` = 640 x 480 pixels unless
asked otherwise, the size of the model's offscreen buffer (``<visual><global offwidth="640" offheight="480">`` in
``assets/quadcopter.xml``); a larger frame enlarges that buffer for the replay. A GL back-end that cannot start raises
:class:`~quadsim.gl_backend.GLBackendError` at the first frame. It needs the ``video`` extra (``pip install
'quadsim[video]'``: moviepy, which Gymnasium's ``RecordVideo`` also uses, and imageio-ffmpeg with its own ffmpeg);
without it a clear ``ImportError`` says so. ``quadsim evaluate --video DIR`` writes one per evaluated episode.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np

from quadsim.gl_backend import offscreen_renderer
from quadsim.physics.model import build_model
from quadsim.physics.params import QuadParams
from quadsim.simulation.atomic import replacing
from quadsim.simulation.loop import Rollout

__all__ = ["DEFAULT_FPS", "DEFAULT_HEIGHT", "DEFAULT_WIDTH", "iter_frames", "parse_size", "render_frames", "save_video"]

#: Frames per second of simulated time.
DEFAULT_FPS = 30
#: Frame size (px): the offscreen buffer of the vehicle's model.
DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 480
#: Frame sides of a video (px): at least 16, at most 4096, multiples of 8 (the H.264 writer's macro block).
MIN_SIDE, MAX_SIDE, SIDE_MULTIPLE = 16, 4096, 8


def _check_size(width: object, height: object, *, multiple: int = 1) -> None:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int) or not MIN_SIDE <= value <= MAX_SIDE:
            raise ValueError(f"{name} must be an integer in [{MIN_SIDE}, {MAX_SIDE}] px, got {value!r}")
        if value % multiple:
            raise ValueError(f"{name} must be a multiple of {multiple} px (the H.264 macro block), got {value}")


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` (e.g. ``"640x480"``) as ``(width, height)`` in pixels, checked as a video's size.

    Raises
    ------
    ValueError
        Not two integers joined by ``x``, or a side outside [16, 4096] px or not a multiple of 8.
    """
    parts = str(text).lower().split("x")
    try:
        width, height = (int(part) for part in parts)
    except ValueError:
        raise ValueError(f"video size must be WIDTHxHEIGHT in pixels (e.g. 640x480), got {text!r}") from None
    _check_size(width, height, multiple=SIDE_MULTIPLE)
    return width, height


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  the writer's ffmpeg
    except ImportError as exc:
        raise ImportError(
            f"writing videos needs the video extra: pip install 'quadsim[video]' (moviepy, imageio-ffmpeg); {exc}"
        ) from None
    return imageio


def iter_frames(
    rollout: Rollout,
    *,
    params: QuadParams | None = None,
    fps: int = DEFAULT_FPS,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    camera: str = "chase",
) -> Iterator[np.ndarray]:
    """The (height, width, 3) uint8 frames of ``rollout`` seen from ``camera`` (``chase`` follows the vehicle,
    ``overview`` is fixed), one every ``1 / fps`` s of simulated time, rendered one at a time; ``width`` and
    ``height`` in [16, 4096] px (beyond the model's 640 x 480 offscreen buffer the buffer is enlarged). Bad
    arguments raise ValueError before the first frame."""
    if rollout.t.size == 0 or rollout.position.shape[0] != rollout.t.size:
        raise ValueError("render_frames: the rollout must have recorded t, position and quat (record them)")
    if not (isinstance(fps, int) and fps >= 1):
        raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
    _check_size(width, height)
    model = build_model(params)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        camera_id = model.camera(camera).id
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"camera must be one of {names}, got {camera!r}") from None
    times = np.arange(rollout.t[0], rollout.t[-1] + 1e-12, 1.0 / fps)
    rows = np.minimum(np.searchsorted(rollout.t, times - 1e-12), rollout.t.size - 1)
    return _render(model, camera_id, rollout, rows, width, height)


def _render(model: mujoco.MjModel, camera_id: int, rollout: Rollout, rows: np.ndarray, width: int, height: int):
    data = mujoco.MjData(model)
    with offscreen_renderer(model, height=height, width=width) as renderer:
        for k in rows:
            data.qpos[0:3] = rollout.position[k]
            data.qpos[3:7] = rollout.quat[k]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera_id)
            yield renderer.render()


def render_frames(rollout: Rollout, **kwargs) -> np.ndarray:
    """(F, height, width, 3) uint8: every frame of :func:`iter_frames` (same keyword arguments) at once."""
    return np.stack(list(iter_frames(rollout, **kwargs)))


def save_video(
    rollout: Rollout,
    path: str | Path,
    *,
    params: QuadParams | None = None,
    fps: int = DEFAULT_FPS,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    camera: str = "chase",
) -> Path:
    """Write the mp4 of ``rollout`` (:func:`iter_frames`, one frame in memory at a time) to ``path`` (its folder
    created), atomically (:func:`quadsim.simulation.atomic.replacing`). Returns ``path``.

    ``width`` x ``height`` is the video's size in pixels, each side a multiple of 8 in [16, 4096] (default
    640 x 480); a ValueError names a side outside that before anything renders."""
    _check_size(width, height, multiple=SIDE_MULTIPLE)
    imageio = _imageio()
    frames = iter_frames(rollout, params=params, fps=fps, width=width, height=height, camera=camera)
    with replacing(path) as tmp, imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)
    return Path(path)
