r"""``agent=es``: policy search directly on the episode reward with the batch MC engine.

OpenAI-style evolution strategy (Salimans et al., 2017) over the flat weights θ of a small MLP
actor ``a = tanh(W₂ act(W₁ f + b₁) + b₂)`` on the policy inputs f (:mod:`fipwc_cli.policy_inputs`),
optionally residual on a base law (``F = base(x) + scale · a``, :mod:`fipwc_cli.controllers.action`).

Each generation g:

1. draw ``pairs`` antithetic perturbations ±εᵢ, εᵢ ~ N(0, I), from the run's own generator;
2. score every candidate θ ± σ εᵢ on the same ``runs`` episodes (common random numbers within a
   generation), in every scenario of ``agent.scenarios`` (the paper's, and d_ż off). Generation g uses runs
   ``g·runs … (g+1)·runs − 1`` of the training stream seed (``TRAIN_STREAM_BASE + seed``), so every generation
   meets new plants and gusts, and none of them are the validation (10000) or evaluation (0) seeds. The fitness
   (higher is better) is, with ``agent.es.fitness``, ``pooled``: the mean paper reward over scenarios and runs
   (:func:`pooled_fitness`); ``relative``: each scenario's paired gain over the residual's base law on the same
   runs, scaled by the base's cost there, averaged over scenarios (:func:`relative_fitness`);
3. centred ranks of the fitnesses give the search direction
   ``ĝ = Σᵢ (rank⁺ᵢ − rank⁻ᵢ) εᵢ / (2 · pairs · σ)``, applied with Adam (``lr``) and weight decay.

All candidates of a generation run as one batch: row ``c·R + r`` is candidate c on run r, and the
MLP is evaluated for all candidates at once with batched matrix products (no torch per step): the policy and its
flat weights are :mod:`fipwc_cli.train.es_policy`.
Every ``eval_every`` generations the mean θ is saved as an SB3 TD3 model (the same file format as
DDPG/TD3/SAC, so ``fipwc evaluate``, ``controller=policy`` and ``compare`` load it alike) and scored
on the validation seed with the batch engine; the best is ``best_model.zip``.

Each evaluation is one checkpoint (:mod:`fipwc_cli.train.checkpoints`, ``ckpt_<generation>``): the optimizer
state, the mean θ's model, and the run's logs with the new validation row and, if it is the best, the new best
model, written as one atomic folder and then copied into the run folder. The best is chosen on the full-precision
validation measure kept in the checkpoint (the mean, or with ``fitness=relative`` the relative gain over the base,
:func:`relative_gain`), not the CSV's 6 decimals. SIGINT/SIGTERM stop after the current generation with a
checkpoint (:mod:`fipwc_cli.train.signals`). A checkpoint also records the run's totals so far (episodes,
wall time), so a resumed run's ``train_info.json`` counts the whole run, whether its earlier session finished,
stopped on a signal or was killed.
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
from fipwc_cli.controllers.mlp import ACTS
from fipwc_cli.errors import ConfigError, Interrupted
from fipwc_cli.results.store import write_text
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.population import evaluate as evaluate_population
from fipwc_cli.sim.scenario import variant
from fipwc_cli.train import checkpoints
from fipwc_cli.train.es_policy import PopulationMLP, init_theta, layer_shapes, to_sb3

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


def centred_ranks(v: np.ndarray) -> np.ndarray:
    """Ranks of v scaled to [−0.5, 0.5] (ties broken by order)."""
    r = np.empty(v.size)
    r[np.argsort(v.ravel(), kind="stable")] = np.arange(v.size)
    return (r / (v.size - 1) - 0.5).reshape(v.shape)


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
# the fitness of a generation (module docstring, step 2)
# ------------------------------------------------------------------------------------------------
def pooled_fitness(rewards: np.ndarray) -> np.ndarray:
    r"""``agent.es.fitness=pooled``: per candidate c, from episode rewards ``rewards[c, s, r]`` (C, S, R),

    ``fit_c = (1/S) · Σ_s mean_r rewards[c, s, r]``

    the mean paper reward over scenarios and runs; higher is better (the search ascends it)."""
    fit = np.zeros(rewards.shape[0])
    for s in range(rewards.shape[1]):
        fit += rewards[:, s].mean(axis=1) / rewards.shape[1]
    return fit


def relative_fitness(rewards: np.ndarray, base: np.ndarray) -> np.ndarray:
    r"""``agent.es.fitness=relative``: per candidate c, from its episode rewards ``rewards[c, s, r]`` (C, S, R)
    and the residual's base law's rewards ``base[s, r]`` (S, R) on the same runs (same plants and gusts),

    ``fit_c = (1/S) · Σ_s mean_r(rewards[c, s, r] − base[s, r]) / (|mean_r base[s, r]| + RELATIVE_FLOOR)``

    each scenario's paired gain over the base, scaled by the base's cost in that scenario, so a scenario where
    the base is nearly perfect counts as much as one where it is not. Rewards are negated costs, so the sign
    convention is that of a reward: a candidate better than the base (a larger reward) has a positive fitness,
    the base itself 0, a worse one a negative fitness; higher is better (the search ascends it)."""
    fit = np.zeros(rewards.shape[0])
    S = rewards.shape[1]
    for s in range(S):
        fit += (rewards[:, s] - base[s]).mean(axis=1) / (abs(base[s].mean()) + RELATIVE_FLOOR) / S
    return fit


def relative_gain(means: dict[str, float], base: dict[str, float]) -> float:
    """The validation measure of ``fitness=relative`` (checkpoints are chosen on it): the scenario means'
    gains over the base law's, each scaled as in :func:`relative_fitness`, averaged over scenarios."""
    return float(np.mean([(means[k] - base[k]) / (abs(base[k]) + RELATIVE_FLOOR) for k in base]))


# ------------------------------------------------------------------------------------------------
# the training loop
# ------------------------------------------------------------------------------------------------
class ESTraining:
    """One session of ES training in run folder ``d``: the steps of :func:`train_es`."""

    def __init__(self, cfg: DictConfig, d: Path) -> None:
        from fipwc_cli.builders import action_function, scenario_from_cfg
        from fipwc_cli.train.vecenv import TRAIN_STREAM_BASE

        self.cfg, self.d = cfg, d
        self.s = s = es_settings(cfg)
        a = cfg.agent
        self.sc = scenario_from_cfg(cfg)
        self.names = feats.check(list(a.features))
        self.shapes = layer_shapes(feats.dim(self.names), [int(h) for h in a.actor_layers])
        self.u_map = action_function(cfg, self.sc)
        self.scs = [variant(self.sc, n) for n in a.scenarios]
        self.stream = TRAIN_STREAM_BASE + int(cfg.seed)
        self.R, self.gens = int(s["runs"]), int(s["generations"])
        self.keep = int(cfg.train.keep_checkpoints)
        self.relative = s["fitness"] == "relative"
        self.opt = make_optimizer(s, init_theta(self.shapes, np.random.default_rng([int(cfg.seed), 7])),
                                  int(cfg.seed))
        self.gen0, self.best, self.best_gen = 0, -np.inf, None
        self.episodes = 0  # candidate episodes of the whole run, up to the last generation done
        self.wall_before = 0.0  # the earlier sessions' wall time, up to the checkpoint resumed from
        self.t0 = time.perf_counter()

    def resume(self, ckpt: tuple[Path, int]) -> None:
        """Continue from checkpoint ``ckpt``: the optimizer, numpy's global state, the best so far, the totals."""
        path, _ = ckpt
        with (path / STATE).open("rb") as fh:
            st = pickle.load(fh)
        self.opt, self.gen0 = st["optimizer"], int(st["generation"])
        np.random.set_state(st["numpy_global"])  # noqa: NPY002 - cma samples from numpy's global generator
        meta = checkpoints.read_state(path)
        self.best = -np.inf if meta.get("best") is None else float(meta["best"])
        self.best_gen = meta.get("best_step")
        # A checkpoint written before the totals were recorded: its generations at this run's settings, and
        # the wall time of the last session that finished.
        prev = json.loads(info.read_text()) if (info := self.d / "train_info.json").is_file() else {}
        self.episodes = int(meta.get("episodes", self.gen0 * self.opt.popsize * self.R * len(self.scs)))
        self.wall_before = float(meta.get("wall_seconds", prev.get("wall_seconds") or 0.0))
        if (path / "model.zip").is_file():
            checkpoints.publish(path / "model.zip", self.d / "model.zip")
        logs.info(f"Resuming {self.d.name} from generation {self.gen0}.")

    def prepare(self) -> None:
        """A new run's baselines; the base law's validation means, per scenario, for ``fitness=relative``
        (checkpoints are chosen on the same measure as the search)."""
        from fipwc_cli.train.evaluation import score, write_baselines

        if self.gen0 == 0:
            write_baselines(self.cfg, self.sc, self.d)
        if self.relative:
            self.base_val = score(self.u_map.base, self.cfg, self.sc)[2]

    def value(self, row) -> float:
        """The validation measure a checkpoint is chosen on: the pooled mean, or the relative gain."""
        return relative_gain(row[2], self.base_val) if self.relative else float(row[0].mean())

    def fitness(self, g: int, cands: np.ndarray) -> np.ndarray:
        """Generation ``g``'s fitness of candidates ``cands``, on runs ``g·R … (g+1)·R − 1`` of every scenario."""
        R, shapes, u_map = self.R, self.shapes, self.u_map
        runs = np.arange(g * R, (g + 1) * R, dtype=np.int64)

        def make(rows):  # the population evaluator hands over per-row weights: candidate c on rows c·R … c·R + R − 1
            return PopulationMLP(rows[::R], shapes, self.cfg.agent.activation, self.names, u_map, self.sc.sim.steps, R)

        rewards = evaluate_population(make, cands, self.scs, self.stream, runs)
        if not self.relative:
            return pooled_fitness(rewards)
        base = np.stack([rollout(u_map.base, sc, self.stream, runs).reward for sc in self.scs])
        return relative_fitness(rewards, base)

    def generation(self, g: int) -> np.ndarray:
        """One update: ask, score, tell; a row of ``es_log.csv``. Returns the candidates' fitness."""
        cands = self.opt.ask()
        fit = self.fitness(g, cands)
        self.opt.tell(fit)
        self.episodes += self.opt.popsize * self.R * len(self.scs)
        with (self.d / "es_log.csv").open("a") as f:
            if f.tell() == 0:
                f.write("generation,fit_mean,fit_best,seconds\n")
            f.write(f"{g + 1},{fit.mean():.4f},{fit.max():.4f},{time.perf_counter() - self.t0:.1f}\n")
        return fit

    def checkpoint(self, gen: int, th: np.ndarray | None) -> float | None:
        """Checkpoint ``gen``; with ``th``, validate it first: its row, model and (if best) best model go into the
        checkpoint with the optimizer state, then into the run folder. Returns the validation mean."""
        from fipwc_cli.builders import policy_from_model
        from fipwc_cli.train.evaluation import append_evaluation, score

        model = row = None
        improved = False
        if th is not None:
            model = to_sb3(th, self.cfg, self.sc, self.shapes)
            row = score(policy_from_model(model, self.sc), self.cfg, self.sc)
            improved = self.value(row) > self.best

        def write_state(tmp: Path) -> None:
            with (tmp / STATE).open("wb") as fh:
                state = np.random.get_state()  # noqa: NPY002 - cma's sampler state, for --resume
                pickle.dump({"optimizer": self.opt, "generation": gen, "numpy_global": state}, fh)
            if model is not None:
                model.save(tmp / "model.zip")

        def amend(snap: Path) -> None:
            if row is not None:
                append_evaluation(snap / "evaluations.csv", gen, *row)
            if improved:
                shutil.copyfile(snap.parent / "model.zip", snap / "best_model.zip")

        mean = None if row is None else float(row[0].mean())
        if improved:
            self.best, self.best_gen = self.value(row), gen
        meta = {"best": None if self.best == -np.inf else self.best, "best_step": self.best_gen,
                "episodes": self.episodes, "wall_seconds": round(self.wall(), 2)}
        path = checkpoints.save(self.d, gen, write_state, meta, self.keep, amend)
        for name in ("model.zip", "run/best_model.zip", "run/evaluations.csv"):
            if (path / name).is_file() and (name == "model.zip" or improved or name.endswith(".csv")):
                checkpoints.publish(path / name, self.d / Path(name).name)
        return mean

    def after_generation(self, gen: int, fit: np.ndarray, flag) -> None:
        """Every ``eval_every`` generations and at the end a validated checkpoint; on a signal a plain one."""
        if gen % int(self.s["eval_every"]) == 0 or gen == self.gens:
            val = self.checkpoint(gen, self.opt.theta)
            kind = "relative gain over the base" if self.relative else "validation mean"
            logs.info(f"generation {gen}/{self.gens}: training fitness {fit.mean():.4g}, validation mean "
                      f"{val:.4g} (best {kind} {self.best:.4g})")
        elif flag:
            self.checkpoint(gen, None)

    def loop(self, progress: bool) -> None:
        """Generations ``gen0 … generations − 1``; SIGINT/SIGTERM stop after the current one (a checkpoint)."""
        from fipwc_cli.progress import progress_bar
        from fipwc_cli.train.signals import stop_on_signals

        self.t0 = time.perf_counter()
        with progress_bar(f"ES {self.d.name}: generations", self.gens - self.gen0, enabled=progress) as advance, \
                stop_on_signals("the current generation") as flag:
            for g in range(self.gen0, self.gens):
                fit = self.generation(g)
                self.after_generation(g + 1, fit, flag)
                advance(1)
                if flag and g + 1 < self.gens:
                    raise Interrupted(f"training stopped by {flag.name} after generation {g + 1} of {self.gens}; "
                                      f"checkpoint saved in {self.d / 'checkpoints'}; to continue, rerun the same "
                                      f"command with --resume")

    def wall(self) -> float:
        """The run's wall time so far: the earlier sessions' and this one's generations."""
        return self.wall_before + time.perf_counter() - self.t0

    def finish(self) -> dict:
        """Write ``theta.json``; the train_info fields, totals over the whole run (all its sessions)."""
        write_text(self.d / "theta.json", json.dumps({"shapes": self.shapes, "theta": self.opt.theta.tolist()}))
        return {"generations": max(self.gens, self.gen0), "resumed_from": self.gen0,
                "wall_seconds": round(self.wall(), 2), "episodes": self.episodes, "method": self.s["method"]}


def train_es(cfg: DictConfig, d: Path, ckpt: tuple[Path, int] | None, progress: bool = True) -> dict:
    """Run the ES of ``cfg`` in run folder ``d`` (created by the caller, its logs restored from ``ckpt`` when
    resuming); returns train_info fields: ``episodes`` counts the candidates' training episodes of the whole run
    (2·pairs · runs · scenarios a generation; not the base law's paired runs nor the validation runs)."""
    run = ESTraining(cfg, d)
    if ckpt is not None:
        run.resume(ckpt)
    run.prepare()
    run.loop(progress)
    return run.finish()
