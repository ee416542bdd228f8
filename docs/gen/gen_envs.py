"""The registered ids (``quadsim.envs.ENV_IDS``) with their keyword defaults and spaces, from making each env."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np


def _space(space) -> str:
    if isinstance(space, gym.spaces.Box):
        low, high = np.unique(space.low), np.unique(space.high)
        bounds = f"[{low[0]:g}, {high[0]:g}]" if low.size == 1 and high.size == 1 else "per-element bounds"
        return f"`Box{space.shape}` {space.dtype}, {bounds}"
    return f"`{space}`"


@functools.cache
def rows() -> list[dict]:
    import quadsim  # noqa: F401  registers the ids
    from quadsim.envs import ENV_IDS

    out = []
    for env_id, defaults in ENV_IDS.items():
        env = gym.make(f"quadsim:{env_id}")
        try:
            out.append({
                "id": env_id, "defaults": defaults, "action": env.action_space, "observation": env.observation_space,
                "render_modes": env.metadata.get("render_modes", []),
                "max_episode_steps": env.spec.max_episode_steps if env.spec else None,
            })  # fmt: skip
        finally:
            env.close()
    return out


def markdown() -> str:
    lines = ["| id | keyword defaults | action space | observation space | render modes |", "|---|---|---|---|---|"]
    for row in rows():
        defaults = ", ".join(f"`{k}={v!r}`" for k, v in row["defaults"].items()) or "(QuadFaultEnv's own)"
        modes = ", ".join(f"`{m}`" for m in row["render_modes"])
        lines.append(
            f"| `{row['id']}` | {defaults} | {_space(row['action'])} | {_space(row['observation'])} | {modes} |"
        )
    lines.append("")
    for row in rows():
        lines += [f"### `{row['id']}`", "", "```text"]
        for name in ("action", "observation"):
            space = row[name]
            lines.append(f"{name}_space: {space.shape} {space.dtype}")
            for bound in ("low", "high"):
                values = np.array2string(getattr(space, bound), precision=4, max_line_width=110, separator=", ")
                lines.append(f"  {bound:4s} = {values}")
        lines += ["```", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
