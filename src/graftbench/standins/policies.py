"""The policy and model stand-ins: SmolVLA and pi0.5 at their released sizes, dtypes and
checkpoint layouts with random weights, SmolVLM2's repository (config, processor, tokenizer),
PaliGemma's tokenizer and the timm encoders' weights.

The two policies are built on the meta device and their model.safetensors is streamed tensor by
tensor (graftbench.safetensors_stream), each tensor drawn as it is written (`_Draw`): the writer
never holds the model, so a 14.5 GB float32 file is written with a peak of one tensor.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

from .repos import SMOLVLM, timm_repos

WEIGHT_SEED = 0


def write_smolvlm(out: Path) -> None:
    from ..backbones.smolvla.configuration import VARIANTS, _write_vlm_dir

    _write_vlm_dir(out, VARIANTS["real500m"])


def write_paligemma_tokenizer(out: Path) -> None:
    """The tokenizer files, and the repository's config.json (transformers' PaliGemma defaults:
    AutoTokenizer reads a repository's config before its tokenizer)."""
    from transformers import PaliGemmaConfig

    from ..backbones.pi05.tiny_patches import tokenizer_dir

    PaliGemmaConfig().save_pretrained(out)
    for path in Path(tokenizer_dir()).iterdir():
        if path.is_file():
            shutil.copy(path, out / path.name)


def write_smolvla(out: Path) -> None:
    """Needs SMOLVLM in the cache this process reads (HF_HOME): SmolVLA loads it by hub id.
    Stored as lerobot's SmolVLA holds itself once it has loaded the VLM (`smolvla_dtype`)."""
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy, make_smolvla_pre_post_processors

    config = SmolVLAConfig(vlm_model_name=SMOLVLM, load_vlm_weights=False, **_released_features(6, 6, 3, 256))
    policy = _empty(SmolVLAPolicy, config)
    # the released checkpoint was fine-tuned from the VLM's weights; graftbench never loads them
    # (every weight it keeps is in model.safetensors), so this only mirrors the released config
    policy.config.load_vlm_weights = True
    _save_policy(policy, out, make_smolvla_pre_post_processors(policy.config, dataset_stats=None), smolvla_dtype)


# the k/v projections of an expert layer that cross-attends to the VLM: with the released config's
# attention_mode "cross_attn" and self_attn_every_n_layers 2 (SmolVLAConfig's defaults), every odd layer
_EXPERT_CROSS_KV = re.compile(r"model\.vlm_with_expert\.lm_expert\.layers\.(\d*[13579])\.self_attn\.[kv]_proj\.")


def smolvla_dtype(name: str):
    """The dtype `lerobot/smolvla_base` stores a tensor in (906,712,520 bytes, mostly bf16: public
    file metadata): what lerobot's SmolVLA holds once it has loaded the VLM (backbones.smolvla.
    modeling.hold_in, "bf16"), so what a SmolVLA trained and saved by lerobot stores. bf16 for the
    VLM (loaded with `torch_dtype="bfloat16"`) and the expert (built from the VLM's text config,
    whose dtype transformers then sets to bf16), but fp32 for the k/v projections of the expert's
    cross-attention layers, which lerobot re-creates as plain nn.Linear after that, and for
    SmolVLA's own projections: 446.8M bf16 + 3.3M fp32 values."""
    import torch

    vlm_or_expert = name.startswith(("model.vlm_with_expert.vlm.", "model.vlm_with_expert.lm_expert."))
    return torch.bfloat16 if vlm_or_expert and not _EXPERT_CROSS_KV.match(name) else torch.float32


# Gemma's tied input embedding and output head under openpi's names (PI0Pytorch's own: lerobot's
# backbones.pi05.modeling.HEAD / EMBEDDING less the policy's "model." prefix). openpi ties them, so
# safetensors' save_model stored the matrix once, under the first name in sorted order (the head),
# and named the other in the metadata; lerobot's PI05Policy builds them apart (and fills the
# embedding from the head at load: `_fix_pytorch_state_dict_keys`)
PI05_TIE = (
    "paligemma_with_expert.paligemma.lm_head.weight",
    "paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight",
)


def write_pi05(out: Path) -> None:
    """Needs PALIGEMMA in the cache this process reads: pi0.5's processor loads it by hub id.
    Built on the meta device and drawn tensor by tensor, so the writer's peak is its largest
    tensor (the head, 2.1 GB), not the model; laid out by `save_pi05`."""
    from lerobot.policies.pi05 import PI05Config, PI05Policy, make_pi05_pre_post_processors

    config = PI05Config(dtype="float32", **_released_features(32, 32, 3, 224))
    processors = make_pi05_pre_post_processors(config, dataset_stats=None)  # first: it fails fast
    save_pi05(_empty(PI05Policy, config), out, processors)


def save_pi05(policy, out: Path, processors=()) -> None:
    """A PI05Policy saved as `lerobot/pi05_base` is laid out (public file metadata: 812 tensors,
    all F32, 14,467,165,872 bytes): openpi's checkpoint converted to PyTorch, i.e. safetensors'
    `save_model` of `policy.model` (PI0Pytorch; no "model." prefix) with its embedding tied to the
    head (`PI05_TIE`). Of the layouts a release could have, only this one has the release's header
    size: lerobot's own names make it 4,728 bytes longer, the embedding stored instead of the head
    24 bytes longer, the tie left out of the metadata 144 bytes shorter (tests/test_rehearsal.py). That
    is lerobot's PI05Policy (4,143,404,816 parameters) less the 257,152 x 2,048 embedding:
    3,616,757,520 values."""
    _save_policy(policy, out, processors, _float32, saved=policy.model, tied=[PI05_TIE])


def pi05_layout(policy):
    """The entries and metadata `save_pi05` writes for `policy` (checkpoint_layout)."""
    return checkpoint_layout(policy.model, _float32, tied=[PI05_TIE])


def _float32(name: str):
    import torch

    return torch.float32


def _empty(policy_cls, config):
    """The policy on the meta device (no memory, nothing drawn; buffers real): `_draw` draws it."""
    from ..backbones.loading import base_construction

    with base_construction(config, True):
        return policy_cls(config)


def write_timm(out: Path, repo_id: str) -> None:
    import timm
    import torch

    name = timm_repos()[repo_id]
    torch.manual_seed(WEIGHT_SEED)
    model = timm.create_model(name, pretrained=False)
    timm.models._hub.save_for_hf(model, str(out), safe_serialization=True)


def _released_features(state: int, action: int, cameras: int, side: int) -> dict:
    """Input/output features of the kind a released checkpoint records (the cells set their own)."""
    from lerobot.configs import FeatureType, PolicyFeature

    inputs = {
        f"observation.images.camera{i + 1}": PolicyFeature(FeatureType.VISUAL, (3, side, side)) for i in range(cameras)
    }
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (state,))
    return {"input_features": inputs, "output_features": {"action": PolicyFeature(FeatureType.ACTION, (action,))}}


def _save_policy(policy, out: Path, processors, stored_dtype, omit=frozenset(), saved=None, tied=()) -> None:
    """What lerobot's `save_pretrained` writes (config.json, model.safetensors) and the processor
    files, the weights streamed tensor by tensor (safetensors_stream) with each tensor drawn only
    when it is written (`_Draw`), laid out by `checkpoint_layout` of `saved` (the module whose
    state dict the file holds: the policy, as lerobot saves it, unless given)."""
    from .. import safetensors_stream

    saved = policy if saved is None else saved
    policy.config._save_pretrained(out)
    for proc in processors:
        proc.save_pretrained(out)
    entries, metadata = checkpoint_layout(saved, stored_dtype, omit, tied)
    draw = _Draw(saved, WEIGHT_SEED)
    dtypes = {name: dtype for name, dtype, _ in entries}
    safetensors_stream.write(out / "model.safetensors", entries, lambda name: draw(name).to(dtypes[name]), metadata)


def checkpoint_layout(module, stored_dtype, omit=frozenset(), tied=()):
    """The safetensors entries (name, dtype, shape) and metadata of `module`'s checkpoint as
    safetensors' `save_model` writes it: every state-dict tensor but those in `omit`, each in
    `stored_dtype(name)`; tensors that are one (the same tensor under several names, or a group of
    names in `tied`: what the saving model held as one where this one holds several of a shape)
    stored once, under the first name in sorted order, the others named in the metadata as
    save_model names them ({other: kept}). Reads shapes only: the module may be on the meta device."""
    tensors = {k: v for k, v in module.state_dict(keep_vars=True).items() if k not in omit}
    one_of = {name: id(tensor) for name, tensor in tensors.items()}
    for group in tied:
        ids = {one_of[n] for n in group if n in tensors}
        shapes = {tuple(tensors[n].shape) for n in group if n in tensors}
        if len(shapes) > 1:
            raise ValueError(f"tied tensors {sorted(group)} differ in shape: {sorted(shapes)}")
        for name, i in one_of.items():
            if i in ids:
                one_of[name] = min(ids)
    names_of: dict[int, list[str]] = {}
    for name, i in one_of.items():
        names_of.setdefault(i, []).append(name)
    kept = {min(names): sorted(names) for names in names_of.values()}
    metadata = {other: keep for keep, names in kept.items() for other in names if other != keep}
    entries = [(name, stored_dtype(name), tuple(tensors[name].shape)) for name in sorted(kept)]
    return entries, metadata or None


class _Draw:
    """Random weights for a model built on the meta device, one module at a time: a tensor is drawn
    by the initialiser transformers gives its module (`_init_weights` of the nearest enclosing
    PreTrainedModel: its pretraining initialisation) or, outside transformers, by torch's
    `reset_parameters`, in float32, under a seed of its own (WEIGHT_SEED and the module's name),
    so the values do not depend on the order they are asked for. Holds one module's tensors at a
    time. Not always what lerobot's own construction draws (its pi0.5 Gemma layers keep torch's
    wider default init): random weights either way, of a sane scale. A tensor no initialiser
    touches keeps a plain draw (normal, std 0.02; zeros for a vector) rather than uninitialised
    memory. Buffers are real already (base_construction) and are returned as built."""

    def __init__(self, model, seed: int):
        from transformers import PreTrainedModel

        self.modules = dict(model.named_modules())
        self.seed = seed
        self.hf = {n for n, m in self.modules.items() if isinstance(m, PreTrainedModel)}
        self.cached: tuple[str, dict] = ("", {})

    def __call__(self, name: str):
        owner, _, attr = name.rpartition(".")
        module = self.modules[owner]
        if attr in module._buffers:
            return module._buffers[attr].detach().clone()
        if self.cached[0] != owner or attr not in self.cached[1]:
            self.cached = (owner, self._module(owner, module))
        return self.cached[1][attr]

    def _module(self, owner: str, module) -> dict:
        import torch
        from torch import nn

        meta = dict(module.named_parameters(recurse=False))
        digest = hashlib.sha256(f"{self.seed}/{owner}".encode()).digest()
        torch.manual_seed(int.from_bytes(digest[:8], "little") & (2**63 - 1))
        for n, p in meta.items():
            real = torch.zeros(p.shape, dtype=torch.float32)
            if real.dim() >= 2:
                real.normal_(0.0, 0.02)
            module.register_parameter(n, nn.Parameter(real, requires_grad=False))
        parts = owner.split(".") if owner else []
        hf = next((".".join(parts[:i]) for i in range(len(parts), -1, -1) if ".".join(parts[:i]) in self.hf), None)
        with torch.no_grad():
            if hf is not None:
                self.modules[hf]._init_weights(module)
            elif hasattr(module, "reset_parameters"):
                module.reset_parameters()
        drawn = {n: getattr(module, n).detach() for n in meta}
        for n, p in meta.items():  # back on the meta device: the module holds nothing
            module.register_parameter(n, p)
        return drawn
