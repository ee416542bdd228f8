"""Gymnasium environments of quadsim (installed as ``quadsim.envs``)."""
