"""Released checkpoints as they may be laid out: every plausible key layout of a pi0.5 checkpoint
loads strictly (load_base_file, through `build` from a folder) with each tensor the one written, a
wrong key fails naming the file; SmolVLA is held in bf16 as lerobot holds it. Tiny policies, and
lerobot's own bf16 construction as the reference."""

from __future__ import annotations

import shutil

import pytest
import torch
from safetensors import safe_open

from graftbench import safetensors_stream, standins
from graftbench.backbones import build
from graftbench.backbones.pi05.modeling import EMBEDDING, HEAD
from tests.backbones.test_graft import FEATURES, NORM_STATS
from tests.backbones.test_loading import _meta_smolvla

torch.set_num_threads(1)

NATIVE = {"protocol": "native", "grid": 8}
PREFIX = "model."  # lerobot's policy holds PI0Pytorch as `model`; openpi saves PI0Pytorch itself


@pytest.fixture(scope="module")
def tiny_pi05():
    """A tiny pi0.5 with random weights (its embedding and head drawn apart, so that a test sees
    which one lands where): what the checkpoints below store, and their config."""
    return build("pi05", "tiny", NATIVE, FEATURES, NORM_STATS).policy


def _write(folder, config, tensors: dict, metadata=None):
    """A released checkpoint's folder: config.json and model.safetensors of `tensors`."""
    folder.mkdir()
    config._save_pretrained(folder)
    safetensors_stream.save(folder / "model.safetensors", tensors, metadata)
    return folder


# layout: (key prefix, which of Gemma's tied pair the file stores)
LAYOUTS = {
    "lerobot-both": (PREFIX, (HEAD, EMBEDDING)),  # lerobot's save_pretrained of its PI05Policy (built untied)
    "lerobot-head": (PREFIX, (HEAD,)),
    "lerobot-embedding": (PREFIX, (EMBEDDING,)),
    "openpi-head": ("", (HEAD,)),  # lerobot/pi05_base (standins.save_pi05): save_model of a tied PI0Pytorch
    "openpi-embedding": ("", (EMBEDDING,)),
    "openpi-both": ("", (HEAD, EMBEDDING)),
}


def _laid_out(state: dict, prefix: str, pair: tuple) -> tuple[dict, dict | None]:
    """{file key: tensor} and the metadata safetensors' save_model writes for a tied pair stored once."""
    stored = {prefix + k.removeprefix(PREFIX): v for k, v in state.items() if k not in (HEAD, EMBEDDING) or k in pair}
    metadata = None
    if len(pair) == 1:
        other = EMBEDDING if pair == (HEAD,) else HEAD
        metadata = {prefix + other.removeprefix(PREFIX): prefix + pair[0].removeprefix(PREFIX)}
    return stored, metadata


def _expected(state: dict, pair: tuple) -> dict:
    """What each policy tensor must hold after the load: its own tensor, or the tied one stored."""
    out = dict(state)
    if HEAD not in pair:
        out[HEAD] = state[EMBEDDING]
    if EMBEDDING not in pair:
        out[EMBEDDING] = state[HEAD]
    return out


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_every_pi05_key_layout_loads_strictly_with_each_tensor_as_written(tmp_path, tiny_pi05, layout):
    prefix, pair = LAYOUTS[layout]
    state = tiny_pi05.state_dict()
    stored, metadata = _laid_out(state, prefix, pair)
    folder = _write(tmp_path / layout, tiny_pi05.config, stored, metadata)
    assert not torch.equal(state[HEAD], state[EMBEDDING])
    built = build("pi05", str(folder), NATIVE, FEATURES, NORM_STATS)
    held = built.policy.state_dict()
    assert set(held) == set(state)
    for key, value in _expected(state, pair).items():
        assert held[key].dtype == value.dtype and torch.equal(held[key], value), key


EXPERT_MLP = "paligemma_with_expert.gemma_expert.model.layers.1.mlp.down_proj.weight"
# the release's layout with a fault: {file key: the release's key whose tensor it holds}
WRONG = {
    "a key renamed": lambda keys: {k.replace(".down_proj.", ".down.") if k == EXPERT_MLP else k: k for k in keys},
    "a key dropped": lambda keys: {k: k for k in keys if k != EXPERT_MLP},
    "a key too many": lambda keys: {k: k for k in keys} | {"paligemma_with_expert.extra.weight": EXPERT_MLP},
    "a DDP prefix": lambda keys: {f"module.{k}": k for k in keys},
}


@pytest.mark.parametrize("wrong", list(WRONG))
def test_a_layout_with_a_wrong_key_fails_naming_the_file(tmp_path, tiny_pi05, wrong):
    release, metadata = _laid_out(tiny_pi05.state_dict(), *LAYOUTS["openpi-head"])
    renamed = WRONG[wrong](list(release))
    folder = _write(tmp_path / "wrong", tiny_pi05.config, {new: release[old] for new, old in renamed.items()}, metadata)
    with pytest.raises(RuntimeError, match="base checkpoint does not fit") as err:
        build("pi05", str(folder), NATIVE, FEATURES, NORM_STATS)
    message = str(err.value)
    assert str(folder / "model.safetensors") in message and "\n" not in message


def test_the_pi05_stand_in_layout_loads_strictly(tmp_path):
    """standins.save_pi05 (the stand-in's writer) on a tiny pi0.5 on the meta device: openpi's
    names, the head stored, the tie in the metadata; it loads with each tensor the file's."""
    from lerobot.policies.pi05 import PI05Config, PI05Policy

    from graftbench.backbones.pi05 import tiny_pi05

    with tiny_pi05():
        config = PI05Config(
            paligemma_variant="tiny_vlm",
            action_expert_variant="tiny_expert",
            tokenizer_max_length=48,
            dtype="float32",
            **standins._released_features(8, 7, 2, 224),
        )
        standins.save_pi05(standins._empty(PI05Policy, config), tmp_path)
    header = safetensors_stream.read_header(tmp_path / "model.safetensors")
    assert header.pop("__metadata__") == {standins.PI05_TIE[1]: standins.PI05_TIE[0]}
    assert (HEAD.removeprefix(PREFIX), EMBEDDING.removeprefix(PREFIX)) == standins.PI05_TIE
    assert not [k for k in header if k.startswith(PREFIX)] and standins.PI05_TIE[1] not in header
    held = build("pi05", str(tmp_path), NATIVE, FEATURES, NORM_STATS).policy.state_dict()
    with safe_open(str(tmp_path / "model.safetensors"), framework="pt") as f:
        for key, value in held.items():
            name = standins.PI05_TIE[0] if key == EMBEDDING else key.removeprefix(PREFIX)
            assert torch.equal(value, f.get_tensor(name)), key
    assert set(header) | {standins.PI05_TIE[1]} == {k.removeprefix(PREFIX) for k in held}


# ---- SmolVLA's bf16 layout -------------------------------------------------------------------
def _cross_kv(policy) -> set[str]:
    """The k/v projections of the expert's cross-attention layers (lerobot's rule, from the config)."""
    cfg = policy.config
    every = cfg.self_attn_every_n_layers
    return {
        f"model.vlm_with_expert.lm_expert.layers.{i}.self_attn.{p}_proj.weight"
        for i in range(len(policy.model.vlm_with_expert.lm_expert.layers))
        if "cross" in cfg.attention_mode and not (every > 0 and i % every == 0)
        for p in "kv"
    }


def test_smolvla_held_in_bf16_is_lerobots_own_bf16_layout(tmp_path):
    """lerobot's SmolVLA, built with its VLM loaded in bf16 (a tiny VLM with saved random weights),
    against graftbench's bf16 hold (no VLM weights loaded): every parameter in the same dtype, the
    expert's cross-attention k/v fp32 (lerobot re-creates them after the bf16 load), the rest of
    the VLM and expert bf16; the stand-in stores each tensor in that dtype."""
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy
    from transformers import AutoConfig, SmolVLMForConditionalGeneration

    from graftbench.backbones.smolvla import GraftedSmolVLAPolicy, vlm_dir

    vlm = tmp_path / "vlm"
    shutil.copytree(vlm_dir("tiny"), vlm)
    SmolVLMForConditionalGeneration(AutoConfig.from_pretrained(vlm)).save_pretrained(vlm)
    common = FEATURES.policy_config("cpu", resize_imgs_with_padding=(224, 224))
    lerobots = SmolVLAPolicy(SmolVLAConfig(vlm_model_name=str(vlm), load_vlm_weights=True, **common))
    ours = GraftedSmolVLAPolicy(
        SmolVLAConfig(vlm_model_name=str(vlm), load_vlm_weights=False, **common), graft=NATIVE, compute_dtype="bf16"
    )
    held = {n: p.dtype for n, p in ours.named_parameters()}
    assert held == {n: p.dtype for n, p in lerobots.named_parameters()}
    cross = _cross_kv(ours)
    assert len(cross) == 2 * (len(ours.model.vlm_with_expert.lm_expert.layers) // 2) > 0
    vlm_and_expert = {n for n in held if n.startswith("model.vlm_with_expert.")}
    assert {n for n in vlm_and_expert if held[n] == torch.float32} == cross
    assert {held[n] for n in vlm_and_expert - cross} == {torch.bfloat16}
    assert {n: standins.smolvla_dtype(n) for n in held} == held


def test_a_smolvla_checkpoint_in_the_released_dtypes_keeps_its_fp32_kv_when_held_in_bf16(tmp_path):
    """The stand-in's dtypes on a tiny SmolVLA, loaded in the bf16 layout: the cross-attention k/v
    stored F32 are held F32, bit for bit, and the rest of the frozen VLM and expert, stored BF16,
    held BF16."""
    standins._save_policy(_meta_smolvla(), tmp_path, [], standins.smolvla_dtype)
    built = build("smolvla", str(tmp_path), NATIVE, FEATURES, NORM_STATS, compute_dtype="bf16")
    held = {n: p for n, p in built.policy.named_parameters() if not p.requires_grad}  # trained: fp32 anyway
    cross = _cross_kv(built.policy)
    with safe_open(str(tmp_path / "model.safetensors"), framework="pt") as f:
        for name in sorted(n for n in held if n.startswith("model.vlm_with_expert.")):
            stored = f.get_tensor(name)
            assert stored.dtype == held[name].dtype == (torch.float32 if name in cross else torch.bfloat16), name
            assert torch.equal(stored, held[name].detach()), name
