"""SmolVLA variants: the released checkpoint, and locally generated VLM folders with random weights.

`lerobot/smolvla_base` is used as released (paper profile). Offline, `SmolVLAConfig` takes a local
folder as `vlm_model_name` with `load_vlm_weights=False`; this module writes such folders with
transformers/tokenizers (config.json, a small trained BPE tokenizer, processor_config.json):

  tiny      vision 32 wide x 2 layers at 256 px (patch 16, scale factor 2 -> 64 image tokens),
            text 64 wide x 4 layers: seconds to build, for the smoke profile
  real500m  the shapes of SmolVLM2-500M-Video-Instruct: vision 768 x 12 layers at 512 px,
            patch 16, scale factor 4 (64 tokens); text 960 wide, 15 heads, 5 kv heads, 32 layers
            of which SmolVLA keeps 16: the paper model's architecture with random weights

The tokenizer must expose `<fake_token_around_image>`, `<global-img>` and `<image>` as
`fake_image_token` / `global_image_token` / `image_token` (SmolVLA reads those attributes), and
SmolVLMProcessor needs `num2words`. Folders are generated once per content digest under
$GRAFTBENCH_CACHE (default ~/.cache/graftbench), atomically, so a saved checkpoint that names
one can be reloaded by another process.
"""

from __future__ import annotations

from pathlib import Path

from ..generated import generated_dir

SPECIAL = [
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<end_of_utterance>",
    "<fake_token_around_image>",
    "<global-img>",
    "<image>",
    "<video>",
]
CORPUS = [
    "pick up the red block and place it in the tray",
    "pick up the block and place it in the tray",
    "open the drawer",
    "put the bowl on the plate",
] * 20

VARIANTS = {
    "tiny": {
        "image_size": 256,
        "patch_size": 16,
        "scale_factor": 2,
        "vision": {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2, "num_attention_heads": 2},
        "text": {
            "hidden_size": 64,
            "intermediate_size": 128,
            "num_hidden_layers": 4,
            "num_attention_heads": 4,
            "num_key_value_heads": 2,
            "head_dim": 16,
        },
        "vocab_size": None,  # the tokenizer's
    },
    "real500m": {
        "image_size": 512,
        "patch_size": 16,
        "scale_factor": 4,
        "vision": {"hidden_size": 768, "intermediate_size": 3072, "num_hidden_layers": 12, "num_attention_heads": 12},
        "text": {
            "hidden_size": 960,
            "intermediate_size": 2560,
            "num_hidden_layers": 32,
            "num_attention_heads": 15,
            "num_key_value_heads": 5,
            "head_dim": 64,
        },
        "vocab_size": 49280,
    },
}
RELEASED = "lerobot/smolvla_base"


def vlm_dir(variant: str) -> Path:
    """The generated VLM folder of a local variant (created on first use)."""
    import transformers

    spec = VARIANTS[variant]
    return generated_dir(
        f"smolvlm-{variant}",
        [spec, SPECIAL, CORPUS, transformers.__version__],
        "config.json",
        lambda out: _write_vlm_dir(out, spec),
    )


def _write_vlm_dir(out: Path, spec: dict) -> None:
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import (
        PreTrainedTokenizerFast,
        SmolVLMConfig,
        SmolVLMImageProcessor,
        SmolVLMProcessor,
        SmolVLMVideoProcessor,
    )

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.train_from_iterator(
        CORPUS,
        trainers.BpeTrainer(
            vocab_size=400,
            special_tokens=SPECIAL,
            show_progress=False,
            initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        ),
    )
    hf_tok = PreTrainedTokenizerFast(
        tokenizer_object=tok,
        bos_token="<|im_start|>",
        eos_token="<end_of_utterance>",
        pad_token="<|im_end|>",
        unk_token="<|endoftext|>",
        model_max_length=8192,
        extra_special_tokens={
            "fake_image_token": "<fake_token_around_image>",
            "global_image_token": "<global-img>",
            "image_token": "<image>",
            "end_of_utterance_token": "<end_of_utterance>",
        },
    )
    img, patch, sf = spec["image_size"], spec["patch_size"], spec["scale_factor"]
    text = dict(spec["text"], vocab_size=spec["vocab_size"] or len(hf_tok))
    SmolVLMConfig(
        vision_config=dict(model_type="smolvlm_vision", image_size=img, patch_size=patch, **spec["vision"]),
        text_config=dict(
            model_type="llama",
            rms_norm_eps=1e-5,
            rope_theta=100000.0,
            max_position_embeddings=8192,
            pad_token_id=hf_tok.pad_token_id,
            tie_word_embeddings=False,
            **text,
        ),
        scale_factor=sf,
        image_token_id=hf_tok.convert_tokens_to_ids("<image>"),
        pad_token_id=hf_tok.pad_token_id,
    ).save_pretrained(out)
    SmolVLMProcessor(
        image_processor=SmolVLMImageProcessor(size={"longest_edge": img}, max_image_size={"longest_edge": img}),
        tokenizer=hf_tok,
        video_processor=SmolVLMVideoProcessor(),
        image_seq_len=(img // patch) ** 2 // sf**2,
        chat_template="{% for m in messages %}{{ m['content'] }}{% endfor %}",
    ).save_pretrained(out)


def native_resolution(variant: str) -> int:
    return VARIANTS[variant]["image_size"] if variant in VARIANTS else 512
