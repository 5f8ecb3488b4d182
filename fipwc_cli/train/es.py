r"""``agent=es``: policy search directly on the episode reward with the batch MC engine.

OpenAI-style evolution strategy (Salimans et al., 2017) over the flat weights θ of a small MLP
actor ``a = tanh(W₂ act(W₁ f + b₁) + b₂)`` on the policy inputs f (:mod:`fipwc_cli.policy_inputs`),
optionally residual on a base law (``F = base(x) + scale · a``, :mod:`fipwc_cli.controllers.action`).

Each generation g:

1. draw ``pairs`` antithetic perturbations ±εᵢ, εᵢ ~ N(0, I), from the run's own generator;
2. score every candidate θ ± σ εᵢ on the same ``runs`` episodes (common random numbers within a
   generation), in every scenario of ``agent.scenarios`` (the paper's, and d_ż off): fitness is the
   mean paper reward over scenarios and runs. Generation g uses runs ``g·runs … (g+1)·runs − 1`` of
   the training stream seed (``TRAIN_STREAM_BASE + seed``), so every generation meets new plants
   and gusts, and none of them are the validation (10000) or evaluation (0) seeds;
3. centred ranks of the fitnesses give the search direction
   ``ĝ = Σᵢ (rank⁺ᵢ − rank⁻ᵢ) εᵢ / (2 · pairs · σ)``, applied with Adam (``lr``) and weight decay.

All candidates of a generation run as one batch: row ``c·R + r`` is candidate c on run r, and the
MLP is evaluated for all candidates at once with batched matrix products (no torch per step).
Every ``eval_every`` generations the mean θ is saved as an SB3 TD3 model (the same file format as
DDPG/TD3/SAC, so ``fipwc evaluate``, ``controller=policy`` and ``compare`` load it alike) and scored
on the validation seed with the batch engine; the best is ``best_model.zip``.

Each evaluation is one checkpoint (:mod:`fipwc_cli.train.checkpoints`, ``ckpt_<generation>``): the optimizer
state, the mean θ's model, and the run's logs with the new validation row and, if it is the best, the new best
model, written as one atomic folder and then copied into the run folder. The best is chosen on the full-precision
mean kept in the checkpoint, not the CSV's 6 decimals. SIGINT/SIGTERM stop after the current generation with a
checkpoint (:mod:`fipwc_cli.train.signals`).
"""

from __future__ import annotations

import json
import pickle
import shutil
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fipwc_cli import logs
from fipwc_cli import policy_inputs as feats
from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.mlp import ACTS, MLP
from fipwc_cli.errors import ConfigError, Interrupted
from fipwc_cli.results.store import write_text
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.population import evaluate as evaluate_population
from fipwc_cli.sim.scenario import Scenario, variant
from fipwc_cli.train import checkpoints

ES_DEFAULTS = {
    "method": "openai",  # openai (antithetic ES + Adam) or cma (CMA-ES, for small policies)
    "generations": 150,  # updates
    "pairs": 16,  # antithetic pairs per generation (2·pairs candidates)
    "runs": 100,  # episodes per candidate per scenario per generation
    "sigma": 0.05,  # perturbation std in weight space
    "lr": 0.02,  # Adam step size
    "weight_decay": 0.005,  # L2 pull on θ, per update (× lr)
    "eval_every": 5,  # generations between validation evaluations and checkpoints
    "fitness": "pooled",  # pooled: the mean reward over scenarios; relative: each scenario's paired gain on the base
}
RELATIVE_FLOOR = 0.1
"""Added to a scenario's base cost in the relative fitness, so a base that is nearly perfect (cost → 0) still
gives finite weights."""



def es_settings(cfg: DictConfig) -> dict:
    """``agent.es`` merged over :data:`ES_DEFAULTS`, checked (one-line ConfigError)."""
    given = OmegaConf.to_container(cfg.agent.es, resolve=True) if cfg.agent.es else {}
    bad = sorted(set(given) - set(ES_DEFAULTS))
    if bad:
        raise ConfigError(f"unknown key(s) {bad} in agent.es; allowed: {sorted(ES_DEFAULTS)}")
    s = {**ES_DEFAULTS, **given}
    for k in ("generations", "pairs", "runs", "eval_every"):
        if not (isinstance(s[k], int) and s[k] > 0):
            raise ConfigError(f"agent.es.{k} must be a positive integer, got {s[k]!r}")
    for k in ("sigma", "lr"):
        if not (isinstance(s[k], int | float) and np.isfinite(s[k]) and s[k] > 0):
            raise ConfigError(f"agent.es.{k} must be a positive number, got {s[k]!r}")
    if not (isinstance(s["weight_decay"], int | float) and s["weight_decay"] >= 0):
        raise ConfigError(f"agent.es.weight_decay must be a non-negative number, got {s['weight_decay']!r}")
    if s["fitness"] not in ("pooled", "relative"):
        raise ConfigError(f"agent.es.fitness must be 'pooled' or 'relative', got {s['fitness']!r}")
    if s["fitness"] == "relative" and cfg.agent.residual.base is None:
        raise ConfigError("agent.es.fitness=relative measures the gain over the residual's base law: set "
                          "agent.residual.base (e.g. adaptive) or use agent.es.fitness=pooled")
    if s["method"] not in ("openai", "cma"):
        raise ConfigError(f"agent.es.method must be 'openai' or 'cma', got {s['method']!r}")
    if list(cfg.agent.features) == list(feats.RAW):
        raise ConfigError("agent=es needs agent.features (e.g. [state, angles, delta, last_action, time]), not raw")
    if cfg.agent.activation not in ACTS:
        raise ConfigError(f"agent.activation must be one of {sorted(ACTS)}, got {cfg.agent.activation!r}")
    return s


# ------------------------------------------------------------------------------------------------
# the MLP as a flat vector
# ------------------------------------------------------------------------------------------------
def layer_shapes(d_in: int, hidden: list[int]) -> list[tuple[int, int]]:
    sizes = [d_in, *hidden, 1]
    return [(sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1)]


def n_params(shapes) -> int:
    return sum(i * o + o for i, o in shapes)


def init_theta(shapes, rng: np.random.Generator) -> np.ndarray:
    """Hidden layers ~ U(±1/√fan_in) (torch's Linear default); the output layer 0, so the first policy
    is the base law itself (or F = 0 without one)."""
    parts = []
    for j, (i, o) in enumerate(shapes):
        b = 1.0 / np.sqrt(i)
        last = j == len(shapes) - 1
        parts += [np.zeros(i * o) if last else rng.uniform(-b, b, i * o), np.zeros(o)]
    return np.concatenate(parts)


def unflatten(theta: np.ndarray, shapes) -> list[tuple[np.ndarray, np.ndarray]]:
    """θ (..., n) → [(W (..., in, out), b (..., out))] per layer."""
    out, k = [], 0
    lead = theta.shape[:-1]
    for i, o in shapes:
        W = theta[..., k:k + i * o].reshape(*lead, i, o)
        k += i * o
        b = theta[..., k:k + o]
        k += o
        out.append((W, b))
    return out


class PopulationMLP(Controller):
    """Batch controller for C candidates × R runs (rows ``c·R + r``), each candidate with its own weights."""

    def __init__(self, thetas: np.ndarray, shapes, act: str, features, u_map, steps: int, runs: int) -> None:
        self.mlp = MLP(unflatten(np.asarray(thetas), shapes), act)
        self.C, self.R = thetas.shape[0], runs
        self.history = feats.History(features, steps)
        self.u_map = u_map
        self.name = "es-population"

    # The contract's hooks reach the action map: a residual's base law (its memory, plant and counts).
    def bind_plant(self, p) -> None:
        self.u_map.bind_plant(p)

    def reset(self, n: int) -> None:
        self.history.reset(n)
        self.u_map.reset(n)

    def applied(self, u: np.ndarray) -> None:
        self.u_map.applied(u)

    def run_stats(self) -> dict[str, np.ndarray]:
        return self.u_map.run_stats()

    def actions(self, f: np.ndarray) -> np.ndarray:
        return self.mlp.forward(f)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        a = self.actions(self.history.inputs(x))
        self.history.record(x, a)
        return self.u_map(x, a)


def centred_ranks(v: np.ndarray) -> np.ndarray:
    """Ranks of v scaled to [−0.5, 0.5] (ties broken by order)."""
    r = np.empty(v.size)
    r[np.argsort(v.ravel(), kind="stable")] = np.arange(v.size)
    return (r / (v.size - 1) - 0.5).reshape(v.shape)


# ------------------------------------------------------------------------------------------------
# saving as an SB3 model
# ------------------------------------------------------------------------------------------------
def to_sb3(theta: np.ndarray, cfg: DictConfig, sc: Scenario, shapes):
    """An SB3 TD3 model whose actor computes exactly this MLP (its critic is an unused stub)."""
    import torch
    from stable_baselines3 import TD3

    from fipwc_cli.builders import action_map
    from fipwc_cli.train.vecenv import FIPWCVecEnv

    a = cfg.agent
    amap = action_map(cfg)
    env = FIPWCVecEnv(sc, 1, 0, features=list(a.features))  # only its spaces are used
    from fipwc_cli.train.features import PolicyInputs

    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}[a.activation]
    model = TD3("MlpPolicy", env, seed=int(cfg.seed), device="cpu", verbose=0, buffer_size=1,
                policy_kwargs={"net_arch": {"pi": [int(h) for h in a.actor_layers], "qf": [8]}, "activation_fn": act,
                               "features_extractor_class": PolicyInputs,
                               "features_extractor_kwargs": {"features": [str(f) for f in a.features],
                                                             "action_map": amap.to_dict()}})
    linears = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for lin, (W, b) in zip(linears, unflatten(theta, shapes), strict=True):
            lin.weight.copy_(torch.as_tensor(W.T, dtype=torch.float32))
            lin.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
    model.actor_target.load_state_dict(model.actor.state_dict())
    env.close()
    return model


def save_model(model, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    tmp.replace(path)


# ------------------------------------------------------------------------------------------------
# the search methods
# ------------------------------------------------------------------------------------------------
STATE = "state.pkl"  # in a checkpoint folder: the optimizer, the generation and numpy's global state


class OpenAIES:
    """Antithetic pairs ±σε, centred ranks, Adam ascent with an L2 pull (module docstring, step 3)."""

    def __init__(self, theta: np.ndarray, s: dict, seed: int) -> None:
        self.theta = theta.copy()
        self.pairs, self.sigma = int(s["pairs"]), float(s["sigma"])
        self.lr, self.wd = float(s["lr"]), float(s["weight_decay"])
        self.rng = np.random.default_rng([seed, 11])
        self.m, self.v, self.t = np.zeros_like(theta), np.zeros_like(theta), 0
        self.popsize = 2 * self.pairs

    def ask(self) -> np.ndarray:
        self.eps = self.rng.standard_normal((self.pairs, self.theta.size))
        return np.concatenate([self.theta + self.sigma * self.eps, self.theta - self.sigma * self.eps])

    def tell(self, fit: np.ndarray) -> None:
        P = self.pairs
        rk = centred_ranks(fit)
        grad = ((rk[:P] - rk[P:]) @ self.eps) / (2 * P * self.sigma)
        step = -grad + self.wd * self.theta
        self.t += 1
        self.m = 0.9 * self.m + 0.1 * step
        self.v = 0.999 * self.v + 0.001 * step * step
        mh, vh = self.m / (1 - 0.9 ** self.t), self.v / (1 - 0.999 ** self.t)
        self.theta = self.theta - self.lr * mh / (np.sqrt(vh) + 1e-8)


class CMAES:
    """CMA-ES (the ``cma`` package) on the same fitness; θ is the distribution mean. Best for small policies
    (a linear residual, ``actor_layers: []``), where it adapts a step size per direction."""

    def __init__(self, theta: np.ndarray, s: dict, seed: int) -> None:
        import cma

        self.popsize = 2 * int(s["pairs"])
        self.es = cma.CMAEvolutionStrategy(list(theta), float(s["sigma"]),
                                           {"popsize": self.popsize, "seed": seed + 1, "verbose": -9})

    @property
    def theta(self) -> np.ndarray:
        return np.asarray(self.es.mean, dtype=float)

    def ask(self) -> np.ndarray:
        self.cands = np.asarray(self.es.ask())
        return self.cands

    def tell(self, fit: np.ndarray) -> None:
        self.es.tell(list(self.cands), list(-np.asarray(fit)))


def make_optimizer(s: dict, theta: np.ndarray, seed: int):
    return (CMAES if s["method"] == "cma" else OpenAIES)(theta, s, seed)


# ------------------------------------------------------------------------------------------------
# the training loop
# ------------------------------------------------------------------------------------------------
def train_es(cfg: DictConfig, d: Path, ckpt: tuple[Path, int] | None, progress: bool = True) -> dict:
    """Run the ES of ``cfg`` in run folder ``d`` (created by the caller, its logs restored from ``ckpt`` when
    resuming); returns train_info fields."""
    from fipwc_cli.builders import action_function, policy_from_model, scenario_from_cfg
    from fipwc_cli.train.evaluation import append_evaluation, score, write_baselines
    from fipwc_cli.train.signals import stop_on_signals
    from fipwc_cli.train.vecenv import TRAIN_STREAM_BASE

    s = es_settings(cfg)
    a = cfg.agent
    sc = scenario_from_cfg(cfg)
    names = feats.check(list(a.features))
    shapes = layer_shapes(feats.dim(names), [int(h) for h in a.actor_layers])
    u_map = action_function(cfg, sc)
    scs = [variant(sc, n) for n in a.scenarios]
    stream = TRAIN_STREAM_BASE + int(cfg.seed)
    R = int(s["runs"])
    keep = int(cfg.train.keep_checkpoints)
    opt = make_optimizer(s, init_theta(shapes, np.random.default_rng([int(cfg.seed), 7])), int(cfg.seed))
    gen0, best, best_gen = 0, -np.inf, None
    if ckpt is not None:
        path, gen0 = ckpt
        with (path / STATE).open("rb") as fh:
            st = pickle.load(fh)
        opt, gen0 = st["optimizer"], int(st["generation"])
        np.random.set_state(st["numpy_global"])  # noqa: NPY002 - cma samples from numpy's global generator
        meta = checkpoints.read_state(path)
        best = -np.inf if meta.get("best") is None else float(meta["best"])
        best_gen = meta.get("best_step")
        if (path / "model.zip").is_file():
            checkpoints.publish(path / "model.zip", d / "model.zip")
        logs.info(f"Resuming {d.name} from generation {gen0}.")
    if gen0 == 0:
        write_baselines(cfg, sc, d)
    steps = sc.sim.steps
    relative = s["fitness"] == "relative"
    if relative:  # the base law's validation means, per scenario: checkpoints are chosen on the same measure
        base_val = score(u_map.base, cfg, sc)[2]

    def value(row) -> float:
        """The validation measure a checkpoint is chosen on: the pooled mean, or the relative gain."""
        if not relative:
            return float(row[0].mean())
        return float(np.mean([(row[2][k] - base_val[k]) / (abs(base_val[k]) + RELATIVE_FLOOR) for k in base_val]))

    def checkpoint(gen: int, th: np.ndarray | None) -> float | None:
        """Checkpoint ``gen``; with ``th``, validate it first: its row, model and (if best) best model go into the
        checkpoint with the optimizer state, then into the run folder. Returns the validation mean."""
        nonlocal best, best_gen
        model = row = None
        improved = False
        if th is not None:
            model = to_sb3(th, cfg, sc, shapes)
            row = score(policy_from_model(model, sc), cfg, sc)
            improved = value(row) > best

        def write_state(tmp: Path) -> None:
            with (tmp / STATE).open("wb") as fh:
                state = np.random.get_state()  # noqa: NPY002 - cma's sampler state, for --resume
                pickle.dump({"optimizer": opt, "generation": gen, "numpy_global": state}, fh)
            if model is not None:
                model.save(tmp / "model.zip")

        def amend(snap: Path) -> None:
            if row is not None:
                append_evaluation(snap / "evaluations.csv", gen, *row)
            if improved:
                shutil.copyfile(snap.parent / "model.zip", snap / "best_model.zip")

        mean = None if row is None else float(row[0].mean())
        if improved:
            best, best_gen = value(row), gen
        path = checkpoints.save(d, gen, write_state, {"best": None if best == -np.inf else best,
                                                      "best_step": best_gen}, keep, amend)
        for name in ("model.zip", "run/best_model.zip", "run/evaluations.csv"):
            if (path / name).is_file() and (name == "model.zip" or improved or name.endswith(".csv")):
                checkpoints.publish(path / name, d / Path(name).name)
        return mean

    t0 = time.perf_counter()
    gens = int(s["generations"])
    from fipwc_cli.progress import progress_bar

    with progress_bar(f"ES {d.name}: generations", gens - gen0, enabled=progress) as advance, \
            stop_on_signals("the current generation") as flag:
        for g in range(gen0, gens):
            cands = opt.ask()
            runs = np.arange(g * R, (g + 1) * R, dtype=np.int64)
            # The population evaluator hands over per-row weights: candidate c on rows c·R … c·R + R − 1.
            def make(rows):
                return PopulationMLP(rows[::R], shapes, a.activation, names, u_map, steps, R)

            rewards = evaluate_population(make, cands, scs, stream, runs)
            fit = np.zeros(len(cands))
            for s_ in range(len(scs)):
                if relative:
                    # The paired gain over the base law on the same runs, scaled by the base's cost in that
                    # scenario: a scenario where the base is nearly perfect counts as much as one where it is not.
                    base_r = rollout(u_map.base, scs[s_], stream, runs).reward
                    fit += (rewards[:, s_] - base_r).mean(axis=1) / (abs(base_r.mean()) + RELATIVE_FLOOR) / len(scs)
                else:
                    fit += rewards[:, s_].mean(axis=1) / len(scs)
            opt.tell(fit)
            with (d / "es_log.csv").open("a") as f:
                if f.tell() == 0:
                    f.write("generation,fit_mean,fit_best,seconds\n")
                f.write(f"{g + 1},{fit.mean():.4f},{fit.max():.4f},{time.perf_counter() - t0:.1f}\n")
            if (g + 1) % int(s["eval_every"]) == 0 or g + 1 == gens:
                val = checkpoint(g + 1, opt.theta)
                kind = "relative gain over the base" if relative else "validation mean"
                logs.info(f"generation {g + 1}/{gens}: training fitness {fit.mean():.4g}, validation mean "
                          f"{val:.1f} (best {kind} {best:.4g})")
            elif flag:
                checkpoint(g + 1, None)
            advance(1)
            if flag and g + 1 < gens:
                raise Interrupted(f"training stopped by {flag.name} after generation {g + 1} of {gens}; checkpoint "
                                  f"saved in {d / 'checkpoints'}; to continue, rerun the same command with --resume")
    theta = opt.theta
    write_text(d / "theta.json", json.dumps({"shapes": shapes, "theta": theta.tolist()}))
    # Totals over the whole run: a resumed run adds to what the earlier sessions recorded.
    prev = json.loads((d / "train_info.json").read_text()) if ckpt and (d / "train_info.json").exists() else {}
    ran = max(0, gens - gen0)
    return {"generations": max(gens, gen0), "resumed_from": gen0,
            "wall_seconds": round(float(prev.get("wall_seconds") or 0.0) + time.perf_counter() - t0, 2),
            "episodes": int(prev.get("episodes") or 0) + opt.popsize * R * len(scs) * ran, "method": s["method"]}
