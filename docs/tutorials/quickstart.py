# %% [markdown]
# # Quickstart: fipwc from Python
#
# A study in a few lines, its results with pandas, a figure, and a controller of your own compared with PD on
# the same runs. This file is a Jupytext "percent" notebook: open it in Jupyter (with jupytext) or run it as a
# script; the test suite runs it (`tests/test_tutorial.py`) with small run counts.

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen needed
import matplotlib.pyplot as plt
import numpy as np

import fipwc_cli
from fipwc_cli.controllers.base import Controller

OUT = Path(os.environ.get("FIPWC_TUTORIAL_OUT", "outputs/tutorial"))
RUNS = int(os.environ.get("FIPWC_TUTORIAL_RUNS", "1000"))  # the test runs fewer
FAST = [f"sim.duration={os.environ.get('FIPWC_TUTORIAL_DURATION', '10')}", "threads=1"]

# %% [markdown]
# ## A study: the PD law over RUNS runs of seed 0, without the cart drift
# `run_study` is `fipwc mc`: the same config gives the same study, reused if it is stored.

# %%
pd_study = fipwc_cli.run_study(controller="pd", runs=RUNS, seed=0, overrides=["disturbance=no_zdot", *FAST],
                               out=OUT)
print(pd_study.path)
r = pd_study.summary["reward"]
print(f"mean {r['mean']:.3f}, 95% CI [{r['ci95_low']:.3f}, {r['ci95_high']:.3f}], diverged {r['diverged']}")

# %% [markdown]
# ## Its results with pandas: one row per run

# %%
df = pd_study.results
print(df[["run", "k1", "k2", "reward", "diverged", "max_abs_theta_deg"]].head())
print(df.groupby("open_loop_stable")["reward"].describe())

# %% [markdown]
# ## A figure: the reward against the tip spring's stiffness k1

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.scatter(df["k1"], -df["reward"], s=6)
ax.set(xlabel="k1 [N/m]", ylabel="cost per run (−reward)", yscale="log", title="PD, no d_ż")
fig.tight_layout()
fig.savefig(OUT / "pd_cost_vs_k1.png", dpi=100)

# %% [markdown]
# ## One episode's trajectory

# %%
traj = fipwc_cli.simulate(controller="pd", run=3, overrides=["disturbance=no_zdot", *FAST])
print(traj[["t", "phi", "theta", "force"]].tail(3))


# %% [markdown]
# ## A controller of your own, compared with PD on the same runs
# A controller subclasses `Controller` (the contract in `fipwc_cli/controllers/base.py`): states (N, 6) →
# requested forces (N,) in newtons. Here: PD on the angles plus a little cart-velocity damping. The engine
# (`fipwc_cli.sim.batch.rollout`) runs it over the same plants and gusts as the PD study (common random numbers).

# %%
class DampedPD(Controller):
    name = "damped_pd"

    def __init__(self, pd_law, damping: float) -> None:
        self.pd, self.damping = pd_law, damping

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.pd(x) - self.damping * x[:, 1]


from fipwc_cli.builders import scenario_from_cfg  # noqa: E402
from fipwc_cli.sim.batch import rollout  # noqa: E402
from fipwc_cli.validate import compose  # noqa: E402

sc = scenario_from_cfg(compose(["disturbance=no_zdot", *FAST]))
mine = rollout(DampedPD(fipwc_cli.load_controller("pd"), damping=0.5), sc, 0, np.arange(RUNS)).reward
gain = mine - df.sort_values("run")["reward"].to_numpy()
print(f"damped PD {mine.mean():.2f} against PD {df['reward'].mean():.2f}: better on {(gain > 0).sum()}/{RUNS} runs")
