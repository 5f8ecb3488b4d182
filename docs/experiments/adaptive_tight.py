"""Why controller=adaptive still falls without d_ż, and the design weights behind controller=adaptive_tight.

Tuning seeds only (1000 for the diagnosis and the choice, 1001 and 1002 to check it); evaluation seed 0 is not read.
Parts (each prints a Markdown table; the log is docs/experiments/adaptive_tight.log):

* ``falls``: the adaptive law's runs below −10 without d_ż on runs 0-1999 of seed 1000, their share of the mean, each
  run's drawn k1, k2 and the nonlinear law's reward on it; then one falling run step by step (the filter has the
  plant by step 5, the LQR holds φ but lets θ drift with tenths of a newton until it passes 0.5 rad).
* ``modes``: the open-loop modes of the linearised plant against k1 and k2, with each mode's controllability (the
  PBH measure |wᵢᵀB| / |wᵢ| of its left eigenvector wᵢ): near k1 ≈ 0.58 N/m (and k2 ≈ 1.3 N/m) one link mode is
  slow, lightly damped and weakly controllable.
* ``grid``: the LQR's φ and θ weights on a 3 × 3 grid (and the reward's own weights), runs 0-1999 of seed 1000.
* ``verify``: the chosen weights against the shipped ones on runs 0-1999 of seeds 1001 and 1002, without and with d_ż.

    python docs/experiments/adaptive_tight.py [falls|modes|grid|verify ...]   (all four: about 6 min on one core)
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.model.linearize import linearize
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

RUNS = np.arange(2000)
FALL = -10.0  # a run below this has let a link fall (a held run costs about −0.04)
SHIPPED_Q = "[0.1,0.5,1.0,1.0,1.2,1.0]"  # the reward's weights: controller=adaptive's design weights (Q: null)
CHOSEN_Q = "[0.1,0.5,10.0,1.0,100.0,1.0]"  # conf/controller/adaptive_tight.yaml


def build(controller: str, scenario: str, *overrides: str):
    cfg = compose([f"controller={controller}", f"disturbance={scenario}", *overrides])
    sc = scenario_from_cfg(cfg)
    return controller_from_cfg(cfg, sc), sc


def score(seed: int, scenario: str, q: str) -> tuple[np.ndarray, object, float]:
    ctrl, sc = build("adaptive", scenario, f"controller.Q={q}")
    t = time.perf_counter()
    r = rollout(ctrl, sc, seed, RUNS)
    return r.reward, r, time.perf_counter() - t


def row(label: str, w: np.ndarray, secs: float) -> str:
    bad = w < FALL
    return (f"| {label} | {w.mean():.4f} | {np.median(w):.4f} | {bad.sum()} | {w[bad].sum() / w.size:.4f} | "
            f"{w[~bad].mean():.4f} | {secs:.0f} |")


HEAD = ("| Q on [z, ż, φ, φ̇, θ, θ̇] | mean | median | runs < −10 | their share of the mean | mean of the rest | s |\n"
        "|---|---:|---:|---:|---:|---:|---:|")


def falls() -> None:
    seed = 1000
    ad, sc = build("adaptive", "no_zdot")
    nl, _ = build("nonlinear", "no_zdot")
    ra, rn = rollout(ad, sc, seed, RUNS), rollout(nl, sc, seed, RUNS)
    w = ra.reward
    bad = np.where(w < FALL)[0]
    print(f"\n### Falls of controller=adaptive without d_ż, runs 0-1999 of seed {seed}\n")
    print(f"mean {w.mean():.4f}; {bad.size} runs below {FALL:g} carry {w[bad].sum() / w.size:.4f} of it; "
          f"the other {w.size - bad.size} runs average {np.delete(w, bad).mean():.4f}\n")
    print("| run | k1 [N/m] | k2 [N/m] | b3 [N·s/m] | adaptive | nonlinear law | max |φ| ° | max |θ| ° | drift latch |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for i in bad:
        print(f"| {i} | {ra.params['k1'][i]:.3f} | {ra.params['k2'][i]:.3f} | {ra.params['b3'][i]:.2f} | {w[i]:.1f} | "
              f"{rn.reward[i]:.1f} | {ra.max_abs_phi_deg[i]:.0f} | {ra.max_abs_theta_deg[i]:.0f} | "
              f"{bool(ad.latched[i])} |")
    run = 348
    one, sc1 = build("adaptive", "no_zdot")
    one.record = True
    r = rollout(one, sc1, seed, np.array([run]), record=True)
    x, F = r.trajectory["x"][0], r.trajectory["force"][0]
    th = np.stack(one.history["theta"], 1)[0]
    first = int(np.argmax((np.abs(x[:, 2]) > 0.5) | (np.abs(x[:, 4]) > 0.5)))
    print(f"\nRun {run} (true k1 {r.params['k1'][0]:.4f}, k2 {r.params['k2'][0]:.3f}): the filter's estimates, the "
          f"state and the force; θ first passes 0.5 rad at step {first}, reward {r.reward[0]:.2f}\n")
    print("| step | k̂1 | k̂2 | z [m] | φ [rad] | θ [rad] | θ̇ [rad/s] | F [N] |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in (0, 5, 50, 100, 200, 300, 400, 500, 600, 700, first, 999):
        print(f"| {k} | {th[k, 0]:.4f} | {th[k, 1]:.3f} | {x[k, 0]:+.3f} | {x[k, 2]:+.4f} | {x[k, 4]:+.4f} | "
              f"{x[k, 5]:+.3f} | {F[min(k, F.size - 1)]:+.2f} |")


def modes() -> None:
    _, sc = build("adaptive", "no_zdot")
    print("\n### Open-loop modes of the linearised plant (continuous time, s⁻¹) and their controllability\n")
    print("| k2 [N/m] | k1 [N/m] | the tip's mode | its controllability | the other link mode's controllability |")
    print("|---:|---:|---|---:|---:|")
    for k2 in (2.0, 8.0, 17.0):
        for k1 in (0.3, 0.5, 0.58, 0.59, 0.6, 0.65, 0.8, 2.0):
            p = dataclasses.replace(sc.plant, k1=np.array([k1]), k2=np.array([k2]))
            A, B = (np.asarray(m) for m in linearize(p))
            A, B = A.reshape(6, 6), B.reshape(6, 1)
            ev, V = np.linalg.eig(A)
            W = np.linalg.inv(V)
            ctr = np.abs(W @ B).ravel() / np.linalg.norm(W, axis=1)
            # the tip's mode: the one (or pair) whose right eigenvector is mostly θ; the cart's z and ż modes excluded
            tip = np.abs(V[4]) / np.linalg.norm(V, axis=0)
            cart = np.abs(ev) < 1e-9
            cart |= ev.real < -30  # the fast cart-friction mode
            i = int(np.argmax(np.where(cart, -1, tip)))
            other = [j for j in range(6)
                     if not cart[j] and abs(ev[j] - ev[i]) > 1e-9 and abs(ev[j] - ev[i].conj()) > 1e-9]
            print(f"| {k2:g} | {k1:g} | {ev[i].real:+.3f} {ev[i].imag:+.3f}j | {ctr[i]:.3f} | "
                  f"{max(ctr[j] for j in other):.3f} |")


def grid() -> None:
    print("\n### The LQR's angle weights, without d_ż, runs 0-1999 of seed 1000\n")
    print(HEAD)
    w, _, s = score(1000, "no_zdot", SHIPPED_Q)
    print(row(f"{SHIPPED_Q} (the reward's; shipped)", w, s))
    for qt in (30.0, 100.0, 300.0):
        for qp in (1.0, 10.0, 30.0):
            q = f"[0.1,0.5,{qp},1.0,{qt},1.0]"
            w, _, s = score(1000, "no_zdot", q)
            print(row(q, w, s), flush=True)


def verify() -> None:
    for scenario in ("no_zdot", "paper"):
        for seed in (1001, 1002):
            print(f"\n### {scenario}, runs 0-1999 of seed {seed}\n")
            print(HEAD if scenario == "no_zdot" else "| Q | mean | median | s |\n|---|---:|---:|---:|")
            ws = {}
            for q in (SHIPPED_Q, CHOSEN_Q):
                ws[q], _, s = score(seed, scenario, q)
                print(row(q, ws[q], s) if scenario == "no_zdot" else
                      f"| {q} | {ws[q].mean():.4f} | {np.median(ws[q]):.4f} | {s:.0f} |", flush=True)
            d = ws[CHOSEN_Q] - ws[SHIPPED_Q]
            half = 1.96 * d.std(ddof=1) / np.sqrt(d.size)
            print(f"\npaired (chosen − shipped): {d.mean():+.4f} ± {half:.4f} (normal 95%); better on {(d > 0).sum()}, "
                  f"worse on {(d < 0).sum()}")


if __name__ == "__main__":
    register_configs()
    parts = sys.argv[1:] or ["falls", "modes", "grid", "verify"]
    for part in parts:
        {"falls": falls, "modes": modes, "grid": grid, "verify": verify}[part]()
