"""MJCF assets of quadsim (installed as ``quadsim.assets``): ``quadcopter.xml``, filled by :mod:`quadsim.model`."""
