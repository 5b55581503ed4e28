"""Experiments: the paper's Section 6 reproduced from built-in scenarios.

``smcspo reproduce`` (:mod:`smcspo.experiments.reproduce`) runs the six experiments
(``paper/*`` scenarios), the PID comparison of Fig. 10 and the diagnostic runs, and
writes the report. Its parts, in pipeline order: :mod:`~smcspo.experiments.plan` (which
runs), :mod:`~smcspo.experiments.probe` (signals inside the loop),
:mod:`~smcspo.experiments.metrics` (the numbers), :mod:`~smcspo.experiments.figures`
and :mod:`~smcspo.experiments.report`. :mod:`~smcspo.experiments.hydraulic` puts the
paper scenarios on the physical slave.
"""
