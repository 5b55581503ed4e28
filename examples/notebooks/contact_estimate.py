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
# # A contact: the reaction-torque estimate against the truth
#
# The slave has no force sensor: its SPO estimates the environment's reaction torque
# from its perturbation estimate, `tau_e_hat = -J_s psihat_s` less the modelled terms
# (eq. 34-37). A simulation knows the true torque, so it can say how good the estimate
# is. `paper/end-effector-contact` is the paper's experiment 2: the end effector
# presses an object.

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import smcspo

sc = smcspo.load_scenario("paper/end-effector-contact")
result = smcspo.simulate(sc)
ee = result.summary()["end_effector"]
print(f"contact lasts {ee['contact_s']:.2f} s; the estimate's RMS error during contact is "
      f"{ee['rms_tau_e_error_contact_pct']:.2f} % of the peak contact torque")

# %% [markdown]
# The true reaction (`tau_e`, contact plus any injected disturbance) and its estimate,
# in N m, with the time as the index.

# %%
df = result.to_pandas(index="time")
true, est = df["tau_e_Nm.end_effector"], df["tau_e_hat_Nm.end_effector"]
in_contact = df["tau_contact_Nm.end_effector"] != 0.0
err = (est - true)[in_contact]
peak = np.abs(true[in_contact]).max()
print(f"peak contact torque {peak:.0f} N m; largest estimate error in contact "
      f"{np.abs(err).max():.0f} N m")
# the same number as the summary's, computed from the log
rms_pct = 100 * np.sqrt(np.mean(err**2)) / peak
assert abs(rms_pct - ee["rms_tau_e_error_contact_pct"]) < 0.05 * ee["rms_tau_e_error_contact_pct"]

# %%
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.plot(df.index, true, label="true tau_e", color="k")
ax.plot(df.index, est, label="SPO estimate tau_e_hat", color="tab:red", ls="--")
ax.set_xlabel("t [s]")
ax.set_ylabel("end effector [N m]")
ax.legend()
fig.tight_layout()
fig.savefig("contact_estimate.png", dpi=80)

# %% [markdown]
# What the operator feels is `k_f` times the reflected estimate (eq. 40):
# `transparency_rms_error_pct` compares the hand's torque with `k_f tau_e`.

# %%
print({k: ee[k] for k in ("transparency_rms_error_pct", "free_tau_e_hat_max_Nm")})
