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
# # The paper's end-effector experiment
#
# Experiment 1 of the paper's Section 6 (Fig. 11-12): the operator moves the master's
# end effector through its range in free motion, and the hydraulic slave follows it
# under SMCSPO. The built-in scenario `paper/end-effector` sets what the paper used
# (Tables 2 and 3, the filtered desired trajectory, the sensors' noise and quantisation,
# a mismatch of the slave's damping); its comments say why each value was chosen.
#
# Open this script as a notebook with `jupytext --to notebook paper_end_effector.py`,
# or run it as it is: `python paper_end_effector.py`.

# %%
import matplotlib

matplotlib.use("Agg")  # no window; the figures are written to files

import smcspo
from smcspo.paper import TABLE4

sc = smcspo.load_scenario("paper/end-effector")
print(sc.description)

# %% [markdown]
# One call runs the whole loop of Fig. 5 at 1 kHz for 30 s. The first run in a fresh
# environment compiles the kernels (announced on stderr) and caches them.

# %%
result = smcspo.simulate(sc)
result

# %% [markdown]
# The paper's Table 4 gives the largest master-slave error of this experiment. The
# summary holds the same number per joint (`max_abs_error_deg`, slave minus master).

# %%
summary = result.summary()
paper = TABLE4["end_effector"].max_error_deg
sim = summary["end_effector"]["max_abs_error_deg"]
print(f"end effector: maximum error {sim:.3f} deg in simulation, {paper:g} deg in the paper")
assert sim <= paper, "the single run meets the paper's Table 4 (README, 'Set-up')"

# %% [markdown]
# The master's and the slave's angles over the run (Fig. 11), and the error (Fig. 12).

# %%
fig = result.plot("trajectories")
fig.savefig("paper_end_effector_trajectories.png", dpi=80)
fig = result.plot("error")
fig.savefig("paper_end_effector_error.png", dpi=80)

# %% [markdown]
# The log is a pandas DataFrame in degrees and N m, as `log.parquet` holds it.

# %%
df = result.to_pandas(index="time")
df[["theta_m_deg.end_effector", "theta_s_deg.end_effector", "error_deg.end_effector"]].describe()
