"""Which repositories get a stand-in: the real repository ids of the paper profile's remote
inputs, the files of theirs graftbench never reads (`UNREAD`), and the timm weights repositories
of the candidate encoders at the tags freeze.yaml pins.
"""

from __future__ import annotations

from pathlib import Path

SPATIAL = "lerobot/libero_spatial_image"
OBJECT = "lerobot/libero_object_image"
SMOLVLA = "lerobot/smolvla_base"
SMOLVLM = "HuggingFaceTB/SmolVLM2-500M-Video-Instruct"
PI05 = "lerobot/pi05_base"
PALIGEMMA = "google/paligemma-3b-pt-224"  # = lock.PI05_TOKENIZER (lerobot.policies.pi05.processor_pi05)

# files of the real repositories that graftbench never reads, written as placeholders (repo id or
# writer name -> paths); the names follow the real repositories (SmolVLM2's ONNX exports use the
# transformers.js names), the contents do not
UNREAD = {
    SMOLVLM: (
        "README.md",
        "model.safetensors",
        "onnx/vision_encoder.onnx",
        "onnx/vision_encoder_fp16.onnx",
        "onnx/embed_tokens.onnx",
        "onnx/decoder_model_merged.onnx",
        "onnx/decoder_model_merged_q4.onnx",
    ),
    PALIGEMMA: (
        "README.md",
        "model-00001-of-00003.safetensors",
        "model-00002-of-00003.safetensors",
        "model-00003-of-00003.safetensors",
        "model.safetensors.index.json",
    ),
    SPATIAL: ("README.md",),
    OBJECT: ("README.md",),
    "timm": ("README.md", "pytorch_model.bin"),
}
_ROOT = Path(__file__).resolve().parents[3]  # the repository (freeze.yaml pins the encoder tags)


def timm_repos() -> dict[str, str]:
    """{hub repository: timm's `<architecture>.<tag>`} of the study's candidate encoders, at the
    tags freeze.yaml pins (`protocol_constants.encoder_weights`)."""
    import timm
    import yaml

    pinned = yaml.safe_load((_ROOT / "freeze.yaml").read_text())["protocol_constants"]["encoder_weights"]
    return {timm.models.get_pretrained_cfg(tag).hf_hub_id: tag for tag in pinned.values()}


def timm_repo(encoder: str) -> str:
    """The hub repository of a candidate encoder's pinned weights (e.g. siglip_base)."""
    import yaml

    from ..lock import timm_hub_id

    pinned = yaml.safe_load((_ROOT / "freeze.yaml").read_text())["protocol_constants"]["encoder_weights"]
    return timm_hub_id(encoder, pinned[encoder])
