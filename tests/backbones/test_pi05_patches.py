"""The tiny-pi0.5 patches: they hit the pinned lerobot, and they leave nothing behind."""

from __future__ import annotations

import importlib.metadata

import pytest

from graftbench.backbones.pi05 import tiny_patches


def test_patch_targets_exist_in_the_pinned_lerobot():
    assert (
        importlib.metadata.version("lerobot") == tiny_patches.PIN
    ), "lerobot changed: re-check backbones/pi05/tiny_patches.py, then update PIN"
    tiny_patches.check_patch_targets()


def test_patches_are_scoped_to_the_block():
    import lerobot.policies.pi05.modeling_pi05 as mp
    import lerobot.policies.pi05.processor_pi05 as pp
    from lerobot.policies.pi05 import PI05Config

    stock = (
        mp.get_gemma_config,
        mp.PaliGemmaForConditionalGenerationWithPiGemma,
        mp.PiGemmaForCausalLM,
        pp.TokenizerProcessorStep,
        PI05Config.__post_init__,
    )
    with tiny_patches.tiny_pi05():
        assert mp.get_gemma_config("tiny_vlm").width == 64
        cfg = PI05Config(paligemma_variant="tiny_vlm", action_expert_variant="tiny_expert")
        assert cfg.paligemma_variant == "tiny_vlm"
    assert (
        mp.get_gemma_config,
        mp.PaliGemmaForConditionalGenerationWithPiGemma,
        mp.PiGemmaForCausalLM,
        pp.TokenizerProcessorStep,
        PI05Config.__post_init__,
    ) == stock
    with pytest.raises(ValueError):
        mp.get_gemma_config("tiny_vlm")
    with pytest.raises(ValueError, match="Invalid paligemma_variant"):
        PI05Config(paligemma_variant="tiny_vlm")


def test_tiny_variants_share_what_joint_attention_needs():
    vlm, expert = tiny_patches.TINY_GEMMA["tiny_vlm"], tiny_patches.TINY_GEMMA["tiny_expert"]
    for key in ("num_heads", "num_kv_heads", "head_dim", "depth"):
        assert vlm[key] == expert[key]
    assert vlm["num_heads"] == 8


def test_tokenizer_is_local_and_fits_the_vocabulary():
    from transformers import AutoTokenizer

    tok = AutoTokenizer.from_pretrained(tiny_patches.tokenizer_dir())
    assert len(tok) <= tiny_patches.VOCAB
    assert tok("Task: pick up the block").input_ids[0] == tok.convert_tokens_to_ids("<bos>")
