# The pre-registration. Fixed before the pi0.5 matrix was run; its digest is stamped into every
# artifact, and a matrix cell outside it is refused unless `graftbench run --exploratory`
# (which labels that cell, and everything computed from it, as exploratory).
study: frozen-backbone grafting of vision encoders into released VLA policies
frozen_at: before the pi0.5 matrix; seed 44 added afterwards (see seeds.robustness)

backbones: [smolvla, pi05]
suites: [spatial, object]
encoders: [siglip_base, dinov2_small, fastvit_sa12, repvit_m1]

seeds:
  primary: [42, 43]
  robustness:
    seeds: [44]
    encoders: [siglip_base, dinov2_small]
    protocols: [P1]
    added_after_freeze: true

metric:
  primary: val_mse
  auxiliary: val_l1
  direction: lower_is_better
  units: raw action units, after the policy's post-processor

# Per protocol: the axis values it was registered for ("pool" = every encoder above).
protocols:
  P1: {encoders: pool}                                   # frozen encoder, pool + LayerNorm + Linear trained
  native: {encoders: [native]}                           # unmodified tower and connector, same recipe
  native_through_interface: {encoders: [native], seeds: [42]}
  zero_image: {encoders: [siglip_base], seeds: [42]}
  shuffled_image: {encoders: [siglip_base], seeds: [42]}
  P2: {encoders: [siglip_base, fastvit_sa12], suites: [spatial], seeds: [42]}     # rank-8 LoRA in the encoder
  attnpool: {encoders: [siglip_base, dinov2_small], backbones: [smolvla], suites: [spatial], seeds: [42]}
  perceiver: {encoders: [siglip_base, dinov2_small], backbones: [smolvla], suites: [spatial], seeds: [42]}
  avgpool_ablation: {encoders: [siglip_base, dinov2_small], backbones: [smolvla], suites: [spatial], seeds: [42]}

protocol_constants:
  steps: 2000
  optimizer: {name: adamw, lr: 1.0e-4, weight_decay: 1.0e-4, betas: [0.9, 0.999], schedule: none}
  effective_batch: 8
  batch:
    smolvla: {micro: 8, accumulation: 1}
    pi05: {micro: 2, accumulation: 4}
  pool_grid: {smolvla: 8, pi05: 16}
  chunk: 50
  fps: 10
  image_size: 224
  encoder_input: 224       # the candidate encoder sees the unified 224x224 image
  val_fraction: 0.2
  lora_rank: 8

# Which profile value each constant fixes. A profile may deviate only by declaring the constant
# under `freeze_overrides` with a reason; deviations are stamped into every artifact.
bindings:
  steps: train.steps
  optimizer: train.optimizer
  batch.smolvla: backbones.smolvla.batch
  batch.pi05: backbones.pi05.batch
  pool_grid.smolvla: backbones.smolvla.pool_grid
  pool_grid.pi05: backbones.pi05.pool_grid
  chunk: split.chunk
  fps: data.features.fps
  image_size: frames.size
  encoder_input: train.encoder_input
  val_fraction: split.val_fraction
  lora_rank: train.lora_rank
