"""Experiments: the paper's Section 6 reproduced from built-in scenarios.

:mod:`smcspo.experiments.reproduce` runs the six experiments (``paper/*`` scenarios), the
PID comparison of Fig. 10 and the diagnostic runs, and writes the report
(``smcspo reproduce``).
"""
