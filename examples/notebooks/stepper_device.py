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
# # The Stepper driven from Python
#
# `smcspo.Stepper` runs the same compiled kernels as `simulate`, one control period per
# call, so that a Python loop can sit in the middle: read a device, step, apply the
# commands. Here the "device" is the simulator's own world, and the loop checks that
# stepping by hand gives the same log as `simulate`.

# %%
import numpy as np

import smcspo

sc = smcspo.load_scenario("paper/end-effector", overrides={"duration_s": 3.0})
stepper = smcspo.Stepper(sc)
n = stepper.compiled.n_steps
rows = np.empty((n, *stepper.row.shape))
for k in range(n):
    rows[k] = stepper.step()          # signals at the period's start, (N_LOG, 3)
print(stepper.t, "s stepped;", stepper.signal_names[:4], "...")

# %%
result = smcspo.simulate(sc)
theta_s = rows[:, stepper.signal_names.index("theta_s"), :]
same = np.allclose(np.degrees(theta_s), result.to_pandas()[
    [f"theta_s_deg.{j}" for j in smcspo.JOINTS]].to_numpy(), rtol=0, atol=1e-9)
print("Stepper and simulate agree:", same)
assert same

# %% [markdown]
# ## Measurements from outside
#
# `step(y)` takes the period's measured angles, `y` of shape (2, 3) in rad (master,
# slave), in place of the simulated sensors'. A device driver would pass what its
# encoders read; here a second, independent simulation of the same scenario stands in
# for the hardware, with its angles rounded to a 0.01 deg encoder.
# `step_named()` gives the signals by name in SI units.

# %%
device = smcspo.Stepper(sc)          # stands in for the hardware
driver = smcspo.Stepper(sc)          # the stations, fed the device's readings
encoder = np.radians(0.01)
for k in range(1000):
    hw = device.step_named()
    y = np.round(np.stack([hw["theta_m"], hw["theta_s"]]) / encoder) * encoder
    sig = driver.step_named(y)
print("slave command u_s [N m]:", np.round(sig["u_s"], 1))
print("reaction estimate tau_e_hat [N m]:", np.round(sig["tau_e_hat"], 2))

# %% [markdown]
# The stations alone, without the simulated world, are `smcspo.MasterStation` and
# `smcspo.SlaveStation` (see the how-to *Plugging in a device*).
