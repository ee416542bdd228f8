"""The site's figures, drawn from flights flown here (never hand-made): ``make docs`` calls :func:`make`.

The README's picture is ``docs/assets/paper1-ftc-on-off.png``, committed as this command draws it:
``.venv/bin/python docs/gen/gen_figures.py docs/assets --only paper1-ftc-on-off.png``.

- ``paper1-fault-estimates.png``: paper scenario 1 (onsets moved 48 s earlier, as examples/fault_scenario.py),
  the true actuator faults and the PI observer's estimates.
- ``paper1-ftc-on-off.png``: the same flight with and without fault-tolerant control, tracking error of each
  output.
- ``chase-camera.png``: one 640 x 480 frame of that flight from the ``chase`` camera
  (:func:`quadsim.simulation.video.render_frames`, offscreen through EGL).
"""

from __future__ import annotations

import os
from pathlib import Path

FIGURES = ("paper1-fault-estimates.png", "paper1-ftc-on-off.png", "chase-camera.png")


def make(out: Path, *, force: bool = False, only: tuple[str, ...] = FIGURES) -> list[str]:
    """Draw the figures of ``only`` missing from ``out`` (all of them with ``force``); returns the names drawn."""
    unknown = sorted(set(only) - set(FIGURES))
    if unknown:
        raise ValueError(f"gen_figures: unknown figure(s) {unknown}; the figures are {list(FIGURES)}")
    todo = [name for name in only if force or not (out / name).is_file()]
    if not todo:
        return []
    os.environ.setdefault("MUJOCO_GL", "egl")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from quadsim.faults import preset
    from quadsim.simulation import SimulationConfig, simulate

    out.mkdir(parents=True, exist_ok=True)
    schedule = preset("paper-1", time_shift=-48.0)
    flights = {ftc: simulate(SimulationConfig(duration=8.0, faults=schedule, ftc=ftc)) for ftc in (True, False)}
    on = flights[True]
    if "paper1-fault-estimates.png" in todo:
        fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True, constrained_layout=True)
        for k, (ax, channel) in enumerate(zip(axes.flat, on.channels, strict=False)):
            ax.plot(on.t, on.f_true[:, k], label="true fault")
            ax.plot(on.t, on.f_hat[:, k], "--", label="PI observer's estimate")
            ax.set_title(f"channel {channel}")
            ax.grid(alpha=0.3)
        axes[0, 0].legend()
        for ax in axes[1]:
            ax.set_xlabel("t (s)")
        fig.suptitle("paper scenario 1 (onset at 2 s): actuator faults and their estimates")
        fig.savefig(out / "paper1-fault-estimates.png", dpi=90)
        plt.close(fig)
    if "paper1-ftc-on-off.png" in todo:
        names = ("z (m)", "phi (rad)", "theta (rad)", "psi (rad)")
        fig, axes = plt.subplots(1, 4, figsize=(12, 3), constrained_layout=True)
        for ftc, rollout in flights.items():
            error = rollout.y_true - rollout.reference
            for j, ax in enumerate(axes):
                ax.plot(rollout.t, error[:, j], label=f"FTC {'on' if ftc else 'off'}")
        for j, ax in enumerate(axes):
            ax.set_title(f"error {names[j]}")
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
        axes[0].legend()
        status = flights[False].terminated or "flew the whole run"
        fig.suptitle(f"paper scenario 1: tracking error with FTC (flew the whole run) and without ({status})")
        fig.savefig(out / "paper1-ftc-on-off.png", dpi=90)
        plt.close(fig)
    if "chase-camera.png" in todo:
        from quadsim.simulation.video import render_frames

        frame = render_frames(on, fps=1)[-1]
        plt.imsave(out / "chase-camera.png", np.ascontiguousarray(frame))
    return todo


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Redraw the site's figures (all, or those named).")
    parser.add_argument("out", type=Path, nargs="?", default=Path("out/docs-assets"), help="folder (out/docs-assets)")
    parser.add_argument("--only", nargs="+", default=list(FIGURES), choices=FIGURES, help="these figures only")
    args = parser.parse_args()
    print(make(args.out, force=True, only=tuple(args.only)))
