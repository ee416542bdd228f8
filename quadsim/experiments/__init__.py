"""The experiments: the paper's reproduction (:mod:`~quadsim.experiments.reproduction`), training
(:mod:`~quadsim.experiments.training`), the evaluation of controllers (:mod:`~quadsim.experiments.evaluation`) and
the PID step responses (:mod:`~quadsim.experiments.step_response`). Each is a command of ``quadsim``.
"""
