"""The configuration of a grafted policy: which backbone and variant, which graft (encoder,
protocol, pool grid, head seed), the features and the normalisation statistics it was trained
with. Everything graftbench needs to rebuild the cell's architecture; the weights come from
model.safetensors."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs.policies import PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig


@PreTrainedConfig.register_subclass("graftbench")
@dataclass
class GraftbenchConfig(PreTrainedConfig):
    backbone: str = "smolvla"
    variant: str = "tiny"
    cell: dict[str, Any] = field(default_factory=dict)  # backbone, suite, encoder, seed, protocol
    graft: dict[str, Any] = field(default_factory=dict)  # graftbench.backbones.base.GraftSpec.to_dict()
    features: dict[str, Any] = field(default_factory=dict)  # cameras, state_dim, action_dim, chunk, image_size
    norm_stats: dict[str, Any] = field(default_factory=dict)  # the training split's statistics
    lr: float = 1e-4

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(int(self.features.get("chunk", 1))))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.lr)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        pass
