"""Controller and estimator plug-ins of quadsim (installed as ``quadsim.agents``)."""
