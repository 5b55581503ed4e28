"""Benchmarks of smcspo against the alternatives a user would write without it.

Run ``python -m benchmarks``; see :mod:`benchmarks.suite` for what is measured and how.
"""
