"""The clairvoyant bound against the causal rows, term by term, on the same runs.

For runs 0..N-1 of a study seed (0 unless ``--seed``) in each scenario, every controller's episode is recorded and
its cost split by the reward's terms: ``cost_i = Σ_k dt · w_i · x_{k+1,i}²`` for the six states (post-disturbance,
raw angles, as the engine scores) and ``Σ_k dt · 0.1 · F_k²`` for the force, over the steps the run is alive (a
diverged run's last step scores the diverged reward, reported as its own column). Prints a markdown table per scenario.

    python docs/experiments/clairvoyant_terms.py --runs 50 > docs/experiments/clairvoyant_terms.log
    python docs/experiments/clairvoyant_terms.py --seed 1001 --runs 100 --scenarios paper \
        --controllers drift_law,ce_ilqr,ce_ilqr_oracle,clairvoyant > docs/experiments/ce_planner_terms_1001.log
"""

from __future__ import annotations

import argparse

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

TERMS = ("z", "ż", "φ", "φ̇", "θ", "θ̇")
# The bound studies' warm starts: the nonlinear law with d_ż, the adaptive law (the best causal row) without it.
BOUND_OVERRIDES = {"no_zdot": ["controller.warm_start=[adaptive]"]}


def terms(controller: str, scenario: str, runs: np.ndarray, overrides: tuple[str, ...] = (), seed: int = 0
          ) -> dict[str, float]:
    """Mean cost per run by term (``overrides``: more config, e.g. a policy's ``controller.path``)."""
    extra = BOUND_OVERRIDES.get(scenario, []) if controller == "clairvoyant" else []
    cfg = compose([f"controller={controller}", f"disturbance={scenario}", f"seed={seed}", *extra, *overrides])
    sc = scenario_from_cfg(cfg)
    return split(rollout(controller_from_cfg(cfg, sc), sc, seed, runs, record=True), sc)


def split(res, sc) -> dict[str, float]:
    """A recorded rollout's mean cost per run by term (module docstring), its total and its force statistics."""
    tr = res.trajectory
    alive = tr["alive"]  # (N, steps): the run was alive at the start of step k
    x, F, dt = tr["x"][:, 1:], tr["force"], sc.sim.dt
    w = np.asarray(sc.reward.weights)
    out = {t: float((dt * w[i] * x[..., i] ** 2 * alive).sum(1).mean()) for i, t in enumerate(TERMS)}
    out["F"] = float((dt * sc.reward.force_weight * F ** 2 * alive).sum(1).mean())
    out["total"] = float(-res.reward.mean())
    out["diverged"] = int(res.diverged.sum())
    out["rms F"] = float(res.rms_force.mean())
    out["saturated %"] = float(100 * res.saturated_frac.mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--controllers", default="nonlinear,adaptive,clairvoyant")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenarios", default="paper,no_zdot")
    a = ap.parse_args()
    runs = np.arange(a.runs)
    for scen in a.scenarios.split(","):
        rows = {c: terms(c, scen, runs, seed=a.seed) for c in a.controllers.split(",")}
        print(f"\n### {scen}: mean cost per run by term, runs 0-{a.runs - 1} of seed {a.seed}\n")
        table(rows)


def table(rows: dict[str, dict]) -> None:
    """Print :func:`split`'s results, one row per controller, as a markdown table."""
    cols = [*TERMS, "F", "total", "rms F", "saturated %", "diverged"]
    print("| controller | " + " | ".join(cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for c, r in rows.items():
        print(f"| {c} | " + " | ".join(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in cols) + " |")


if __name__ == "__main__":
    main()
