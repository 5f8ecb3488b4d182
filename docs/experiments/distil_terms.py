"""The selected anchored student (the ensemble of distil_anchor.py's rounds 8-10) term by term, on the runs where the
planner's and the bound's terms were measured: runs 0-99 of tuning seed 1001, with d_ż (ce_planner_terms_1001.log,
ce_planner_terms_1001_bound.log; clairvoyant_terms.split is the split). Round 8 and 9 searched these runs for their
tail but collected on none of them (distil_anchor.log lists the runs collected).

    python docs/experiments/distil_terms.py 1001 0:100 /tmp/anc/net_a8.pt+/tmp/anc/net_a9.pt+/tmp/anc/net_a10.pt

(the stored copy, fipwc_cli/policies/ce_student/student.npz, in place of the three paths prints the same row).
"""

from __future__ import annotations

import sys

import torch
from clairvoyant_terms import split, table
from distil_ce import Net, ctrl, engine, runs_of

from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
__all__ = ["Net"]  # the nets were pickled from distil_ce's __main__


def main(seed: int, spec: str, runs: str) -> None:
    d, sc = ctrl(seed, engine(spec), 0.0, plan=False)
    r = split(rollout(d, sc, seed, runs_of(runs), record=True), sc)
    print(f"### paper: mean cost per run by term, runs {runs} of seed {seed}, the student {spec}\n")
    table({"student": r})


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[3], sys.argv[2])
