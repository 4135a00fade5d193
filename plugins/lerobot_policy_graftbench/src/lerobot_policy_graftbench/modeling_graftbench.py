"""A grafted policy as a lerobot PreTrainedPolicy: graftbench rebuilds the cell (the backbone
variant with its graft), and lerobot's `from_pretrained` loads model.safetensors into it. The
file holds only what the released backbone and encoder do not provide (the trained head, and a
base trained by graftbench itself), so loading is non-strict by lerobot's default."""

from __future__ import annotations

from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

from .configuration_graftbench import GraftbenchConfig


class GraftbenchPolicy(PreTrainedPolicy):
    config_class = GraftbenchConfig
    name = "graftbench"

    def __init__(self, config: GraftbenchConfig, **kwargs):
        super().__init__(config)
        from graftbench.backbones import build
        from graftbench.backbones.base import GraftSpec
        from graftbench.backbones.features import Features

        f = dict(config.features)
        features = Features(tuple(f["cameras"]), f["state_dim"], f["action_dim"], f["chunk"], f["image_size"])
        built = build(
            config.backbone,
            config.variant,
            GraftSpec.from_dict(config.graft),
            features,
            config.norm_stats,
            config.device or "cpu",
        )
        self.model = built.policy
        self.graftbench_preprocessor = built.preprocessor  # the normalisation graftbench trained with

    def get_optim_params(self):
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self.model.reset()

    def forward(self, batch: dict[str, Tensor]):
        return self.model.forward(batch)

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.model.predict_action_chunk(batch, **kwargs)

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.model.select_action(batch, **kwargs)
