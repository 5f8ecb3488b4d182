"""Observation scaling inside the policy: a fixed, saved part of the network.

``ScaledObs`` divides each observation by a fixed scale and clamps to ±clip
before the actor and critic MLPs. Because it is a features extractor, it is
saved in the SB3 zip and applied identically by ``model.predict`` and by the
batch policy controller; nothing outside the model has to remember it.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class ScaledObs(BaseFeaturesExtractor):
    """``f(o) = clamp(o / scale, −clip, clip)`` (no trainable parameters)."""

    def __init__(self, observation_space: gym.spaces.Box, scale: list[float], clip: float = 10.0) -> None:
        super().__init__(observation_space, features_dim=int(observation_space.shape[0]))
        if len(scale) != observation_space.shape[0]:
            raise ValueError(f"agent.aids.obs_scale needs {observation_space.shape[0]} values, got {len(scale)}")
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.clip = float(clip)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return torch.clamp(observations / self.scale, -self.clip, self.clip)


class PolicyInputs(BaseFeaturesExtractor):
    """The identity on pre-computed policy inputs, carrying the policy's input and action spec.

    The inputs themselves are computed outside the network by :func:`fipwc_cli.policy_inputs.compute`
    (they need the previous state and action). This extractor exists so that the model file
    records which ``features`` it was trained on and its ``action_map`` (plain or residual on a
    base law): both are saved in the SB3 zip with the policy's kwargs, and
    :mod:`fipwc_cli.controllers.policy` reads them back, so nothing outside the file has to remember.
    """

    def __init__(self, observation_space: gym.spaces.Box, features: list[str], action_map: dict | None = None
                 ) -> None:
        from fipwc_cli.policy_inputs import dim

        super().__init__(observation_space, features_dim=int(observation_space.shape[0]))
        if dim(features) != observation_space.shape[0]:
            raise ValueError(f"features {list(features)} give {dim(features)} inputs, the observation space has "
                             f"{observation_space.shape[0]}")
        self.features = list(features)
        self.action_map = action_map

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations
