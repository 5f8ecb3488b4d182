r"""Small MLP actors in numpy: the one forward pass that ES candidates and trained policies share.

``a = tanh(W_L · act(… act(W_1 f + b_1) …) + b_L)`` on inputs f (N, d), in float64, with one weight set per
*group* of rows (an ES population: group c is rows ``c·R … (c+1)·R − 1``; a trained policy: one group).

For a stable-baselines3 actor (:func:`from_sb3_actor`) the weights are the model's float32 weights read as
float64, so the actions match ``model.predict`` to better than 1e-6 (torch rounds each product to float32;
up to 7e-7 measured on the shipped DDPG actor), not bit for bit. The batch engine calls this instead of torch
for actors up to :data:`MAX_WIDTH` units wide: on one thread it keeps its speed when the other core is busy,
where torch's thread pool does not (benchmarks/policy_mc_throughput.py and docs/benchmarks.md measure
both).

A row's action must not depend on how many rows share its call (a study's numbers must not depend on
its chunk size). BLAS blocks a product by its shape, so :meth:`MLP.actions` evaluates a trained policy in
zero-padded blocks of :data:`BLOCK` rows: every row always meets the same shapes.
"""

from __future__ import annotations

import numpy as np

ACTS = {"tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0), "elu": lambda v: np.where(v > 0, v, np.expm1(v))}
"""Hidden-layer activations by name (agent.activation); the output layer is always tanh."""

MAX_WIDTH = 256
"""Widest hidden layer evaluated in numpy; wider actors keep torch (its kernels win there)."""

BLOCK = 1024
"""Rows per padded block for a single-group MLP (module docstring)."""

IDENTITY_EXTRACTORS = ("FlattenExtractor", "PolicyInputs")
"""SB3 features extractors that pass a flat (d,) input through unchanged."""


class MLP:
    """``layers``: [(W (C, in, out), b (C, out))] per layer, C weight groups; ``act`` a name in :data:`ACTS`."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], act: str) -> None:
        if act not in ACTS:
            raise ValueError(f"activation must be one of {sorted(ACTS)}, got {act!r}")
        self.layers = [(np.asarray(W, dtype=np.float64), np.asarray(b, dtype=np.float64)) for W, b in layers]
        self.groups = self.layers[0][0].shape[0]
        self.act_name = act
        self.act = ACTS[act]

    def forward(self, f: np.ndarray) -> np.ndarray:
        """Actions (N,) for inputs (N, d), N a multiple of the group count (rows grouped in order)."""
        h = f.astype(np.float64).reshape(self.groups, -1, f.shape[-1])
        last = len(self.layers) - 1
        for j, (W, b) in enumerate(self.layers):
            h = np.matmul(h, W)
            h += b[:, None, :]  # in place: the same sums as ``matmul + b``, without a temporary
            if j == last or self.act_name == "tanh":
                np.tanh(h, out=h)
            elif self.act_name == "relu":
                np.maximum(h, 0.0, out=h)
            else:
                h = self.act(h)
        return h.reshape(-1)

    def actions(self, f: np.ndarray) -> np.ndarray:
        """Single-group actions (N,) for inputs (N, d), in zero-padded blocks of :data:`BLOCK` rows."""
        n = f.shape[0]
        padded = np.zeros((-(-n // BLOCK) * BLOCK, f.shape[1]))
        padded[:n] = f
        return np.concatenate([self.forward(padded[s:s + BLOCK]) for s in range(0, len(padded), BLOCK)])[:n]


def from_sb3_actor(actor, deterministic_sac: bool) -> MLP | None:
    """The numpy copy of an in-memory SB3 TD3/DDPG actor (``mu``: Linear, act, …, Linear, Tanh) or of a SAC
    actor's deterministic action (``tanh(mu(latent_pi(f)))``); None when the actor is anything else (other
    layers, state-dependent exploration, a hidden layer wider than :data:`MAX_WIDTH`), which then stays in
    torch. The modules give the activation; the weights are read by :func:`from_sb3_state_dict`, as from a
    saved file."""
    import torch

    seq = getattr(actor, "latent_pi" if deterministic_sac else "mu", None)
    fe = getattr(actor, "features_extractor", None)
    if seq is None or (fe is not None and type(fe).__name__ not in IDENTITY_EXTRACTORS):
        return None  # e.g. ScaledObs (it scales and clamps): not a plain MLP on the inputs
    acts = [m for m in seq if not isinstance(m, torch.nn.Linear)]
    if not deterministic_sac:
        if not acts or not isinstance(acts[-1], torch.nn.Tanh):
            return None
        acts = acts[:-1]  # the output squashing, not a hidden activation
    kinds = {type(m) for m in acts}
    if len(kinds) > 1 or any(isinstance(m, torch.nn.ELU) and m.alpha != 1.0 for m in acts):
        return None
    state = {f"actor.{k}": v for k, v in actor.state_dict().items()}
    return from_sb3_state_dict(state, kinds.pop() if kinds else torch.nn.Tanh, deterministic_sac)


def from_sb3_state_dict(state: dict, activation, sac: bool) -> MLP | None:
    """The MLP of a policy's state dict (``policy.pth`` of a saved model, or a live actor's), without building
    the SB3 model: ``fipwc evaluate`` and ``mc`` then skip the model's construction, whose optimizers cost
    seconds (docs/benchmarks.md). ``activation`` is the policy's ``activation_fn`` class (SB3's default: ReLU).
    None when the actor is not a plain MLP (then the caller loads the whole model)."""
    import torch

    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu", torch.nn.ELU: "elu"}
    act = names.get(activation or torch.nn.ReLU)
    actor = {k[len("actor."):]: v for k, v in state.items() if k.startswith("actor.") and not k.startswith("actor_")}
    if act is None or any(k.startswith("features_extractor.") for k in actor):
        return None  # another activation, or an extractor with weights or buffers (e.g. ScaledObs)
    prefix, tail = ("latent_pi.", ["mu.weight"]) if sac else ("mu.", [])
    idx = sorted({int(k.split(".")[1]) for k in actor if k.startswith(prefix) and k.endswith(".weight")})
    keys = [f"{prefix}{i}" for i in idx] + [t.rsplit(".", 1)[0] for t in tail]
    expected = {f"{k}.{w}" for k in keys for w in ("weight", "bias")}
    allowed = expected | ({"log_std.weight", "log_std.bias"} if sac else set())
    if not keys or set(actor) - allowed or not expected <= set(actor):
        return None  # other modules (state-dependent exploration, a clipped mean, ...)
    if not sac and idx != list(range(0, 2 * len(idx), 2)):
        return None
    layers = [(actor[f"{k}.weight"].cpu().double().numpy().T[None], actor[f"{k}.bias"].cpu().double().numpy()[None])
              for k in keys]
    if max((W.shape[2] for W, _ in layers[:-1]), default=0) > MAX_WIDTH:
        return None
    return MLP(layers, act)
