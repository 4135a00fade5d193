"""Every patch a tiny, offline PI05Policy needs -- in one place, applied only by the tiny variant.

lerobot 0.6.1 hard-codes the pi0.5 architecture: the gemma variants (`get_gemma_config` knows
only gemma_300m / gemma_2b), a 257,152-token vocabulary and the SigLIP-so400m vision config
(projection_dim 2048) inside `PaliGemmaWithExpertModel.__init__`, the hub tokenizer
`google/paligemma-3b-pt-224` in its processor, and a config validation that rejects any other
variant name. `tiny_pi05()` patches exactly those, for the duration of a `with` block:

1. `modeling_pi05.get_gemma_config`: two extra variants, `tiny_vlm` and `tiny_expert`. Both keep
   8 heads (`compute_layer_complete` hard-codes 8 * head_dim) and share heads, kv heads, head dim
   and depth, as the joint attention of VLM and expert requires.
2. `modeling_pi05.PaliGemmaForConditionalGenerationWithPiGemma` / `PiGemmaForCausalLM`:
   subclasses that shrink the vocabulary and the vision tower just before allocation. The tiny
   tower uses patch 28 at 224 px: 8x8 = 64 tokens per camera (the real one: 16x16 = 256), since
   pi0.5's eager joint attention over 2 x 256 image tokens dominated a CPU step (1.0 s vs 0.18 s).
3. `processor_pi05.TokenizerProcessorStep`: bound to a locally trained tokenizer object.
4. `PI05Config.__post_init__`: validates tiny variant names as their stock counterparts.

Nothing is patched outside the block, so the paper profile's real pi0.5 in the same process is
untouched. `check_patch_targets()` fails loudly if a lerobot upgrade moves any of these targets
(tests/backbones/test_pi05_patches.py runs it against the pinned version).
"""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path

from ..generated import generated_dir

VOCAB = 512
TINY_GEMMA = {
    "tiny_vlm": {"width": 64, "depth": 2, "mlp_dim": 128, "num_heads": 8, "num_kv_heads": 1, "head_dim": 16},
    "tiny_expert": {"width": 32, "depth": 2, "mlp_dim": 64, "num_heads": 8, "num_kv_heads": 1, "head_dim": 16},
}
TINY_VISION = {
    "hidden_size": 64,
    "intermediate_size": 128,
    "num_hidden_layers": 2,
    "num_attention_heads": 4,
    "patch_size": 28,
}
STOCK_FOR = {"tiny_vlm": "gemma_2b", "tiny_expert": "gemma_300m"}
PIN = "0.6.1"


def check_patch_targets() -> None:
    """Raise if the pinned lerobot no longer has what the patches replace."""
    import importlib.metadata

    import lerobot.policies.pi05.modeling_pi05 as mp
    import lerobot.policies.pi05.processor_pi05 as pp
    from lerobot.policies.pi05 import PI05Config

    version = importlib.metadata.version("lerobot")
    missing = [
        name
        for obj, name in [
            (mp, "get_gemma_config"),
            (mp, "GemmaConfig"),
            (mp, "PaliGemmaForConditionalGenerationWithPiGemma"),
            (mp, "PiGemmaForCausalLM"),
            (mp, "PaliGemmaWithExpertModel"),
            (pp, "TokenizerProcessorStep"),
            (PI05Config, "__post_init__"),
        ]
        if getattr(obj, name, None) is None
    ]
    if missing:
        raise RuntimeError(
            f"lerobot {version}: pi0.5 tiny patches target {missing}, which no longer exist "
            f"(written against lerobot {PIN}); update backbones/pi05/tiny_patches.py"
        )
    try:
        mp.get_gemma_config("tiny_vlm")
    except ValueError:
        pass
    else:
        raise RuntimeError(f"lerobot {version} already knows 'tiny_vlm': the patches may be obsolete")


def tokenizer_dir() -> Path:
    """A small BPE tokenizer standing in for the hub's paligemma tokenizer (generated once)."""
    corpus = [
        f"Task: pick up the block and place it in the tray, State: {' '.join(map(str, range(j, j + 8)))};\nAction: "
        for j in range(256)
    ]
    return generated_dir("pi05-tokenizer", [VOCAB, corpus], "tokenizer.json", lambda out: _write_tokenizer(out, corpus))


def _write_tokenizer(out: Path, corpus: list[str]) -> None:
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, processors, trainers
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer, tok.decoder = pre_tokenizers.ByteLevel(add_prefix_space=False), decoders.ByteLevel()
    tok.train_from_iterator(
        corpus,
        trainers.BpeTrainer(
            vocab_size=VOCAB,
            show_progress=False,
            special_tokens=["<pad>", "<eos>", "<bos>", "<unk>"],
            initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        ),
    )
    tok.post_processor = processors.TemplateProcessing(single="<bos> $A", special_tokens=[("<bos>", 2)])
    PreTrainedTokenizerFast(
        tokenizer_object=tok, bos_token="<bos>", eos_token="<eos>", pad_token="<pad>", unk_token="<unk>"
    ).save_pretrained(out)


@contextlib.contextmanager
def tiny_pi05():
    import lerobot.policies.pi05.modeling_pi05 as mp
    import lerobot.policies.pi05.processor_pi05 as pp
    from lerobot.policies.pi05 import PI05Config
    from lerobot.processor import TokenizerProcessorStep
    from transformers import AutoTokenizer

    check_patch_targets()

    stock_get = mp.get_gemma_config
    stock_vlm, stock_expert = mp.PaliGemmaForConditionalGenerationWithPiGemma, mp.PiGemmaForCausalLM
    stock_tok_step = pp.TokenizerProcessorStep
    stock_post_init = PI05Config.__post_init__

    class TinyPaliGemma(stock_vlm):
        def __init__(self, config):  # the fully built PaliGemmaConfig, right before allocation
            config.vocab_size = config.text_config.vocab_size = VOCAB
            config.image_token_index = VOCAB - 1  # unused by pi0.5 (no input_ids path); must be < vocab
            for k, v in TINY_VISION.items():
                setattr(config.vision_config, k, v)
            config.projection_dim = config.vision_config.projection_dim = config.text_config.hidden_size
            config.text_config.num_image_tokens = (
                config.vision_config.image_size // config.vision_config.patch_size
            ) ** 2
            super().__init__(config)

    class TinyExpert(stock_expert):
        def __init__(self, config):
            config.vocab_size = VOCAB
            super().__init__(config)

    def post_init(self):
        variants = (self.paligemma_variant, self.action_expert_variant)
        self.paligemma_variant = STOCK_FOR.get(variants[0], variants[0])
        self.action_expert_variant = STOCK_FOR.get(variants[1], variants[1])
        try:
            stock_post_init(self)
        finally:
            self.paligemma_variant, self.action_expert_variant = variants

    tokenizer = AutoTokenizer.from_pretrained(tokenizer_dir())
    mp.get_gemma_config = lambda v: mp.GemmaConfig(**TINY_GEMMA[v]) if v in TINY_GEMMA else stock_get(v)
    mp.PaliGemmaForConditionalGenerationWithPiGemma, mp.PiGemmaForCausalLM = TinyPaliGemma, TinyExpert
    pp.TokenizerProcessorStep = functools.partial(TokenizerProcessorStep, tokenizer=tokenizer)
    PI05Config.__post_init__ = post_init
    try:
        yield
    finally:
        mp.get_gemma_config = stock_get
        mp.PaliGemmaForConditionalGenerationWithPiGemma, mp.PiGemmaForCausalLM = stock_vlm, stock_expert
        pp.TokenizerProcessorStep = stock_tok_step
        PI05Config.__post_init__ = stock_post_init


def is_tiny(variant: str) -> bool:
    return variant in TINY_GEMMA
