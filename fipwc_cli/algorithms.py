"""The learning algorithms ``fipwc train`` knows, in one table (as rl-baselines3-zoo's ``ALGOS``).

Adding an SB3 off-policy algorithm is one entry here and one preset ``conf/agent/<name>.yaml`` (with
``algo: <name>``): training builds it (:mod:`fipwc_cli.train.sb3_model`), checks ``agent.extra`` against its
signature, resumes it from checkpoints, and ``fipwc evaluate`` reads its actor back
(:mod:`fipwc_cli.controllers.policy`) by the policy module its model file records.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Algorithm:
    """One algorithm.

    Attributes:
        name: the ``agent.algo`` value.
        sb3_class: the class's name in ``stable_baselines3`` (None: not an SB3 algorithm, e.g. ES).
        actor: how its saved actor is read back: ``td3`` (a deterministic ``mu`` network, DDPG and TD3) or
            ``sac`` (SAC's mean action); None if it saves no SB3 model of its own.
        policy_module: the module of its policy class, as a saved model records it.
        defaults: SB3 keyword arguments fipwc sets for it unless ``agent.extra`` does.
    """

    name: str
    sb3_class: str | None
    actor: str | None = None
    policy_module: str | None = None
    defaults: dict[str, Any] = field(default_factory=dict)

    def sb3(self):
        """The unmodified stable-baselines3 class (its signature lists what ``agent.extra`` may set)."""
        import stable_baselines3

        return getattr(stable_baselines3, self.sb3_class)


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("ddpg", "DDPG", actor="td3", policy_module="stable_baselines3.td3.policies"),
    Algorithm("td3", "TD3", actor="td3", policy_module="stable_baselines3.td3.policies"),
    Algorithm("sac", "SAC", actor="sac", policy_module="stable_baselines3.sac.policies"),
    Algorithm("es", None),  # an evolution strategy over the actor's weights (fipwc_cli/train/es.py)
)}

ACTOR_LOADERS: dict[str, str] = {a.policy_module: a.actor for a in ALGORITHMS.values() if a.policy_module}
"""Policy module recorded in a model file → how its actor is read (``td3`` or ``sac``)."""
