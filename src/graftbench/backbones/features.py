"""Dataset features and normalisation statistics in the form lerobot's policy configs and processors take."""

from __future__ import annotations

import dataclasses

import torch

from ..data import keys


@dataclasses.dataclass(frozen=True)
class Features:
    cameras: tuple[str, ...]
    state_dim: int
    action_dim: int
    chunk: int
    image_size: int = 224  # what the frame cache serves

    def policy_config(self, device: str, **image) -> dict:
        """The lerobot config values every backbone takes from the features (and its own image
        setting, e.g. `image_resolution`)."""
        inputs, outputs = self.policy_features()
        return {
            "device": device,
            "chunk_size": self.chunk,
            "n_action_steps": self.chunk,
            "input_features": inputs,
            "output_features": outputs,
            **image,
        }

    def policy_features(self):
        from lerobot.configs import FeatureType, PolicyFeature

        inputs = {cam: PolicyFeature(FeatureType.VISUAL, (3, self.image_size, self.image_size)) for cam in self.cameras}
        inputs[keys.OBS_STATE] = PolicyFeature(FeatureType.STATE, (self.state_dim,))
        return inputs, {keys.ACTION: PolicyFeature(FeatureType.ACTION, (self.action_dim,))}


def norm_stats_tensors(norm_stats: dict | None) -> dict | None:
    """split-stage normalisation statistics JSON ({key: {mean: [...], ...}}) -> {key: {stat: tensor}}."""
    if norm_stats is None:
        return None
    return {
        key: {k: torch.tensor(v, dtype=torch.float32) for k, v in s.items() if isinstance(v, list)}
        for key, s in norm_stats.items()
        if isinstance(s, dict)
    }
