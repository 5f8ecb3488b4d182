"""The SB3 algorithms of :data:`fipwc_cli.algorithms.ALGORITHMS` with two training aids on the actor's learning rate.

* ``actor_lr_scale``: the actor learns at ``learning_rate × actor_lr_scale`` while the critic learns
  at ``learning_rate``. A critic that moves faster than the actor gives the actor better gradients.
* ``actor_warmup``: for the first ``actor_warmup`` transitions the actor's rate is 0, so the critic
  first learns the value of the initial policy (the base law, when the policy is a residual) and the
  actor does not follow the gradients of an untrained critic away from it. Target networks keep
  their usual soft updates.

Everything else is SB3's algorithm unchanged; the saved files are ordinary SB3 models.
"""

from __future__ import annotations

import functools

from fipwc_cli.algorithms import ALGORITHMS


class _ActorRate:
    def __init__(self, *args, actor_lr_scale: float = 1.0, actor_warmup: int = 0, **kwargs) -> None:
        self.actor_lr_scale = float(actor_lr_scale)
        self.actor_warmup = int(actor_warmup)
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        scale = 0.0 if self.num_timesteps < getattr(self, "actor_warmup", 0) else getattr(self, "actor_lr_scale", 1.0)
        for group in self.actor.optimizer.param_groups:
            group["lr"] = group["lr"] * scale


@functools.cache
def trainer_class(name: str):
    """The SB3 class of algorithm ``name`` (:data:`fipwc_cli.algorithms.ALGORITHMS`) with the actor-rate aids."""
    base = ALGORITHMS[name].sb3()
    return type(base.__name__, (_ActorRate, base), {"__module__": __name__, "__doc__": base.__doc__})
