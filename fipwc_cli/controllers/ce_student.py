r"""The CE planner distilled into networks: ``controller=ce_student`` (learned, causal, with d_ż).

State ``x = [z, ż, φ, φ̇, θ, θ̇]`` (m, m/s, rad, rad/s, rad, rad/s), ``F`` the cart force [N], positive towards +z.

The student keeps everything of ``controller=ce_ilqr`` (:class:`~fipwc_cli.controllers.ce_planner.CEPlanner`, its
default settings) but the planning: the drift law's observer (ŷ, β̂), the adaptive filter with the planner's clip and
model choice (:meth:`CEPlanner.model`) and its latched handover to the drift law. In place of the iLQR, M networks
map the inputs f below to the force,

    F = F_s · (1/M) Σ_i tanh(net_i((f − μ_i) / σ_i)),   F_s = :data:`FORCE_SCALE` = 20 N,

each net an MLP (20 → 256 → 256 → 1, tanh) evaluated in float64 as the engine evaluates trained policies
(:class:`fipwc_cli.controllers.mlp.MLP`), so run i gives the same bits in any chunk. A run the planner would hand to
the drift law (neither model predicts its link rates) gets the drift law's force.

**Inputs** f (20, float32, as in training; :func:`inputs`): z, ż, φ, φ̇, θ, θ̇ (raw angles, as the reward; a
non-finite entry as 0), sin φ, cos φ, sin θ, cos θ, ŷ [m/s] (the drift observer's ż disturbance), β̂ [N·s/m] (its
b1 + b2 + b3), the plant a re-plan would use (k1 [N/m], k2 [N/m], b1, b2, b3 [N·s/m]), the episode's fraction
k / steps, the force requested last step [N] and the drift law's force now [N].

**Training** (``docs/experiments/distil_anchor.py``; the shipped file ``policies/ce_student/student.npz`` holds
rounds 8-10, the mean of three nets): DAgger on tuning seeds 1000-1005 with a teacher anchored on the student (each
re-plan improves the student's own run on the model by 10 iLQR iterations), rounds aimed at the runs the last net
loses, selected on validation seed 10000. Trained with d_ż at F_max = 20 N; without d_ż it was not trained and
the adaptive laws are the row to use. The file is an .npz of float32 arrays ``<i>/f.<j>.weight`` (out, in),
``<i>/f.<j>.bias``, ``<i>/mu`` and ``<i>/sd`` for net i (``distil_ce.py export``); ``controller.path`` names another.
Its SHA-256, not its path, enters a study's identity.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fipwc_cli.controllers.ce_planner import CEPlanner, CEPlannerConf, observers
from fipwc_cli.controllers.mlp import MLP
from fipwc_cli.errors import ControllerError

SHIPPED = Path(__file__).resolve().parent.parent / "policies" / "ce_student" / "student.npz"
"""The shipped student (rounds 8-10 of the anchored DAgger)."""

FORCE_SCALE = 20.0
"""F_s [N]: a net's tanh output times this is its force (the labels were divided by it in training)."""

N_INPUTS = 20
"""Entries of :func:`inputs`."""


def inputs(x: np.ndarray, est: dict, th: np.ndarray, t: float, Fprev: np.ndarray, u_law: np.ndarray) -> np.ndarray:
    """The student's inputs (n, 20) float32 (module docstring) at states ``x`` (n, 6): the drift observer's
    ``est``, the plant ``th`` (n, 5) a re-plan would use, the episode's fraction ``t`` = k / steps, the last force
    and the drift law's force now [N]."""
    n = x.shape[0]
    xs = np.where(np.isfinite(x), x, 0.0)
    return np.column_stack([xs, np.sin(xs[:, 2]), np.cos(xs[:, 2]), np.sin(xs[:, 4]), np.cos(xs[:, 4]),
                            est["y_zdot"][0], est["b1+b2+b3"][0], th, np.full(n, t), Fprev, u_law]).astype(np.float32)


class StudentNets:
    """The nets of one student file: ``self(f)`` = (1/M) Σ_i tanh(net_i((f − μ_i) / σ_i)), in (−1, 1)."""

    def __init__(self, nets: list[tuple[np.ndarray, np.ndarray, MLP]]) -> None:
        self.nets = nets

    def __call__(self, f: np.ndarray) -> np.ndarray:
        f64 = f.astype(np.float64)
        return np.mean([mlp.actions((f64 - mu) / sd) for mu, sd, mlp in self.nets], axis=0)


def student_file(path: str | None) -> Path:
    """The student file ``path`` names (None: the shipped one), which must exist."""
    p = SHIPPED if path is None else Path(str(path))
    if not p.is_file():
        raise ControllerError(f"controller=ce_student: model file {str(p)!r} not found; pass controller.path=PATH "
                              f"to a student .npz (docs/experiments/distil_ce.py export), or null for the shipped one")
    return p


def load_nets(path: str | None) -> StudentNets:
    """The nets of the student file ``path`` (None: the shipped one); a missing, corrupt or malformed file, or one
    with non-finite weights, is a one-line error naming it."""
    p = student_file(path)
    bad = f"controller=ce_student: {str(p)!r} is not a student file"
    fix = "pass controller.path=PATH to an .npz written by docs/experiments/distil_ce.py export, or null"
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ControllerError(f"{bad} ({type(e).__name__}: {e}); {fix}") from None
    groups = sorted({k.split("/")[0] for k in arrays})
    if not groups or groups != [str(i) for i in range(len(groups))]:
        raise ControllerError(f"{bad} (no nets named 0/, 1/, ...: keys {sorted(arrays)[:4]}); {fix}")
    nets = []
    for g in groups:
        a = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.split("/")[0] == g}
        idx = sorted(int(k.split(".")[1]) for k in a if k.startswith("f.") and k.endswith(".weight"))
        try:
            Ws = [a[f"f.{j}.weight"] for j in idx]
            bs = [a[f"f.{j}.bias"] for j in idx]
            mu, sd = a["mu"], a["sd"]
        except KeyError as e:
            raise ControllerError(f"{bad} (net {g} has no {e.args[0]!r}); {fix}") from None
        dims = [N_INPUTS] + [W.shape[0] for W in Ws]
        pairs = zip(Ws, bs, dims[:-1], dims[1:], strict=True)
        layer_ok = [W.shape == (o, i) and b.shape == (o,) for W, b, i, o in pairs]
        shapes_ok = len(Ws) >= 1 and dims[-1] == 1 and mu.shape == sd.shape == (N_INPUTS,) and all(layer_ok)
        if not shapes_ok:
            raise ControllerError(f"{bad} (net {g}: layer shapes {[W.shape for W in Ws]}, mu {mu.shape}; a student "
                                  f"maps {N_INPUTS} inputs to 1 output); {fix}")
        if not all(np.all(np.isfinite(v)) for v in (*Ws, *bs, mu, sd)) or np.any(sd <= 0):
            raise ControllerError(f"{bad} (net {g} has non-finite weights or a standard deviation ≤ 0); {fix}")
        # float32 → float64 is exact; W.T as the torch nets' (in, out) views, so the products match them bit for bit
        layers = [(W.astype(np.float64).T[None], b.astype(np.float64)[None]) for W, b in zip(Ws, bs, strict=True)]
        nets.append((mu.astype(np.float64), sd.astype(np.float64), MLP(layers, "tanh")))
    return StudentNets(nets)


@dataclass
class CEStudentConf:
    """The ``controller=ce_student`` node's keys, types and defaults."""

    name: str = "ce_student"
    label: str | None = None
    path: str | None = None  # a student .npz; null: the shipped one (policies/ce_student/student.npz)


class CEStudent(CEPlanner):
    """The planner's observers, model choice and handover; the nets in place of the planning (module docstring)."""

    kind = "ce_student"

    def __init__(self, sc, observer, adaptive, nets: StudentNets, name: str = "ce_student") -> None:
        c = CEPlannerConf()  # the settings the student was trained with
        super().__init__(sc, observer, adaptive, "adaptive", c.replan, c.horizon, c.iterations, c.fresh_iterations,
                         c.estimate_sigmas, c.error_memory, c.model_error_max, name=name)
        self.nets = nets

    def new_plans(self, n: int) -> None:
        """The student never plans: no plan arrays."""

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = self.states(x)
        u_law = self.observe(x)
        f = inputs(x, self.obs.estimates(), self.model(), self.k / self.S, self.Fprev, u_law)
        u = FORCE_SCALE * self.nets(f)
        u[self.handed] = u_law[self.handed]
        self.stats["law_steps"] += self.handed
        self.applied(u)
        self.k += 1
        return u


def build(conf: dict[str, Any], sc) -> CEStudent:
    """Build the student from the plain dict of the ``controller`` node and scenario ``sc`` (one-line errors)."""
    c = {**CEStudentConf().__dict__, **conf}
    nets = load_nets(c["path"])
    obs, ad = observers(sc, "adaptive")
    return CEStudent(sc, obs, ad, nets, name=str(c["label"] or "ce_student"))
