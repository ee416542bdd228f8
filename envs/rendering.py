"""Rendering one vehicle of a batch: offscreen frames (``rgb_array``, headless through EGL) or MuJoCo's viewer."""

from __future__ import annotations

import numpy as np

__all__ = ["VehicleRenderer"]


class VehicleRenderer:
    """Renders one vehicle of a :class:`~quadsim.physics.batch_plant.BatchPlant`: offscreen frames or the MuJoCo
    viewer."""

    def __init__(self, plant, *, width: int, height: int) -> None:
        self.plant = plant
        self.width, self.height = width, height
        self._renderer = self._viewer = self._data = None

    def rgb_array(self, vehicle: int) -> np.ndarray:
        """An (height, width, 3) uint8 frame of ``vehicle`` from its ``chase`` camera."""
        model = self.plant.get_model(vehicle)
        if self._renderer is None:
            import mujoco  # quadsim/__init__.py chose MUJOCO_GL=egl on a headless machine

            try:
                self._renderer = mujoco.Renderer(model, self.height, self.width)
            except Exception as exc:  # the GL back-end is the usual culprit on headless machines
                raise RuntimeError(
                    f"offscreen rendering failed ({exc}); on a headless machine set MUJOCO_GL=egl (Mesa EGL) "
                    "or MUJOCO_GL=osmesa (Debian package libosmesa6) before importing mujoco"
                ) from exc
        self._data = self.plant.get_data(vehicle, self._data)
        self._renderer.update_scene(self._data, camera="chase")
        return self._renderer.render()

    def show(self, vehicle: int) -> None:
        """Show ``vehicle`` in MuJoCo's passive viewer (needs a display)."""
        self._data = self.plant.get_data(vehicle, self._data)
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.plant.get_model(vehicle), self._data)
        self._viewer.sync()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
