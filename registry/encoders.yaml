# The encoder registry: one entry per encoder a profile may name (schema:
# src/graftbench/registry_schema.py, EncoderEntry). A stage's `uses:` in pipeline.yaml names the
# sections it reads, and only those enter its cache key: a node that builds `siglip_base` holds
# `encoders.siglip_base.model`, the stats stage every entry's `facts` and `display`. Adding an entry
# therefore re-keys only its own cells and the stages that read every entry.
#
# model.timm is the architecture; which weights it loads is the profile's
# `encoders.<name>.pretrained_tag` (timm's full `<architecture>.<tag>`), pinned for the study's four
# candidates in freeze.yaml (docs/grafting.md, "Which weights").
#
# Taps, chosen so that the projector (LayerNorm + Linear C -> backbone width) lands in the study's
# 0.37M-1.58M range:
#   siglip_base   final normed tokens, no prefix token           C=768, 14x14 (dynamic_img_size)
#   dinov2_small  final normed tokens minus the class token      C=384, 16x16 (dynamic_img_size keeps
#                 the 518-px position table, so the loaded count is the paper's 22.06M)
#   fastvit_sa12  last stage, before the 512->1024 final_conv    C=512, 7x7 (final_conv stays loaded,
#                 frozen and unused, so the loaded count is the paper's 10.56M)
#   repvit_m1     final features                                 C=384, 7x7
# Loaded parameter counts (classifier heads removed): 92.88M, 22.06M, 10.56M, 4.71M.
# facts: ImageNet protocols differ per encoder (the confound table says which).

siglip_base:
  model: {timm: vit_base_patch16_siglip_224, tap: tokens, create_kwargs: {dynamic_img_size: true}, lora: vit_attention}
  facts: {imagenet_top1: 76.04, imagenet_protocol: zero-shot, pretrain: image-text contrastive (sigmoid)}
  display: {name: SigLIP-B/16, colour: "#1f77b4"}

dinov2_small:
  model: {timm: vit_small_patch14_dinov2, tap: tokens, create_kwargs: {dynamic_img_size: true}, lora: vit_attention}
  facts: {imagenet_top1: 81.10, imagenet_protocol: linear probe, pretrain: self-supervised (DINOv2)}
  display: {name: DINOv2-S, colour: "#ff7f0e"}

fastvit_sa12:
  model: {timm: fastvit_sa12, tap: last_stage, lora: pointwise}
  facts: {imagenet_top1: 80.85, imagenet_protocol: end-to-end, pretrain: supervised ImageNet-1k}
  display: {name: FastViT-SA12, colour: "#2ca02c"}

repvit_m1:
  model: {timm: repvit_m1, tap: features, lora: pointwise}
  facts: {imagenet_top1: 78.54, imagenet_protocol: end-to-end, pretrain: supervised ImageNet-1k}
  display: {name: RepViT-M1, colour: "#d62728"}

# The backbone's own tower (protocols native / native_through_interface): named and coloured like
# a candidate, built by the backbone (no timm architecture, no weights of its own).
native:
  model: {tap: native}
  display: {name: native, colour: "#7f7f7f"}

# The calibration ladder (docs/calibration.md): planted-information rungs (graftbench.graft.rungs),
# fixed encoders that read the one quantity a synthetic suite's action depends on and degrade it by
# a planted amount, so the order of their scores is known by construction. `code`: the module that
# builds them (its closure joins only the rung cells' keys). `noise`: for centroid,
# the standard deviation of positional noise in normalised image coordinates (the image spans
# [-1, 1]); for colour_class, the label-flip rate. The levels come from a measured pilot
# (docs/calibration.md). Outside freeze.yaml's pool: every cell that uses them is exploratory.
calib_pos0:
  code: graftbench.graft.rungs
  model: {extractor: centroid, noise: 0.0}
  display: {name: "calib: position, exact", colour: "#08306b"}
  exploratory: &calibration "calibration ladder (docs/calibration.md): planted information, not a candidate of the study"

calib_pos1:
  code: graftbench.graft.rungs
  model: {extractor: centroid, noise: 0.15}
  display: {name: "calib: position, noise 0.15", colour: "#2171b5"}
  exploratory: *calibration

calib_pos2:
  code: graftbench.graft.rungs
  model: {extractor: centroid, noise: 0.2}
  display: {name: "calib: position, noise 0.2", colour: "#6baed6"}
  exploratory: *calibration

calib_cls0:
  code: graftbench.graft.rungs
  model: {extractor: colour_class, noise: 0.0}
  display: {name: "calib: class, exact", colour: "#00441b"}
  exploratory: *calibration

calib_cls1:
  code: graftbench.graft.rungs
  model: {extractor: colour_class, noise: 0.2}
  display: {name: "calib: class, 20% flipped", colour: "#238b45"}
  exploratory: *calibration

calib_cls2:
  code: graftbench.graft.rungs
  model: {extractor: colour_class, noise: 0.4}
  display: {name: "calib: class, 40% flipped", colour: "#74c476"}
  exploratory: *calibration

calib_blind:
  code: graftbench.graft.rungs
  model: {extractor: blind}
  display: {name: "calib: blind", colour: "#bdbdbd"}
  exploratory: *calibration


