"""The configuration of a grafted policy, in lerobot's standard fields where lerobot has one.

lerobot's own fields: `input_features` (the cameras as VISUAL at the study's frame size, the state
as STATE) and `output_features` (the action), `chunk_size` / `n_action_steps`, `device`. graftbench's
own: which backbone and variant, the graft (`graftbench.backbones.base.GraftSpec.to_dict()`), the
cell it was trained as, and `frozen_weights`: where each frozen part's weights come from.

`frozen_weights` (written by `graftbench export`, read by `GraftbenchPolicy`):

    encoder   {"source": "seed", "pretrained_tag", "init_seed", "sha256", "tensors", "built_with"}
                  random weights (pretrained=False) drawn from a fixed seed: rebuilt, and the
                  rebuilt tensors' sha256 checked against the one recorded at export
              {"source": "hub", "repo_id", "revision"}
                  timm weights at the locked commit, loaded from the hub cache (offline first)
              {"source": "stored"}   the weights are in model.safetensors (a local weights file)
              absent                 the cell uses the backbone's own tower (native protocols)
    backbone  {"source": "stored"}   in model.safetensors (a tiny base, trained or generated here)
              {"source": "hub", "repo_id", "revision"}   the released checkpoint at its locked commit
              {"source": "folder", "path"}               a local checkpoint folder (not portable)
    tokenizer {"source": "hub", "repo_id", "revision"}   a released backbone's tokenizer repository
                  (for the reader: the processor's tokenizer step carries its own reference);
              absent   graftbench's generated tokenizer of a local variant
    hub       {repo_id: lock entry}  the lock entries (commit, file sizes and sha256) of every
                  repository the cell loads, pinned while it is built (graftbench.remote)

Nothing else (normalisation statistics, tokenizer) is in this file: lerobot's processor files
beside it hold them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import FeatureType
from lerobot.configs.policies import PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig

STATE = "observation.state"
ACTION = "action"


@PreTrainedConfig.register_subclass("graftbench")
@dataclass
class GraftbenchConfig(PreTrainedConfig):
    backbone: str = "smolvla"
    variant: str = "tiny"
    layers: int | None = None  # backbones.<name>.layers: a declared depth cut (None: all layers)
    cell: dict[str, Any] = field(default_factory=dict)  # backbone, suite, encoder, seed, protocol
    graft: dict[str, Any] = field(default_factory=dict)  # GraftSpec.to_dict()
    frozen_weights: dict[str, Any] = field(default_factory=dict)  # see the module docstring
    chunk_size: int = 50  # actions predicted per call (the study's window length)
    n_action_steps: int = 50  # of those, how many select_action plays before predicting again
    lr: float = 1e-4
    # the layout it runs in (graftbench.backbones.base.Built): fp32 by default, which runs on any
    # device; the study's CUDA layout is compute_dtype=bf16 with precision=bf16 (bf16 autocast)
    compute_dtype: str = "fp32"  # the frozen weights' dtype: fp32 or bf16
    precision: str = "fp32"  # the autocast of every forward: fp32, bf16 or fp16

    def __post_init__(self):
        super().__post_init__()
        if self.compute_dtype == "bf16" and self.precision != "bf16":
            raise ValueError(f"compute_dtype bf16 needs precision bf16 (bf16 autocast), not {self.precision!r}")
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ValueError(f"n_action_steps {self.n_action_steps} must be in 1..chunk_size ({self.chunk_size})")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.lr)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError("a graftbench policy needs at least one VISUAL input feature (its cameras)")
        if STATE not in self.input_features or ACTION not in self.output_features:
            raise ValueError(f"a graftbench policy needs input '{STATE}' and output '{ACTION}'")
        shapes = {tuple(f.shape) for f in self.image_features.values()}
        side = self.image_size
        if shapes != {(3, side, side)}:
            raise ValueError(f"the cameras must share one (3, S, S) shape (the study's frames), not {sorted(shapes)}")

    @property
    def image_size(self) -> int:
        """The side of the study's frames (each camera's VISUAL shape is (3, S, S))."""
        return int(next(iter(self.image_features.values())).shape[-1])

    @property
    def cameras(self) -> list[str]:
        return [k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL]
