"""Gymnasium environment ``fipwc/FIPWC-v0``: a view of one row of the engine's chunk
(:class:`fipwc_cli.kernel.Chunk`), so the env, the training envs and ``fipwc mc`` share one decision step
(no second copy of the physics, the saturation, the OU update or the bookkeeping)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fipwc_cli.disturbances import OUDisturbance, Uncertainty, run_rng
from fipwc_cli.kernel import Chunk
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.transition import RewardSpec, action_to_force, observe


class FIPWCEnv(gym.Env):
    """
    ## Description
    A flexible inverted pendulum on a cart (FIPWC): a beam with a tip mass, its
    flexibility modelled by a spring at the beam midpoint (k2) and one at the tip
    (k1), on a cart with friction. Stiffness and damping (k1, k2, b1, b2, b3) are
    drawn anew every episode from a folded normal, and three Ornstein-Uhlenbeck
    processes push the cart velocity and the two angular rates. The goal is to
    keep the pendulum upright and the cart near the origin for 10 s.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the normalised cart force. The applied force is
    ``F = clip(a, -1, 1) · F_max`` newtons, positive towards +z.

    With no force limit (``SimParams(F_max=None)``, ``sim=unbounded``) the space stays ``Box(-1, 1)``
    (SB3 actors squash into it) and keeps a scale: ``F = a · 20 N``
    (:data:`~fipwc_cli.model.params.DEFAULT_ACTION_SCALE`, ``sim.action_scale``), with ``a`` *not* clipped,
    so any finite action is applied (``a = 3`` gives 60 N) and no step counts as saturated. An agent
    whose actor ends in tanh therefore commands at most ±20 N, the bound it records in its model file.

    ## Observation Space
    ``Box(-1e9, 1e9, (6,), float32)``, the full state:

    | Num | Observation                      | Unit  |
    |-----|----------------------------------|-------|
    | 0   | cart position z                  | m     |
    | 1   | cart velocity ż                  | m/s   |
    | 2   | beam-midpoint angle φ (from up)  | rad   |
    | 3   | beam-midpoint rate φ̇             | rad/s |
    | 4   | tip angle θ (from up)            | rad   |
    | 5   | tip rate θ̇                       | rad/s |

    Angles are positive when the pendulum leans towards +z.

    ## Rewards
    ``r = -dt (Σ wᵢ xᵢ² + 0.1 F²)`` with w = [0.1, 0.5, 1, 1, 1.2, 1], on the
    state after the disturbance is added. A step whose state leaves ±1e9 or is
    non-finite scores −1e7 and ends the episode (the paper's rule).

    ## Starting State
    x = 0 and the OU states at y0 (0). The plant parameters are drawn at reset.

    ## Episode End
    Terminated on divergence (above). Truncated after ``duration / dt`` steps
    (1000 by default).

    ## Arguments
    ``gymnasium.make("fipwc/FIPWC-v0", plant=..., disturbance=..., uncertainty=..., sim=..., reward=...,
    render_mode=None)``. Each of ``plant``, ``disturbance``, ``uncertainty`` and ``sim`` takes the name of a
    preset of its config group (``disturbance="no_zdot"``, ``sim="unbounded"``), a dict of overrides of the
    default preset (``sim={"F_max": None}``, ``disturbance={"zdot": {"enabled": False}}``), or the project's own
    dataclass (``SimParams(F_max=10.0)``); ``reward`` a dict of ``sim.reward`` overrides or a ``RewardSpec``.
    Names and dicts are composed as the CLI composes them, so a bad value gets the CLI's one-line error
    (a :class:`~fipwc_cli.errors.FipwcError`) at construction, e.g. rl-zoo3's
    ``--env-kwargs disturbance:"'no_zdot'"``.

    ``gymnasium.make_vec("fipwc/FIPWC-v0", num_envs=N, vectorization_mode="vector_entry_point", ...)``
    returns :class:`fipwc_cli.vector_env.FIPWCVectorEnv`, N envs stepped in one kernel call, equal to this env
    bit for bit.

    ``reset(seed=s, options={"run": i})`` replays run ``i`` of a Monte Carlo study
    with seed ``s`` exactly (same plant, same disturbances). Without ``"run"`` the
    env draws from ``self.np_random`` as usual.

    ``info`` carries ``params`` (the sampled k1..b3), ``disturbance`` (the OU
    sample added this step, [m/s, rad/s, rad/s]), ``force`` (applied, N) and
    ``saturated``.

    ## Version History
    * v0: initial version; ``F_max=None`` (no limit, ``F = a · 20 N`` unclipped) added without a
      version bump, since bounded behaviour is unchanged. Steps through the engine's chunk kernel (the
      one decision step of every engine; same numbers as before, bit for bit); config-group names and
      dicts accepted as arguments, and ``make_vec`` added, without a bump.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}  # per instance: 1 / sim.dt (100 at 0.01 s)

    def __init__(self, plant: PlantParams | str | dict | None = None,
                 disturbance: OUDisturbance | str | dict | None = None,
                 uncertainty: Uncertainty | str | dict | None = None, sim: SimParams | str | dict | None = None,
                 reward: RewardSpec | dict | None = None, render_mode: str | None = None) -> None:
        from fipwc_cli.builders import scenario_from_arguments

        sc = scenario_from_arguments(plant=plant, disturbance=disturbance, uncertainty=uncertainty, sim=sim,
                                     reward=reward)
        self.scenario = sc
        self.nominal, self.disturbance, self.uncertainty = sc.plant, sc.disturbance, sc.uncertainty
        self.sim, self.reward_spec = sc.sim, sc.reward
        # Videos play in real time: one frame per simulation step.
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self.sim.dt))}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        b = np.float32(self.reward_spec.bound)
        self.observation_space = spaces.Box(-b, b, shape=(6,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._x = np.zeros((1, 6))
        self._rng: np.random.Generator | None = None
        self._ch: Chunk | None = None
        self.params = self.nominal
        self._t = 0

    def _obs(self) -> np.ndarray:
        return observe(self._x[0], self.reward_spec.bound)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "run" in options:
            if seed is None:
                raise ValueError("reset(options={'run': i}) needs the study seed: reset(seed=s, ...)")
            self._rng = run_rng(seed, int(options["run"]))
        else:
            self._rng = self.np_random
        self.params = self.uncertainty.apply(self.nominal, self._rng.standard_normal(len(UNCERTAIN)))
        # A chunk of one run with room for one step's OU normals: they are drawn step by step, so an episode
        # ended early leaves the generator where it always did (the next unseeded reset draws the same plant).
        self._ch = Chunk(self.scenario, self.params, np.zeros((1, 1, 3)))
        self._x = np.zeros((1, 6))
        self._t = 0
        return self._obs(), {"params": self._param_info()}

    def _param_info(self) -> dict[str, float]:
        return {n: float(getattr(self.params, n)) for n in UNCERTAIN}

    def step(self, action):
        a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {a!r}")
        return self.step_force(action_to_force(np.array([a]), self.sim.action_scale)[0])

    def step_force(self, force: float):
        """One step with the requested cart force ``force`` [N] itself (saturated at ``F_max`` as ever) instead of
        a normalised action: what a policy with its own action map (a residual on a law) commands."""
        if self._ch is None:
            raise RuntimeError("call reset() before step()")
        ch = self._ch
        ch.oxi[0, 0] = self._rng.standard_normal((1, 3))[0]
        ch.x[:] = self._x  # the env's state is its own (tests and users may set it)
        ch.alive[0] = True
        nsat = int(ch.nsat[0])
        ch.advance(np.array([float(force)]), 0)
        self._x = ch.x_next.copy()
        r, terminated = float(ch.r[0]), not bool(ch.alive[0])
        self._t += 1
        truncated = not terminated and self._t >= self.sim.steps
        info = {"params": self._param_info(), "disturbance": ch.y[0].copy(), "force": float(ch.F[0]),
                "saturated": bool(ch.nsat[0] > nsat)}
        return self._obs(), r, terminated, truncated, info

    @property
    def state(self) -> np.ndarray:
        """The current full-precision state (6,)."""
        return self._x[0].copy()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from fipwc_cli.frame import draw_frame

        return draw_frame(self._x[0], self.nominal)
