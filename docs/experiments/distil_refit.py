"""The anchored DAgger student refitted from scratch, with compressed inputs (with d_ż).

distil_anchor.py's rounds fine-tune one net, whose standardisation dates from distil_ce.py's first rows. Its tail
(distil_guard.py: spins, links a full turn away, cart runaways) starts where the cart drifts off: on net_a6's
unseen tail runs (rows_a7t, seed 1002) its force misses the teacher's by 15.7 N RMS where |z| or |ż| > 3 (labels'
RMS 15.0 N), against 3.2 N on the normal rows of runs it drove (rows_a7a, also unseen); on its own tail rows
(rows_a6t, seen five times) 4.7 N. It fits a runaway it has seen and has not learnt the runaway it has not. One
guess: standardised on the normal rows, a cart 10 m out is 6 standard deviations off, 50 m is 30, and the tanh
units saturate there.

The refit compresses z, ż, φ, φ̇, θ, θ̇ and the law's force, c = s·asinh(x / s) (s = 2 m, 2 m/s, π rad, 5 rad/s, π,
5 rad/s, 20 N: linear within ±s, logarithmic past it; distil_ce.squash), standardises on the compressed rows and
fits a fresh net (distil_ce.train: 40 epochs, lr 1e-3, cosine) on the anchored rows. ``fit`` prints the error
on files it did not train on, in the three regions above.

    python docs/experiments/distil_refit.py train OUT SEED SQUASH ROWS...   (SQUASH: 1 or 0; "rows.npz*5": 5 copies)
    python docs/experiments/distil_refit.py fit NET ROWS...
    python docs/experiments/distil_refit.py trace 10000 879 /tmp/anc/net_a6.pt   (the student's run every 0.25 s, with
        the anchored teacher's label at each state: the student drives, through torch)

Result: the guess is wrong, and a refit loses the lineage. Compressed or not, a fresh net misses the unseen
runaways almost as much (13.44 and 14.05 N RMS where the cart is far, net_a6 15.68 N): the tail's states are
rare and each run's are its own, so rows from other runs do not carry over. And though the refits fit the rows
better (held-out 2.42 and 2.43 N; net_a6's fine-tunes ended at 2.75 N), they drive worse on the same 2,000 validation
runs: medians −222.53 and −216.29, means −259.88 and −248.02, 13 and 16 runs below −1,000, against net_a6's
−206.74, −227.11 and 9. The anchored labels are the improvement of one net's own runs, and a net fitted to them
from scratch is not that net. So the rounds go on fine-tuning the lineage.

The log (distil_refit.log) has two nets fitted on rows_a1-a7 and rows_a6t*5 (not rows_a7t): n_T (compressed) and
n_C (the same rows and seed, uncompressed), their errors on rows_a7t (unseen), rows_a6t and rows_a7a, and both
on 2,000 validation runs (distil_eval.py run NET 10000 0:2000 none OUT), after an ensemble of rounds 5-7 there.
"""

from __future__ import annotations

import sys

import distil_ce
import numpy as np
import torch
from distil_anchor import Anchored
from distil_ce import Net, ctrl, load_rows, runs_of

from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
__all__ = ["Net"]
SCALE = np.array([2.0, 2.0, np.pi, 5.0, np.pi, 5.0] + [0.0] * 13 + [20.0], dtype=np.float32)  # 20 inputs


def train(out: str, seed: int, compress: bool, files: list[str], epochs: int = 40) -> None:
    distil_ce.train(out, files, epochs, seed=seed, scale=SCALE if compress else None,
                    note=f"seed {seed}, compressed inputs: {compress}")


def rms(e: np.ndarray, m: np.ndarray) -> str:
    return f"{np.sqrt((e[m] ** 2).mean()):.2f} N ({m.sum()} rows)" if m.any() else "none"


def fit(net_path: str, files: list[str]) -> None:
    """The net's RMS force error [N] on each file, overall and in three regions: normal, cart far (|z| or |ż| > 3),
    spin (|φ̇| or |θ̇| > 15 rad/s)."""
    net = torch.load(net_path, weights_only=False)
    for name in files:
        f, u = load_rows([name])
        with torch.no_grad():
            e = 20 * net(torch.from_numpy(f)).numpy() - u
        far = (np.abs(f[:, 0]) > 3) | (np.abs(f[:, 1]) > 3)
        spin = (np.abs(f[:, 3]) > 15) | (np.abs(f[:, 5]) > 15)
        norm = ~far & ~spin

        print(f"{net_path} on {name}: all {rms(e, np.ones(len(f), bool))}; normal {rms(e, norm)}; cart far "
              f"{rms(e, far)}; spin {rms(e, spin)}", flush=True)


def trace(seed: int, runs: np.ndarray, net_path: str) -> None:
    """The student's runs every 25 steps: state, its force and the anchored teacher's label there [N]."""
    net = torch.load(net_path, weights_only=False)
    d, sc = ctrl(seed, net, 0.0, cls=Anchored)
    d.anchor, d.anchor_iterations = net, 10
    r = rollout(d, sc, seed, runs, record=True)
    x, F, U = r.trajectory["x"], r.trajectory["force"], np.stack(d.rows_u, 1)
    for i, run in enumerate(runs):
        print(f"seed {seed} run {run}, {net_path} drives: reward {r.reward[i]:.1f}")
        for k in range(0, F.shape[1], 25):
            z, zd, ph, phd, th, thd = x[i, k]
            print(f"  t {k * 0.01:5.2f} s: z {z:7.2f} ż {zd:6.2f} φ {ph / np.pi:6.2f}π φ̇ {phd:6.1f} "
                  f"θ {th / np.pi:6.2f}π θ̇ {thd:6.1f}; student {F[i, k]:6.1f} N, teacher {U[i, k]:6.1f} N", flush=True)


if __name__ == "__main__":
    cmd, *a = sys.argv[1:]
    if cmd == "train":
        train(a[0], int(a[1]), a[2] == "1", a[3:])
    elif cmd == "trace":
        trace(int(a[0]), runs_of(a[1]), a[2])
    else:
        fit(a[0], a[1:])
