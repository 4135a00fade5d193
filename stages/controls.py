"""controls: the sanity-control gaps of each (backbone, suite), from the evaluate rows only.

  vision-gap   (zero-image - SigLIP P1) / SigLIP P1                   seed 42
  shuffle-gap  (shuffled-image - SigLIP P1) / SigLIP P1               seed 42
  wrapper-gap  (native-through-interface - native) / native           seed 42
A gap is null when one of its cells has not been run (e.g. under --only).
"""
from __future__ import annotations

import json

from graftbench.engine.context import StageContext


def gaps(rows: list[dict], seed: int = 42) -> dict:
    def mse(backbone, suite, protocol, encoder):
        for r in rows:
            if (r["backbone"], r["suite"], r["protocol"], r["encoder"], r["seed"]) == (backbone, suite, protocol, encoder, seed):
                return r["val_mse"]
        return None

    def rel(a, b):
        return None if a is None or b is None else (a - b) / b

    out = {}
    for backbone, suite in sorted({(r["backbone"], r["suite"]) for r in rows}):
        cells = {"zero_image": mse(backbone, suite, "zero_image", "siglip_base"),
                 "shuffled_image": mse(backbone, suite, "shuffled_image", "siglip_base"),
                 "siglip_base": mse(backbone, suite, "P1", "siglip_base"),
                 "native_through_interface": mse(backbone, suite, "native_through_interface", "native"),
                 "native": mse(backbone, suite, "native", "native")}
        out[f"{backbone}/{suite}"] = {**cells,
                                      "vision_gap": rel(cells["zero_image"], cells["siglip_base"]),
                                      "shuffle_gap": rel(cells["shuffled_image"], cells["siglip_base"]),
                                      "wrapper_gap": rel(cells["native_through_interface"], cells["native"])}
    return out


def run(ctx: StageContext) -> None:
    rows = [json.loads((d / "run.json").read_text()) for d in ctx.inputs["evaluate"].values()]
    result = {"seed": 42, "profile": ctx.profile, "gaps": gaps(rows)}
    if ctx.profile == "smoke":
        result["note"] = ("smoke profile: random-weight backbones and encoders on synthetic suites; these gaps test "
                          "the machinery and say nothing about the encoders")
    (ctx.out / "controls.json").write_text(json.dumps(result, indent=1, sort_keys=True))
