"""What each protocol of freeze.yaml means for the model: which vision path, head, control, and
what trains. The language model and the action expert are frozen under every protocol.

native                    the unmodified tower and its own connector; the connector trains (SmolVLA's
                          `connector`, pi0.5's `multi_modal_projector`: the native analogue of the
                          projector, so both backbones train the same kind of module)
native_through_interface  the native tower's tokens through the fixed interface; the head trains
P1 / avgpool_ablation     candidate encoder (frozen) through the fixed interface; the head trains
P2                        as P1, plus a rank-8 LoRA inside the encoder
zero_image / shuffled_image   as P1 with SigLIP-base, the image zeroed / pixel-shuffled
attnpool / perceiver      as P1 with the average pool replaced by that head
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Protocol:
    name: str
    vision: str  # "native" (own tower + connector), "native_tower" (own tower, our head), "encoder"
    pool: str = "avg"
    image_control: str = "none"
    lora: bool = False


PROTOCOLS: dict[str, Protocol] = {
    p.name: p
    for p in [
        Protocol("native", "native"),
        Protocol("native_through_interface", "native_tower"),
        Protocol("P1", "encoder"),
        Protocol("avgpool_ablation", "encoder"),
        Protocol("P2", "encoder", lora=True),
        Protocol("zero_image", "encoder", image_control="zero"),
        Protocol("shuffled_image", "encoder", image_control="shuffle"),
        Protocol("attnpool", "encoder", pool="attn"),
        Protocol("perceiver", "encoder", pool="perceiver"),
    ]
}


def protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise KeyError(f"unknown protocol '{name}'; known: {sorted(PROTOCOLS)}")
    return PROTOCOLS[name]
