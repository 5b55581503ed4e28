# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A small robustness sweep
#
# The paper claims that SMCSPO is robust to the slave's model error. A sweep runs the
# same scenario over a grid or random draws of its keys. This one is small: SMCSPO
# against the PID baseline over five slave-inertia ratios (true / model), on the
# end-effector experiment shortened to 15 s. The built-in sweep
# `robustness-smcspo-vs-pid` is the full version (`smcspo sweep robustness-smcspo-vs-pid`).

# %%
import smcspo
from smcspo.sweep import Sweep

sweep = Sweep({
    "name": "notebook-robustness",
    "base": "paper/end-effector",
    "set": {"duration_s": 15.0, "controller.pid.bandwidth": 13.0},
    "vary": {
        "controller.kind": {"values": ["smcspo", "pid"]},
        "mismatch.slave_inertia": {"values": [0.5, 0.71, 1.0, 1.41, 2.0]},
    },
}, workers=1)
table = sweep.run()
print(len(table), "runs")

# %% [markdown]
# One row a run: the values varied, then the summary's metrics per joint.

# %%
cols = ["controller.kind", "mismatch.slave_inertia", "end_effector.max_abs_error_deg"]
pivot = table[cols].pivot(index="mismatch.slave_inertia", columns="controller.kind",
                          values="end_effector.max_abs_error_deg")
print(pivot.round(3))
# every run finished
assert not table["diverged"].any()
