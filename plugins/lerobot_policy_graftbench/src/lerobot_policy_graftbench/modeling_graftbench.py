"""A grafted policy as a lerobot PreTrainedPolicy.

`GraftbenchPolicy(config)` rebuilds the cell with graftbench (the backbone variant and its graft)
and obtains every frozen part from where `config.frozen_weights` says: a released checkpoint or
timm weights at their locked commit from the hub cache (offline first, each file checked against
its lock entry), or random encoder weights redrawn from their fixed seed and checked against the
sha256 recorded at export. model.safetensors holds exactly the rest: what graftbench trained (the
head, LoRA adapters, a native connector) and whatever has no public reference (a tiny base trained
or generated here, an encoder from a local weights file).

Loading goes through lerobot's own `from_pretrained`; the two hooks lerobot gives a policy
(`_save_pretrained`, `_load_as_safetensor`) write and read that split, and every load is strict:
a key missing from the file or a key the file should not hold raises, naming them, whatever
`strict` says. `policy.state_dict()` stays the whole model, as torch code expects.

Why reference rather than store the frozen weights: they are the same in every cell of a
backbone (or of an encoder), and at the paper's sizes storing them would put the 14.5 GB pi0.5
checkpoint, the 0.9 GB SmolVLA one and up to 372 MB of encoder into each of the study's cells.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
from pathlib import Path

import torch
from huggingface_hub.constants import SAFETENSORS_SINGLE_FILE
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.device_utils import resolve_safetensors_device
from torch import Tensor

from .configuration_graftbench import ACTION, STATE, GraftbenchConfig

REFERENCED = ("seed", "hub", "folder")  # frozen_weights sources that model.safetensors does not hold
FIX = "re-export the cell with `graftbench export`"


class GraftbenchPolicy(PreTrainedPolicy):
    config_class = GraftbenchConfig
    name = "graftbench"

    def __init__(self, config: GraftbenchConfig, norm_stats: dict | None = None, export: bool = False, **kwargs):
        """`norm_stats` (graftbench's split statistics, JSON form) only builds graftbench's own
        processors (`graftbench_processors`, what `graftbench export` saves); a lerobot user loads
        the saved ones with `make_pre_post_processors`. `export`: graftbench is exporting the
        cell, so a stored encoder is built as it was trained (from its weights file) for its
        tensors to be saved; otherwise (a load) as architecture only, model.safetensors filling
        it. Other keyword arguments that lerobot's factory passes (dataset_stats, dataset_meta)
        are not needed: statistics live in the processors."""
        super().__init__(config)
        config.validate_features()
        from graftbench.backbones import build
        from graftbench.backbones.base import GraftSpec
        from graftbench.backbones.features import Features

        spec = GraftSpec.from_dict(config.graft)
        if _source(config, "encoder") == "stored" and not export:  # architecture only: the file holds it
            spec = dataclasses.replace(spec, pretrained=False, weights_file=None, weights_sha256=None)
        features = Features(
            tuple(config.cameras),
            config.input_features[STATE].shape[0],
            config.output_features[ACTION].shape[0],
            config.chunk_size,
            config.image_size,
        )
        with _pinned(config):
            built = build(
                config.backbone,
                config.variant,
                spec,
                features,
                norm_stats,
                config.device or "cpu",
                config.layers,
                compute_dtype=config.compute_dtype,
                precision=config.precision,
            )
        self.autocast = built.autocast  # every forward below runs in the cell's layout
        self.model = built.policy
        self.model.config.n_action_steps = config.n_action_steps
        self.model.reset()  # its action queue is sized by n_action_steps
        self.graftbench_processors = (built.preprocessor, built.postprocessor)
        self.referenced_keys = _referenced_keys(self)
        self.stored_keys = frozenset(self.state_dict()) - self.referenced_keys
        _check_encoder_digest(self)

    # ---- lerobot's save/load hooks: the stored part only, strictly ----------------------------
    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        from safetensors.torch import save_file

        self.config._save_pretrained(save_directory)
        state = self.state_dict() if state_dict is None else state_dict
        # clones: safetensors refuses tensors that share storage (tied weights keep both names)
        tensors = {k: v.detach().cpu().clone().contiguous() for k, v in state.items() if k in self.stored_keys}
        save_file(tensors, str(Path(save_directory) / SAFETENSORS_SINGLE_FILE), metadata={"format": "pt"})

    @classmethod
    def _load_as_safetensor(cls, model: GraftbenchPolicy, model_file: str, map_location: str, strict: bool):
        from safetensors.torch import load_file

        from graftbench.engine.errors import ConfigError

        state = load_file(model_file, device=resolve_safetensors_device(map_location))
        missing = sorted(model.stored_keys - set(state))
        unexpected = sorted(set(state) - model.stored_keys)
        if missing or unexpected:
            raise ConfigError(
                model_file,
                "",
                f"does not fit the cell's graft: {len(missing)} missing key(s) {missing[:3]}, "
                f"{len(unexpected)} unexpected key(s) {unexpected[:3]} (the frozen weights come from "
                f"config.json frozen_weights, not from this file)",
                FIX,
            )
        result = model.load_state_dict(state, strict=False)
        left = set(result.missing_keys) - model.referenced_keys
        if left or result.unexpected_keys:  # cannot happen after the check above, unless torch changes
            raise ConfigError(model_file, "", f"loaded with {sorted(left)[:3]} missing", FIX)
        return model

    # ---- the policy API, delegated to the grafted lerobot policy ------------------------------
    def get_optim_params(self):
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self.model.reset()

    def forward(self, batch: dict[str, Tensor]):
        with self.autocast():
            return self.model.forward(batch)

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        with self.autocast():
            return self.model.predict_action_chunk(batch, **kwargs)

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        with self.autocast():
            return self.model.select_action(batch, **kwargs)


def _source(config: GraftbenchConfig, part: str) -> str | None:
    return (config.frozen_weights.get(part) or {}).get("source")


def _label(config: GraftbenchConfig) -> str:
    cell = ",".join(f"{k}={v}" for k, v in config.cell.items()) or config.backbone
    return f"graftbench policy [{cell}] config.json"


def _pinned(config: GraftbenchConfig):
    """The lock entries the cell carries, pinned while it is built (graftbench.remote): a released
    checkpoint, what it loads in turn and timm weights then load at their commit, files checked."""
    hub = config.frozen_weights.get("hub") or {}
    if not hub:
        return contextlib.nullcontext()
    from graftbench import remote

    return remote.pinned_doc({"inputs": hub}, f"{_label(config)} frozen_weights.hub", "graftbench export")


def _referenced_keys(policy: GraftbenchPolicy) -> frozenset[str]:
    """State-dict keys whose tensors come from a reference, not from model.safetensors: the
    candidate encoder's frozen tensors (source seed or hub), and the backbone's outside the graft
    (source hub or folder). Whatever the cell trains is always stored."""
    config, inner = policy.config, policy.model
    names = set(policy.state_dict())
    prefix = {id(m): name + "." for name, m in policy.named_modules()}
    vision = getattr(inner.adapter.vision_owner(inner), "grafted_vision", None)
    referenced: set[str] = set()
    if _source(config, "encoder") in REFERENCED and vision is not None and vision.encoder is not None:
        referenced |= {k for k in names if k.startswith(prefix[id(vision.encoder)])}
    if _source(config, "backbone") in REFERENCED:
        graft = prefix[id(vision)] if vision is not None else None
        referenced |= {k for k in names if not (graft and k.startswith(graft))}
    trained = {prefix[id(inner)] + n for n, p in inner.named_parameters() if p.requires_grad}
    return frozenset(referenced - trained)


def encoder_keys(policy: GraftbenchPolicy) -> list[str]:
    """The referenced tensors of the candidate encoder (what a seed reference's sha256 covers)."""
    inner = policy.model
    vision = getattr(inner.adapter.vision_owner(inner), "grafted_vision", None)
    if vision is None or vision.encoder is None:
        return []
    prefix = next(name + "." for name, m in policy.named_modules() if m is vision.encoder)
    return sorted(k for k in policy.referenced_keys if k.startswith(prefix))


def tensors_sha256(state: dict[str, Tensor], keys: list[str]) -> str:
    """sha256 over each tensor's name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for key in keys:
        t = state[key].detach().cpu().contiguous()
        digest.update(f"{key}\0{t.dtype}\0{tuple(t.shape)}\0".encode())
        digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def built_with() -> dict[str, str]:
    """The libraries whose versions decide what a seed draws (recorded beside its sha256)."""
    import importlib.metadata

    return {name: importlib.metadata.version(name) for name in ("torch", "timm")}


def _check_encoder_digest(policy: GraftbenchPolicy) -> None:
    """A seed-drawn encoder: record its sha256 (at export, where the cell was trained) or check it
    (anywhere else). A different torch or timm may draw other weights from the same seed; the head
    was trained on these, so that is refused rather than silently predicting with other ones."""
    ref = policy.config.frozen_weights.get("encoder") or {}
    if ref.get("source") != "seed":
        return
    keys = encoder_keys(policy)
    digest = tensors_sha256(policy.state_dict(), keys)
    if not ref.get("sha256"):
        ref.update(sha256=digest, tensors=len(keys), built_with=built_with())
        return
    if digest != ref["sha256"]:
        from graftbench.engine.errors import ConfigError

        raise ConfigError(
            _label(policy.config),
            "frozen_weights.encoder.sha256",
            f"{ref.get('pretrained_tag')} redrawn from seed {ref.get('init_seed')} has sha256 {digest[:12]}, the cell was "
            f"trained on {ref['sha256'][:12]} (drawn with {ref.get('built_with')}, here {built_with()})",
            "install the recorded versions (graftbench's uv.lock), or export the cell with its encoder stored",
        )
