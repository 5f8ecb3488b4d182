"""When does the planner's final posture become predictable from what a student sees? (rows of distil_ce.py)

Round 0 of distil_ce.py (``rows_r0.npz``: the planner drives seed 1004's runs 0-299, every step's inputs stored) gives
each complete run's final posture, (round(φ/π), round(θ/π)) at its last step (0 upright, ±1 hanging on either side;
the reward is on raw angles). At t = 0, 0.5, ..., 5 s a small classifier (one tanh layer of 64, weight decay 1e-3,
400 full-batch Adam steps) predicts that posture from the student's inputs at t, scored by 5-fold cross-validation
over runs, against the majority class's share and against "the posture now" (the angles at t, rounded the same way).
If the posture were readable from the inputs early, a student could first classify the posture and then follow a
smooth law per posture. 293 runs is little data for 8 classes, so these shares are rough.

    python docs/experiments/distil_posture.py /tmp/dis/rows_r0.npz > docs/experiments/distil_posture.log
"""

from __future__ import annotations

import collections
import sys

import numpy as np
import torch

torch.set_num_threads(1)


def main(rows: str) -> None:
    F = np.load(rows)["f"]
    k = np.rint(F[:, 17] * 1000).astype(int)
    run = np.r_[0, np.cumsum(k[1:] <= k[:-1])]
    R = run[-1] + 1
    last = np.r_[np.flatnonzero(np.diff(run)), len(F) - 1]
    full = k[last] == 999
    post = np.stack([np.rint(F[last, 2] / np.pi), np.rint(F[last, 4] / np.pi)], 1).astype(int)
    cnt = collections.Counter(map(tuple, post[full].tolist()))
    print(f"{R} runs, {int(full.sum())} complete; final postures (round(φ/π), round(θ/π)): runs "
          + ", ".join(f"{p}: {n}" for p, n in cnt.most_common()))
    labels = {p: i for i, (p, _) in enumerate(cnt.most_common())}
    y = np.array([labels.get(tuple(p), -1) for p in post.tolist()])
    print(f"majority class share {max(cnt.values()) / full.sum():.2f}")
    for t in (0, 50, 100, 150, 200, 300, 500):
        idx = np.array([np.flatnonzero((run == r) & (k == t))[0] if full[r] else -1 for r in range(R)])
        ok = idx >= 0
        X, Y = F[idx[ok]], y[ok]
        now = np.stack([np.rint(X[:, 2] / np.pi), np.rint(X[:, 4] / np.pi)], 1).astype(int)
        same_now = np.mean(np.all(now == post[ok], 1))
        acc = []
        folds = np.arange(len(Y)) % 5
        for f in range(5):
            tr, te = folds != f, folds == f
            mu, sd = X[tr].mean(0), X[tr].std(0) + 1e-6
            Xt, Yt = torch.tensor((X - mu) / sd, dtype=torch.float32), torch.tensor(Y)
            torch.manual_seed(0)
            net = torch.nn.Sequential(torch.nn.Linear(X.shape[1], 64), torch.nn.Tanh(),
                                      torch.nn.Linear(64, len(labels)))
            opt = torch.optim.Adam(net.parameters(), lr=3e-3, weight_decay=1e-3)
            for _ in range(400):
                loss = torch.nn.functional.cross_entropy(net(Xt[tr]), Yt[tr])
                opt.zero_grad()
                loss.backward()
                opt.step()
            with torch.no_grad():
                acc.append((net(Xt[te]).argmax(1) == Yt[te]).float().mean().item())
        print(f"t = {t / 100:.1f} s: the final posture predicted from the inputs at t on {np.mean(acc):.2f} of "
              f"held-out runs (5 folds); the posture at t is the final one on {same_now:.2f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
