# The calibration ladder (docs/calibration.md): the smoke profile's generators at 192 episodes a
# suite (38 validation episodes: 13 were too few for the bootstrap), tiny bases trained on them, and
# planted-information rungs (graftbench.graft.rungs): fixed encoders that read the quantity each
# synthetic suite's action depends on -- the red target's position on spatial, the square's colour
# class on object -- degraded by a planted amount, then a blind one. The order of their scores is
# strict by construction. The stats stage checks the recovered order against the planted one
# (stats.calibration), and `graftbench verify --profile calibration` fails where it is not
# recovered. It tests the ranking machinery, not any encoder: random-weight tiny backbones,
# synthetic suites.
name: calibration
description: planted-information ladder (position and colour-class rungs with planted noise) on 192-episode synthetic suites
exploratory: the calib_* encoders are a calibration ladder outside freeze.yaml's encoder pool

data:
  source: null
  features:
    cameras: [observation.images.image, observation.images.wrist_image]
    state_dim: 8
    action_dim: 7
    fps: 10
  suites:
    spatial:
      kind: synthetic
      generator: synthetic_spatial
      episodes: 192
      length: [52, 58]
      image_size: 128
      seed: 0
      manifest: data_hashes/v2_spatial.json   # v2: the calibration's second suite size (192 episodes)
    object:
      kind: synthetic
      generator: synthetic_object
      episodes: 192
      length: [52, 58]
      image_size: 128
      seed: 1
      manifest: data_hashes/v2_object.json

split:
  val_fraction: 0.2
  seed: 0
  chunk: 50
  window_rule: full_chunk

frames:
  size: 224

train:
  steps: 100
  steps_by_protocol: {}
  optimizer: {name: adamw, lr: 1.0e-3, weight_decay: 1.0e-4, betas: [0.9, 0.999], schedule: none}
  lora_rank: 8
  checkpoint_every: 10
  precision: {cuda: bf16, cpu: fp32}
  normalisation: unified   # or: official (each encoder's own mean/std)
  encoder_input: 112       # deviation (below): candidate encoders see 112x112
  threads: 1

backbones:
  # pretrain: the tiny random-weight variants, trained natively on each suite (the stage `backbone`),
  # as the released policies were before the study froze them; here, not shipped: the calibration's
  # suites are three times the smoke study's (docs/calibration.md)
  smolvla:
    variant: tiny
    batch: {micro: 8, accumulation: 1}
    pool_grid: 8
    cuda_dtype: bf16         # frozen (freeze.yaml); on CPU: train.precision.cpu
    pretrain: {steps: 1000, lr: 5.0e-4, batch: 8, seed: 0}
  pi05:
    variant: tiny
    batch: {micro: 2, accumulation: 4}
    pool_grid: 8             # deviation (below): 2 x 64 image tokens, as the tiny tower makes natively
    cuda_dtype: bf16         # frozen (freeze.yaml); on CPU: train.precision.cpu
    pretrain: {steps: 1000, lr: 5.0e-4, batch: 8, seed: 0}

encoders:   # rungs: no weights (graftbench.graft.rungs)
  calib_pos0: {pretrained: false}
  calib_pos1: {pretrained: false}
  calib_pos2: {pretrained: false}
  calib_cls0: {pretrained: false}
  calib_cls1: {pretrained: false}
  calib_cls2: {pretrained: false}
  calib_blind: {pretrained: false}

features:
  batch_size: 16
  threads: 1

evaluate:
  sampling_seed: 1234
  control_seed: 0
  batch_size: 8

latency: {size: 224, iterations: 20, warmup: 2, threads: 1}   # a CPU median of random-weight encoders: 20 suffice here

stats:
  bootstrap: {resamples: 1000, seed: 0}
  calibration:
    # the planted order per suite, best first (one rung per tier: strict); registry/encoders.yaml
    # holds each rung's noise
    planted:
      spatial: [[calib_pos0], [calib_pos1], [calib_pos2], [calib_blind]]   # where the red block is
      object: [[calib_cls0], [calib_cls1], [calib_cls2], [calib_blind]]    # which colour the block is

matrix:
  bases:
    - {backbone: [smolvla, pi05], suite: [spatial, object]}
  features:
    - {encoder: [calib_pos0, calib_pos1, calib_pos2, calib_blind], suite: spatial}
    - {encoder: [calib_cls0, calib_cls1, calib_cls2, calib_blind], suite: object}
  runs:
    - {protocol: P1, suite: spatial, encoder: [calib_pos0, calib_pos1, calib_pos2, calib_blind], seed: [42, 43, 44]}
    - {protocol: P1, suite: object, encoder: [calib_cls0, calib_cls1, calib_cls2, calib_blind], seed: [42, 43, 44]}

executor:
  # two cells side by side, one thread each: on 2 cores about twice the throughput of one worker
  local: {workers: 2}

freeze_overrides:
  steps: CPU smoke run; the frozen 2,000 steps take ~9 GPU-minutes per SmolVLA run
  optimizer: CPU smoke run; with 100 steps instead of 2,000, a 10x learning rate (1e-3) lets the projector learn (see README, smoke signal)
  pool_grid.pi05: CPU smoke run; pi0.5's eager joint attention over 2 x 256 image tokens made a tiny-pi0.5 step 1.0 s on one core, 2 x 64 tokens (8x8, the tiny tower's own count at patch 28) 0.18 s
  encoder_input: CPU smoke run; 112 px is 4x cheaper per encoder pass (SigLIP-B 1.0 s vs 4.4 s per 16 images, one thread) and the synthetic scenes are 128 px
