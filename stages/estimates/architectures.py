"""The models' arithmetic for the estimates: forward GFLOP of each encoder and backbone variant
from its widths, depths and token counts (the released configurations, and the tiny variants')."""

from __future__ import annotations

import functools
from dataclasses import dataclass


@dataclass(frozen=True)
class ViT:
    width: int
    depth: int
    mlp: int
    patch: int
    extra_tokens: int = 0  # class token, registers

    def tokens(self, side: int) -> int:
        return (side // self.patch) ** 2 + self.extra_tokens

    def gflop(self, side: int) -> float:
        """One image's forward: patch embedding, then per layer QKV/out projections, the MLP and
        the attention's two products."""
        n, d = self.tokens(side), self.width
        embed = 2 * n * 3 * self.patch**2 * d
        layer = 2 * n * (4 * d * d + 2 * d * self.mlp) + 4 * n * n * d
        return (embed + self.depth * layer) / 1e9

    def params(self) -> float:
        """Parameters of the patch embedding and the layers (norms, biases and a head left out)."""
        d = self.width
        return 3 * self.patch**2 * d + self.depth * (4 * d * d + 2 * d * self.mlp)


@dataclass(frozen=True)
class ConvNet:
    gflop_224: float  # one image's forward at 224 px (timm's GMACs x 2)
    params_m: float  # millions of parameters, as timm builds it without its classifier

    def gflop(self, side: int) -> float:
        return self.gflop_224 * (side / 224) ** 2

    def params(self) -> float:
        return self.params_m * 1e6


@dataclass(frozen=True)
class Decoder:
    """A (Gemma / SmolLM) decoder stack: grouped-query attention, gated MLP."""

    width: int
    depth: int
    mlp: int
    kv_width: int  # num_kv_heads x head_dim
    q_width: int  # num_heads x head_dim

    def gflop(self, tokens: int, attended: int | None = None) -> float:
        """`tokens` through every layer, each attending to `attended` positions (itself by default)."""
        d, ctx = self.width, attended or tokens
        proj = 2 * tokens * d * (2 * self.q_width + 2 * self.kv_width)
        mlp = 2 * tokens * 3 * d * self.mlp
        attn = 4 * tokens * ctx * self.q_width
        return self.depth * (proj + mlp + attn) / 1e9

    def params(self) -> float:
        d = self.width
        return self.depth * (d * (2 * self.q_width + 2 * self.kv_width) + 3 * d * self.mlp)


# the study's candidate encoders (timm architectures: widths and depths as timm builds them)
ENCODERS = {
    "siglip_base": ViT(768, 12, 3072, 16),
    "dinov2_small": ViT(384, 12, 1536, 14, extra_tokens=1),
    "fastvit_sa12": ConvNet(2 * 1.9 * (224 / 256) ** 2, 10.6),  # timm: 1.9 GMACs at 256 px
    "repvit_m1": ConvNet(2 * 0.8, 4.7),  # timm: 0.8 GMACs at 224 px
}


@dataclass(frozen=True)
class Policy:
    """What one backbone variant computes per sample: its own vision tower (native protocols), the
    language model over the prefix, the action expert over the chunk."""

    tower: ViT
    tower_side: int
    native_tokens: int  # image tokens per camera from the native connector
    lm: Decoder
    expert: Decoder
    text_tokens: int  # language (and, for pi0.5, state) tokens of the prefix
    vocab_params: float
    real: bool  # released widths: arithmetic dominates; else interpreter work does

    def depth_cut(self, layers: int | None) -> Policy:
        if layers is None:
            return self
        import dataclasses

        cut = min(layers, self.lm.depth)
        return dataclasses.replace(
            self, lm=dataclasses.replace(self.lm, depth=cut), expert=dataclasses.replace(self.expert, depth=cut)
        )

    def params(self) -> float:
        t = self.tower
        tower = t.depth * (4 * t.width**2 + 2 * t.width * t.mlp)
        return tower + self.lm.params() + self.expert.params() + self.vocab_params


def _smolvla(spec: dict, vlm_layers: int | None, real: bool) -> Policy:
    """A SmolVLA variant from its VLM's configuration (backbones/smolvla/configuration.py)."""
    v, t = spec["vision"], spec["text"]
    depth = vlm_layers or t["num_hidden_layers"]
    lm = Decoder(
        t["hidden_size"],
        depth,
        t["intermediate_size"],
        t["num_key_value_heads"] * t["head_dim"],
        t["num_attention_heads"] * t["head_dim"],
    )
    ew = int(t["hidden_size"] * 0.75)  # lerobot SmolVLAConfig.expert_width_multiplier
    expert = Decoder(ew, depth, _gated(ew), lm.kv_width, lm.q_width)
    side, patch = spec["image_size"], spec["patch_size"]
    tokens = (side // patch) ** 2 // spec["scale_factor"] ** 2
    vocab = (spec["vocab_size"] or 49280) * t["hidden_size"]
    return Policy(
        ViT(v["hidden_size"], v["num_hidden_layers"], v["intermediate_size"], patch),
        side,
        tokens,
        lm,
        expert,
        48,  # SmolVLAConfig.tokenizer_max_length
        vocab,
        real,
    )


def _gemma(g: dict) -> Decoder:
    return Decoder(
        g["width"], g["depth"], g["mlp_dim"], g["num_kv_heads"] * g["head_dim"], g["num_heads"] * g["head_dim"]
    )


def _policies() -> dict:
    from graftbench.backbones.pi05.tiny_patches import TINY_GEMMA, TINY_VISION, VOCAB
    from graftbench.backbones.smolvla.configuration import VARIANTS

    tiny_tower = ViT(
        TINY_VISION["hidden_size"],
        TINY_VISION["num_hidden_layers"],
        TINY_VISION["intermediate_size"],
        TINY_VISION["patch_size"],
    )
    return {
        # SmolVLA: SmolVLM2's SigLIP-B/16 tower and 16 of its 32 text layers (SmolVLAConfig.num_vlm_layers)
        ("smolvla", "tiny"): _smolvla(VARIANTS["tiny"], None, False),
        ("smolvla", "lerobot/smolvla_base"): _smolvla(VARIANTS["real500m"], 16, True),
        # pi0.5: PaliGemma's SigLIP-so400m/14 at 224 px, Gemma-2B and the Gemma-300M expert, 18 layers
        ("pi05", "tiny"): Policy(
            tiny_tower,
            224,
            (224 // 28) ** 2,
            _gemma(TINY_GEMMA["tiny_vlm"]),
            _gemma(TINY_GEMMA["tiny_expert"]),
            200,
            VOCAB * 64,
            False,
        ),
        ("pi05", "lerobot/pi05_base"): Policy(
            ViT(1152, 27, 4304, 14),
            224,
            256,
            Decoder(2048, 18, 16384, 256, 2048),
            Decoder(1024, 18, 4096, 256, 2048),
            200,  # PI05Config.tokenizer_max_length: the prompt is padded to it
            257152 * 2048,
            True,
        ),
    }


def _gated(width: int) -> int:
    """lerobot's expert MLP width for a hidden width (SmolVLA get_intermediate_size, multiple of 256)."""
    hidden = int(2 * (4 * width) / 3)
    return 256 * ((hidden + 255) // 256)


@functools.cache
def _policy_table() -> dict:
    return _policies()


def policy(backbone: str, cfg) -> Policy:
    b = cfg.backbones[backbone]
    key = (backbone, b.variant)
    table = _policy_table()
    if key not in table:  # a released checkpoint under another id, or a local folder: its backbone's released widths
        key = next((k for k in table if k[0] == backbone and k[1] != "tiny"), key)
    return table[key].depth_cut(b.layers)
