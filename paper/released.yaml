# Every number the study's paper prints, transcribed with its printed precision (values), and
# every derived number it quotes, with its inputs and how it follows from them (claims).
# `graftbench verify` recomputes each claim from the values; the tolerance comes from the printed
# digits of the inputs and of the claim. Inconsistencies are reported, never adjusted away.
# Channel counts (768, 384) are the timm encoders' feature widths, not printed in the paper.
source: the study's paper (shared/reference/grafting-paper.tex); numbers transcribed as printed
values:
  Table tab:main_results:
    main.smolvla.spatial.siglip_base.mean: '0.0706'
    main.smolvla.spatial.siglip_base.std: '0.0020'
    main.smolvla.spatial.siglip_base.n: '3'
    main.smolvla.spatial.dinov2_small.mean: '0.0734'
    main.smolvla.spatial.dinov2_small.std: '0.0017'
    main.smolvla.spatial.dinov2_small.n: '3'
    main.smolvla.spatial.fastvit_sa12.mean: '0.0929'
    main.smolvla.spatial.fastvit_sa12.std: '0.0044'
    main.smolvla.spatial.fastvit_sa12.n: '2'
    main.smolvla.spatial.repvit_m1.mean: '0.1557'
    main.smolvla.spatial.repvit_m1.std: '0.0014'
    main.smolvla.spatial.repvit_m1.n: '2'
    main.smolvla.object.siglip_base.mean: '0.0628'
    main.smolvla.object.siglip_base.std: '0.0022'
    main.smolvla.object.siglip_base.n: '3'
    main.smolvla.object.dinov2_small.mean: '0.0675'
    main.smolvla.object.dinov2_small.std: '0.0037'
    main.smolvla.object.dinov2_small.n: '3'
    main.smolvla.object.fastvit_sa12.mean: '0.0794'
    main.smolvla.object.fastvit_sa12.std: '0.0025'
    main.smolvla.object.fastvit_sa12.n: '2'
    main.smolvla.object.repvit_m1.mean: '0.1351'
    main.smolvla.object.repvit_m1.std: '0.0198'
    main.smolvla.object.repvit_m1.n: '2'
    main.pi05.spatial.dinov2_small.mean: '0.0256'
    main.pi05.spatial.dinov2_small.std: '0.0016'
    main.pi05.spatial.dinov2_small.n: '3'
    main.pi05.spatial.siglip_base.mean: '0.0267'
    main.pi05.spatial.siglip_base.std: '0.0014'
    main.pi05.spatial.siglip_base.n: '3'
    main.pi05.spatial.fastvit_sa12.mean: '0.0283'
    main.pi05.spatial.fastvit_sa12.std: '0.0008'
    main.pi05.spatial.fastvit_sa12.n: '2'
    main.pi05.spatial.repvit_m1.mean: '0.0459'
    main.pi05.spatial.repvit_m1.std: '0.0026'
    main.pi05.spatial.repvit_m1.n: '2'
    main.pi05.object.siglip_base.mean: '0.0215'
    main.pi05.object.siglip_base.std: '0.0016'
    main.pi05.object.siglip_base.n: '3'
    main.pi05.object.dinov2_small.mean: '0.0217'
    main.pi05.object.dinov2_small.std: '0.0018'
    main.pi05.object.dinov2_small.n: '3'
    main.pi05.object.fastvit_sa12.mean: '0.0221'
    main.pi05.object.fastvit_sa12.std: '0.0007'
    main.pi05.object.fastvit_sa12.n: '2'
    main.pi05.object.repvit_m1.mean: '0.0357'
    main.pi05.object.repvit_m1.std: '0.0118'
    main.pi05.object.repvit_m1.n: '2'
  Table tab:confound_meta:
    meta.siglip_base.params_m: '92.88'
    meta.siglip_base.imagenet_top1: '76.04'
    meta.siglip_base.latency_ms: '38.22'
    meta.dinov2_small.params_m: '22.06'
    meta.dinov2_small.imagenet_top1: '81.10'
    meta.dinov2_small.latency_ms: '17.45'
    meta.fastvit_sa12.params_m: '10.56'
    meta.fastvit_sa12.imagenet_top1: '80.85'
    meta.fastvit_sa12.latency_ms: '8.54'
    meta.repvit_m1.params_m: '4.71'
    meta.repvit_m1.imagenet_top1: '78.54'
    meta.repvit_m1.latency_ms: '8.33'
  Table tab:native_anchor:
    native.smolvla.spatial.native_mse: '0.0544'
    native.smolvla.spatial.best_grafted_mse: '0.0706'
    native.smolvla.object.native_mse: '0.0475'
    native.smolvla.object.best_grafted_mse: '0.0628'
    native.pi05.spatial.native_mse: '0.0440'
    native.pi05.spatial.best_grafted_mse: '0.0256'
    native.pi05.object.native_mse: '0.0379'
    native.pi05.object.best_grafted_mse: '0.0215'
  Table tab:p2_lora:
    p2.smolvla.siglip_base.p1_mse: '0.0682'
    p2.smolvla.siglip_base.p2_mse: '0.0534'
    p2.smolvla.fastvit_sa12.p1_mse: '0.0898'
    p2.smolvla.fastvit_sa12.p2_mse: '0.0763'
    p2.pi05.siglip_base.p1_mse: '0.0275'
    p2.pi05.siglip_base.p2_mse: '0.0238'
    p2.pi05.fastvit_sa12.p1_mse: '0.0278'
    p2.pi05.fastvit_sa12.p2_mse: '0.0252'
  Table tab:pool_ablation:
    pool.siglip_base.avgpool_mse: '0.0626'
    pool.siglip_base.attnpool_mse: '0.0914'
    pool.siglip_base.perceiver_mse: '0.0518'
    pool.siglip_base.avgpool_trainable_m: '0.74'
    pool.siglip_base.attnpool_trainable_m: '1.54'
    pool.siglip_base.perceiver_trainable_m: '59.88'
    pool.dinov2_small.avgpool_mse: '0.0649'
    pool.dinov2_small.attnpool_mse: '0.0986'
    pool.dinov2_small.perceiver_mse: '0.0555'
    pool.dinov2_small.avgpool_trainable_m: '0.37'
    pool.dinov2_small.attnpool_trainable_m: '0.80'
    pool.dinov2_small.perceiver_trainable_m: '59.52'
  Table tab:sanity_controls:
    sanity.smolvla.spatial.zero_image: '0.07696'
    sanity.smolvla.spatial.shuffled_image: '0.10133'
    sanity.smolvla.spatial.siglip_base: '0.06824'
    sanity.smolvla.spatial.native_through_interface: '0.08416'
    sanity.smolvla.object.zero_image: '0.07638'
    sanity.smolvla.object.shuffled_image: '0.09216'
    sanity.smolvla.object.siglip_base: '0.06097'
    sanity.smolvla.object.native_through_interface: '0.06950'
    sanity.pi05.spatial.zero_image: '0.04135'
    sanity.pi05.spatial.shuffled_image: '0.02854'
    sanity.pi05.spatial.siglip_base: '0.02747'
    sanity.pi05.spatial.native_through_interface: '0.02153'
    sanity.pi05.object.zero_image: '0.04100'
    sanity.pi05.object.shuffled_image: '0.02562'
    sanity.pi05.object.siglip_base: '0.02097'
    sanity.pi05.object.native_through_interface: '0.01800'
  Table tab:sanity_controls caption:
    sanity.smolvla.spatial.native_seed42: '0.05401'
    sanity.smolvla.object.native_seed42: '0.04779'
    sanity.pi05.spatial.native_seed42: '0.04292'
    sanity.pi05.object.native_seed42: '0.03746'
  Sec. exp:main_table / exp:effect_size text:
    text.pi05.object.siglip_base.mean5: '0.02149'
    text.pi05.object.dinov2_small.mean5: '0.02166'
    text.pi05.object.fastvit_sa12.mean5: '0.02206'
  Sec. exp:effect_size:
    text.pi05.object.seed44.siglip_base: '0.02018'
    text.pi05.object.seed44.dinov2_small: '0.02288'
    text.pi05.spatial.seed44.dinov2_small: '0.02510'
    text.pi05.spatial.seed44.siglip_base: '0.02511'
    text.cells_in_direction_k: '11'
    text.cells_total: '12'
  Sec. exp:p2_lora:
    text.pi05.spatial.seed42.dinov2_small: '0.0243'
  Sec. method:train:
    text.windows.train: '24913'
    text.windows.val: '6457'
  Sec. exp:hw:
    text.hw.smolvla.minutes_per_run: '9'
    text.hw.pi05.hours_per_run: '5'
    text.hw.smolvla.peak_gb: '1.85'
    text.hw.pi05.peak_gb: '14.7'
    text.hw.runs_per_backbone: '20'
  Sec. method:arch:
    text.width.smolvla: '960'
    text.width.pi05: '2048'
  timm vit_base_patch16_siglip_224 (SigLIP base/16):
    text.channels.siglip_base: '768'
  timm vit_small_patch14_dinov2:
    text.channels.dinov2_small: '384'
  Table tab:directional:
    dir.smolvla.spatial.seeds_in_direction: '3'
    dir.smolvla.object.seeds_in_direction: '3'
    dir.pi05.spatial.seeds_in_direction: '3'
    dir.pi05.object.seeds_in_direction: '2'
    dir.seeds_per_row: '3'
claims:
- id: main.smolvla.spatial.dinov2_small.delta_vs_best
  where: Table tab:main_results
  released: '+0.0028'
  fn: sub
  args:
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.spatial.fastvit_sa12.delta_vs_best
  where: Table tab:main_results
  released: '+0.0223'
  fn: sub
  args:
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.spatial.repvit_m1.delta_vs_best
  where: Table tab:main_results
  released: '+0.0850'
  fn: sub
  args:
  - main.smolvla.spatial.repvit_m1.mean
  - main.smolvla.spatial.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.spatial.best
  where: Table tab:main_results
  released: siglip_base
  fn: argmin
  args:
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  how: encoder with the lowest mean val_mse in the cell
- id: main.smolvla.object.dinov2_small.delta_vs_best
  where: Table tab:main_results
  released: '+0.0047'
  fn: sub
  args:
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.object.fastvit_sa12.delta_vs_best
  where: Table tab:main_results
  released: '+0.0166'
  fn: sub
  args:
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.object.repvit_m1.delta_vs_best
  where: Table tab:main_results
  released: '+0.0723'
  fn: sub
  args:
  - main.smolvla.object.repvit_m1.mean
  - main.smolvla.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.smolvla.object.best
  where: Table tab:main_results
  released: siglip_base
  fn: argmin
  args:
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  how: encoder with the lowest mean val_mse in the cell
- id: main.pi05.spatial.siglip_base.delta_vs_best
  where: Table tab:main_results
  released: '+0.0011'
  fn: sub
  args:
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.spatial.fastvit_sa12.delta_vs_best
  where: Table tab:main_results
  released: '+0.0027'
  fn: sub
  args:
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.dinov2_small.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.spatial.repvit_m1.delta_vs_best
  where: Table tab:main_results
  released: '+0.0203'
  fn: sub
  args:
  - main.pi05.spatial.repvit_m1.mean
  - main.pi05.spatial.dinov2_small.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.spatial.best
  where: Table tab:main_results
  released: dinov2_small
  fn: argmin
  args:
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: encoder with the lowest mean val_mse in the cell
- id: main.pi05.object.dinov2_small.delta_vs_best
  where: Table tab:main_results
  released: '+0.0002'
  fn: sub
  args:
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.object.fastvit_sa12.delta_vs_best
  where: Table tab:main_results
  released: '+0.0006'
  fn: sub
  args:
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.object.repvit_m1.delta_vs_best
  where: Table tab:main_results
  released: '+0.0142'
  fn: sub
  args:
  - main.pi05.object.repvit_m1.mean
  - main.pi05.object.siglip_base.mean
  how: mean - mean of the cell's best encoder
  signed: true
- id: main.pi05.object.best
  where: Table tab:main_results
  released: siglip_base
  fn: argmin
  args:
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: encoder with the lowest mean val_mse in the cell
- id: main.total_runs
  where: Sec. method:train, Table tab:main_results
  released: '40'
  fn: sum
  args:
  - main.smolvla.spatial.siglip_base.n
  - main.smolvla.spatial.dinov2_small.n
  - main.smolvla.spatial.fastvit_sa12.n
  - main.smolvla.spatial.repvit_m1.n
  - main.smolvla.object.siglip_base.n
  - main.smolvla.object.dinov2_small.n
  - main.smolvla.object.fastvit_sa12.n
  - main.smolvla.object.repvit_m1.n
  - main.pi05.spatial.dinov2_small.n
  - main.pi05.spatial.siglip_base.n
  - main.pi05.spatial.fastvit_sa12.n
  - main.pi05.spatial.repvit_m1.n
  - main.pi05.object.siglip_base.n
  - main.pi05.object.dinov2_small.n
  - main.pi05.object.fastvit_sa12.n
  - main.pi05.object.repvit_m1.n
  how: sum of n over the 16 cells
- id: main.total_runs_formula
  where: Sec. method:train
  released: '40'
  fn: expr
  args: []
  how: (2*3 + 2*2) * 2 * 2
  expr: (2*3 + 2*2) * 2 * 2
- id: native.smolvla.spatial.rel_vs_native
  where: Table tab:native_anchor
  released: '+29.8'
  fn: rel_pct
  args:
  - native.smolvla.spatial.best_grafted_mse
  - native.smolvla.spatial.native_mse
  how: (grafted - native) / native, in %
  signed: true
- id: native.smolvla.spatial.best_grafted_is_main_best
  where: Table tab:native_anchor
  released: '0.0706'
  fn: same
  args:
  - main.smolvla.spatial.siglip_base.mean
  how: the best grafted MSE is the main table's cell best
- id: native.smolvla.object.rel_vs_native
  where: Table tab:native_anchor
  released: '+32.1'
  fn: rel_pct
  args:
  - native.smolvla.object.best_grafted_mse
  - native.smolvla.object.native_mse
  how: (grafted - native) / native, in %
  signed: true
- id: native.smolvla.object.best_grafted_is_main_best
  where: Table tab:native_anchor
  released: '0.0628'
  fn: same
  args:
  - main.smolvla.object.siglip_base.mean
  how: the best grafted MSE is the main table's cell best
- id: native.pi05.spatial.rel_vs_native
  where: Table tab:native_anchor
  released: '-41.8'
  fn: rel_pct
  args:
  - native.pi05.spatial.best_grafted_mse
  - native.pi05.spatial.native_mse
  how: (grafted - native) / native, in %
  signed: true
- id: native.pi05.spatial.best_grafted_is_main_best
  where: Table tab:native_anchor
  released: '0.0256'
  fn: same
  args:
  - main.pi05.spatial.dinov2_small.mean
  how: the best grafted MSE is the main table's cell best
- id: native.pi05.object.rel_vs_native
  where: Table tab:native_anchor
  released: '-43.2'
  fn: rel_pct
  args:
  - native.pi05.object.best_grafted_mse
  - native.pi05.object.native_mse
  how: (grafted - native) / native, in %
  signed: true
- id: native.pi05.object.best_grafted_is_main_best
  where: Table tab:native_anchor
  released: '0.0215'
  fn: same
  args:
  - main.pi05.object.siglip_base.mean
  how: the best grafted MSE is the main table's cell best
- id: p2.smolvla.siglip_base.delta
  where: Table tab:p2_lora
  released: '-21.8'
  fn: rel_pct
  args:
  - p2.smolvla.siglip_base.p2_mse
  - p2.smolvla.siglip_base.p1_mse
  how: (P2 - P1) / P1, in %
  signed: true
- id: p2.smolvla.fastvit_sa12.delta
  where: Table tab:p2_lora
  released: '-15.0'
  fn: rel_pct
  args:
  - p2.smolvla.fastvit_sa12.p2_mse
  - p2.smolvla.fastvit_sa12.p1_mse
  how: (P2 - P1) / P1, in %
  signed: true
- id: p2.pi05.siglip_base.delta
  where: Table tab:p2_lora
  released: '-13.4'
  fn: rel_pct
  args:
  - p2.pi05.siglip_base.p2_mse
  - p2.pi05.siglip_base.p1_mse
  how: (P2 - P1) / P1, in %
  signed: true
- id: p2.pi05.fastvit_sa12.delta
  where: Table tab:p2_lora
  released: '-9.1'
  fn: rel_pct
  args:
  - p2.pi05.fastvit_sa12.p2_mse
  - p2.pi05.fastvit_sa12.p1_mse
  how: (P2 - P1) / P1, in %
  signed: true
- id: sanity.smolvla.spatial.vision_gap
  where: Table tab:sanity_controls
  released: '+12.77'
  fn: rel_pct
  args:
  - sanity.smolvla.spatial.zero_image
  - sanity.smolvla.spatial.siglip_base
  how: (zero-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.smolvla.spatial.shuffle_gap
  where: Table tab:sanity_controls
  released: '+48.49'
  fn: rel_pct
  args:
  - sanity.smolvla.spatial.shuffled_image
  - sanity.smolvla.spatial.siglip_base
  how: (shuffled-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.smolvla.spatial.wrapper_gap
  where: Table tab:sanity_controls
  released: '+55.81'
  fn: rel_pct
  args:
  - sanity.smolvla.spatial.native_through_interface
  - sanity.smolvla.spatial.native_seed42
  how: (native-thru-interface - seed-42 native) / seed-42 native, in %
  signed: true
- id: sanity.smolvla.object.vision_gap
  where: Table tab:sanity_controls
  released: '+25.28'
  fn: rel_pct
  args:
  - sanity.smolvla.object.zero_image
  - sanity.smolvla.object.siglip_base
  how: (zero-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.smolvla.object.shuffle_gap
  where: Table tab:sanity_controls
  released: '+51.16'
  fn: rel_pct
  args:
  - sanity.smolvla.object.shuffled_image
  - sanity.smolvla.object.siglip_base
  how: (shuffled-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.smolvla.object.wrapper_gap
  where: Table tab:sanity_controls
  released: '+45.45'
  fn: rel_pct
  args:
  - sanity.smolvla.object.native_through_interface
  - sanity.smolvla.object.native_seed42
  how: (native-thru-interface - seed-42 native) / seed-42 native, in %
  signed: true
- id: sanity.pi05.spatial.vision_gap
  where: Table tab:sanity_controls
  released: '+50.54'
  fn: rel_pct
  args:
  - sanity.pi05.spatial.zero_image
  - sanity.pi05.spatial.siglip_base
  how: (zero-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.pi05.spatial.shuffle_gap
  where: Table tab:sanity_controls
  released: '+3.90'
  fn: rel_pct
  args:
  - sanity.pi05.spatial.shuffled_image
  - sanity.pi05.spatial.siglip_base
  how: (shuffled-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.pi05.spatial.wrapper_gap
  where: Table tab:sanity_controls
  released: '-49.84'
  fn: rel_pct
  args:
  - sanity.pi05.spatial.native_through_interface
  - sanity.pi05.spatial.native_seed42
  how: (native-thru-interface - seed-42 native) / seed-42 native, in %
  signed: true
- id: sanity.pi05.object.vision_gap
  where: Table tab:sanity_controls
  released: '+95.54'
  fn: rel_pct
  args:
  - sanity.pi05.object.zero_image
  - sanity.pi05.object.siglip_base
  how: (zero-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.pi05.object.shuffle_gap
  where: Table tab:sanity_controls
  released: '+22.18'
  fn: rel_pct
  args:
  - sanity.pi05.object.shuffled_image
  - sanity.pi05.object.siglip_base
  how: (shuffled-image - SigLIP-base) / SigLIP-base, in %
  signed: true
- id: sanity.pi05.object.wrapper_gap
  where: Table tab:sanity_controls
  released: '-51.94'
  fn: rel_pct
  args:
  - sanity.pi05.object.native_through_interface
  - sanity.pi05.object.native_seed42
  how: (native-thru-interface - seed-42 native) / seed-42 native, in %
  signed: true
- id: confound.smolvla.spatial.params_m.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.params_m
  - meta.dinov2_small.params_m
  - meta.fastvit_sa12.params_m
  - meta.repvit_m1.params_m
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.smolvla.object.params_m.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.params_m
  - meta.dinov2_small.params_m
  - meta.fastvit_sa12.params_m
  - meta.repvit_m1.params_m
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.smolvla.spatial.imagenet_top1.spearman
  where: Table tab:confound_spearman
  released: '+0.20'
  fn: spearman_rank
  args:
  - meta.siglip_base.imagenet_top1
  - meta.dinov2_small.imagenet_top1
  - meta.fastvit_sa12.imagenet_top1
  - meta.repvit_m1.imagenet_top1
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.smolvla.object.imagenet_top1.spearman
  where: Table tab:confound_spearman
  released: '+0.20'
  fn: spearman_rank
  args:
  - meta.siglip_base.imagenet_top1
  - meta.dinov2_small.imagenet_top1
  - meta.fastvit_sa12.imagenet_top1
  - meta.repvit_m1.imagenet_top1
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.smolvla.spatial.latency_ms.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.latency_ms
  - meta.dinov2_small.latency_ms
  - meta.fastvit_sa12.latency_ms
  - meta.repvit_m1.latency_ms
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.smolvla.object.latency_ms.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.latency_ms
  - meta.dinov2_small.latency_ms
  - meta.fastvit_sa12.latency_ms
  - meta.repvit_m1.latency_ms
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.spatial.params_m.spearman
  where: Table tab:confound_spearman
  released: '-0.80'
  fn: spearman_rank
  args:
  - meta.siglip_base.params_m
  - meta.dinov2_small.params_m
  - meta.fastvit_sa12.params_m
  - meta.repvit_m1.params_m
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.object.params_m.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.params_m
  - meta.dinov2_small.params_m
  - meta.fastvit_sa12.params_m
  - meta.repvit_m1.params_m
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.spatial.imagenet_top1.spearman
  where: Table tab:confound_spearman
  released: '-0.40'
  fn: spearman_rank
  args:
  - meta.siglip_base.imagenet_top1
  - meta.dinov2_small.imagenet_top1
  - meta.fastvit_sa12.imagenet_top1
  - meta.repvit_m1.imagenet_top1
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.object.imagenet_top1.spearman
  where: Table tab:confound_spearman
  released: '+0.20'
  fn: spearman_rank
  args:
  - meta.siglip_base.imagenet_top1
  - meta.dinov2_small.imagenet_top1
  - meta.fastvit_sa12.imagenet_top1
  - meta.repvit_m1.imagenet_top1
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.spatial.latency_ms.spearman
  where: Table tab:confound_spearman
  released: '-0.80'
  fn: spearman_rank
  args:
  - meta.siglip_base.latency_ms
  - meta.dinov2_small.latency_ms
  - meta.fastvit_sa12.latency_ms
  - meta.repvit_m1.latency_ms
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: confound.pi05.object.latency_ms.spearman
  where: Table tab:confound_spearman
  released: '-1.00'
  fn: spearman_rank
  args:
  - meta.siglip_base.latency_ms
  - meta.dinov2_small.latency_ms
  - meta.fastvit_sa12.latency_ms
  - meta.repvit_m1.latency_ms
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: Spearman rho between the confound values and the grafting rank (lower MSE = rank 1)
  signed: true
  split: 4
- id: rank.spatial.spearman
  where: Sec. exp:rank_stability
  released: '+0.800'
  fn: spearman
  args: &id001
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: Spearman rho between the SmolVLA and pi0.5 mean MSEs over the four encoders
  signed: true
  split: 4
- id: rank.spatial.kendall
  where: Sec. exp:rank_stability
  released: '+0.667'
  fn: kendall
  args: *id001
  how: Kendall tau between the SmolVLA and pi0.5 mean MSEs over the four encoders
  signed: true
  split: 4
- id: rank.object.spearman
  where: Sec. exp:rank_stability
  released: '+1.000'
  fn: spearman
  args: &id002
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: Spearman rho between the SmolVLA and pi0.5 mean MSEs over the four encoders
  signed: true
  split: 4
- id: rank.object.kendall
  where: Sec. exp:rank_stability
  released: '+1.000'
  fn: kendall
  args: *id002
  how: Kendall tau between the SmolVLA and pi0.5 mean MSEs over the four encoders
  signed: true
  split: 4
- id: rank.spatial.perm_p_one_sided
  where: Sec. exp:rank_stability ('one-sided permutation p-values')
  released: '0.33'
  fn: perm_p_greater
  args:
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  - main.smolvla.spatial.repvit_m1.mean
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  - main.pi05.spatial.repvit_m1.mean
  how: 'exact one-sided permutation p: share of the 4! orderings with Spearman rho >= observed'
  split: 4
  approx: true
  note: 8/24 = 0.333 is the two-sided p (|rho| >= 0.8); the one-sided share is 4/24
- id: rank.object.perm_p_one_sided
  where: Sec. exp:rank_stability ('one-sided permutation p-values')
  released: '0.04'
  fn: perm_p_greater
  args:
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.smolvla.object.repvit_m1.mean
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  - main.pi05.object.repvit_m1.mean
  how: 'exact one-sided permutation p: share of the 4! orderings with Spearman rho >= observed'
  split: 4
  approx: true
- id: rank.permutations
  where: Sec. exp:rank_stability
  released: '24'
  fn: expr
  args: []
  how: 4!
  expr: math.factorial(4)
- id: text.pi05.object.siglip_base.mean5_rounds_to_table
  where: Sec. exp:main_table
  released: '0.0215'
  fn: round4
  args:
  - text.pi05.object.siglip_base.mean5
  how: the 5-digit mean quoted in the text, rounded to the table's 4 digits
- id: text.pi05.object.dinov2_small.mean5_rounds_to_table
  where: Sec. exp:main_table
  released: '0.0217'
  fn: round4
  args:
  - text.pi05.object.dinov2_small.mean5
  how: the 5-digit mean quoted in the text, rounded to the table's 4 digits
- id: text.pi05.object.fastvit_sa12.mean5_rounds_to_table
  where: Sec. exp:main_table
  released: '0.0221'
  fn: round4
  args:
  - text.pi05.object.fastvit_sa12.mean5
  how: the 5-digit mean quoted in the text, rounded to the table's 4 digits
- id: text.pi05.object.tie_band
  where: Sec. exp:main_table ('all within 2.7% relative')
  released: '2.7'
  fn: rel_pct
  args:
  - text.pi05.object.fastvit_sa12.mean5
  - text.pi05.object.siglip_base.mean5
  how: (third - first) / first, in %
  compare: at_most
- id: text.pi05.spatial.dinov2_margin
  where: Sec. exp:main_table ('a 4% relative margin')
  released: '4'
  fn: rel_pct
  args:
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  how: (SigLIP - DINOv2) / DINOv2, in %
  approx: true
- id: text.order.smolvla.spatial
  where: Sec. exp:main_table
  released: siglip_base < dinov2_small < fastvit_sa12
  fn: order
  args:
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  - main.smolvla.spatial.fastvit_sa12.mean
  how: order of the three common encoders by mean MSE
- id: text.order.pi05.spatial
  where: Sec. exp:main_table
  released: dinov2_small < siglip_base < fastvit_sa12
  fn: order
  args:
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  - main.pi05.spatial.fastvit_sa12.mean
  how: order of the three common encoders by mean MSE
- id: text.object.fastvit_dinov2_swap
  where: Sec. exp:main_table ('on object the FastViT and DINOv2 slots swap under pi0.5')
  released: 'true'
  fn: swapped
  args:
  - main.smolvla.object.dinov2_small.mean
  - main.smolvla.object.fastvit_sa12.mean
  - main.pi05.object.dinov2_small.mean
  - main.pi05.object.fastvit_sa12.mean
  how: does the DINOv2/FastViT order differ between the backbones on object?
  note: both backbones order SigLIP < DINOv2 < FastViT on object in the table (consistent with the printed rho = +1.000)
- id: text.seed44.spatial.delta
  where: Sec. exp:effect_size
  released: '0.00001'
  fn: sub
  args:
  - text.pi05.spatial.seed44.siglip_base
  - text.pi05.spatial.seed44.dinov2_small
  how: SigLIP - DINOv2 at seed 44
- id: text.seed44.spatial.rel
  where: Sec. exp:effect_size
  released: '0.04'
  fn: rel_pct
  args:
  - text.pi05.spatial.seed44.siglip_base
  - text.pi05.spatial.seed44.dinov2_small
  how: (SigLIP - DINOv2) / DINOv2, in %
- id: text.seed44.object.reversal
  where: Sec. exp:effect_size
  released: 'true'
  fn: less
  args:
  - text.pi05.object.seed44.siglip_base
  - text.pi05.object.seed44.dinov2_small
  how: SigLIP < DINOv2 at seed 44
- id: text.pi05.object.mean_vs_seed44
  where: Sec. exp:effect_size
  released: 'true'
  fn: seed44_consistent
  args:
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  - text.pi05.object.seed44.siglip_base
  - text.pi05.object.seed44.dinov2_small
  how: the 3-seed means and the seed-44 pair imply seeds 42+43 favour DINOv2 (sum of their SigLIP-DINOv2 gaps > 0), as the text says
- id: text.cells_in_direction
  where: Table tab:directional, Sec. exp:effect_size ('11/12')
  released: '11'
  fn: sum
  args:
  - dir.smolvla.spatial.seeds_in_direction
  - dir.smolvla.object.seeds_in_direction
  - dir.pi05.spatial.seeds_in_direction
  - dir.pi05.object.seeds_in_direction
  how: seeds in the expected direction, summed over the four rows
- id: text.rows_in_direction
  where: Table tab:directional ('3/4')
  released: '3'
  fn: count_equal
  args:
  - dir.seeds_per_row
  - dir.smolvla.spatial.seeds_in_direction
  - dir.smolvla.object.seeds_in_direction
  - dir.pi05.spatial.seeds_in_direction
  - dir.pi05.object.seeds_in_direction
  how: rows where the direction holds at every seed
- id: text.sign_test_p
  where: Sec. exp:effect_size ('p approx 0.006')
  released: '0.006'
  fn: binom_two_sided
  args:
  - text.cells_in_direction_k
  - text.cells_total
  how: two-sided exact binomial sign test of 11 of 12 against 50/50
  approx: true
- id: text.gap.pi05.object.siglip_vs_dinov2
  where: Sec. exp:sanity_controls ('Encoder gap vs. the vision-contribution band')
  released: '1.7'
  fn: gap_pct_vs_better
  args:
  - main.pi05.object.siglip_base.mean
  - main.pi05.object.dinov2_small.mean
  how: '|SigLIP - DINOv2| / the better (lower) of the two seed-averaged means, in %'
  approx: true
  note: 0.93% from the table's means, 0.79% from the text's 5-digit means (0.02149, 0.02166)
- id: text.gap.pi05.spatial.siglip_vs_dinov2
  where: Sec. exp:sanity_controls ('Encoder gap vs. the vision-contribution band')
  released: '4.1'
  fn: gap_pct_vs_better
  args:
  - main.pi05.spatial.siglip_base.mean
  - main.pi05.spatial.dinov2_small.mean
  how: '|SigLIP - DINOv2| / the better (lower) of the two seed-averaged means, in %'
  approx: true
- id: text.gap.smolvla.object.siglip_vs_dinov2
  where: Sec. exp:sanity_controls ('Encoder gap vs. the vision-contribution band')
  released: '7.0'
  fn: gap_pct_vs_better
  args:
  - main.smolvla.object.siglip_base.mean
  - main.smolvla.object.dinov2_small.mean
  how: '|SigLIP - DINOv2| / the better (lower) of the two seed-averaged means, in %'
  approx: true
  note: relative to the worse encoder's mean (0.0675) the gap is 6.96%; the four gaps of that sentence do not share one denominator
- id: text.gap.smolvla.spatial.siglip_vs_dinov2
  where: Sec. exp:sanity_controls ('Encoder gap vs. the vision-contribution band')
  released: '4.0'
  fn: gap_pct_vs_better
  args:
  - main.smolvla.spatial.siglip_base.mean
  - main.smolvla.spatial.dinov2_small.mean
  how: '|SigLIP - DINOv2| / the better (lower) of the two seed-averaged means, in %'
  approx: true
- id: text.p2.improves_all_four
  where: Sec. exp:p2_lora
  released: 'true'
  fn: all_less
  args:
  - p2.smolvla.siglip_base.p2_mse
  - p2.smolvla.siglip_base.p1_mse
  - p2.smolvla.fastvit_sa12.p2_mse
  - p2.smolvla.fastvit_sa12.p1_mse
  - p2.pi05.siglip_base.p2_mse
  - p2.pi05.siglip_base.p1_mse
  - p2.pi05.fastvit_sa12.p2_mse
  - p2.pi05.fastvit_sa12.p1_mse
  how: P2 < P1 in every cell
- id: text.p2.min_gain
  where: Sec. exp:p2_lora ('from 9% ...')
  released: '9'
  fn: min_rel_gain
  args:
  - p2.smolvla.siglip_base.p1_mse
  - p2.smolvla.siglip_base.p2_mse
  - p2.smolvla.fastvit_sa12.p1_mse
  - p2.smolvla.fastvit_sa12.p2_mse
  - p2.pi05.siglip_base.p1_mse
  - p2.pi05.siglip_base.p2_mse
  - p2.pi05.fastvit_sa12.p1_mse
  - p2.pi05.fastvit_sa12.p2_mse
  how: smallest (P1 - P2) / P1 over the four cells, in %
  approx: true
- id: text.p2.max_gain
  where: Sec. exp:p2_lora ('... to 22%')
  released: '22'
  fn: max_rel_gain
  args:
  - p2.smolvla.siglip_base.p1_mse
  - p2.smolvla.siglip_base.p2_mse
  - p2.smolvla.fastvit_sa12.p1_mse
  - p2.smolvla.fastvit_sa12.p2_mse
  - p2.pi05.siglip_base.p1_mse
  - p2.pi05.siglip_base.p2_mse
  - p2.pi05.fastvit_sa12.p1_mse
  - p2.pi05.fastvit_sa12.p2_mse
  how: largest (P1 - P2) / P1 over the four cells, in %
  approx: true
- id: text.p2.near_native
  where: Sec. exp:p2_lora ('within 2% of the native tower')
  released: '2'
  fn: gap_pct_vs
  args:
  - p2.smolvla.siglip_base.p2_mse
  - native.smolvla.spatial.native_mse
  how: '|P2 SigLIP - native| / native, in %'
  compare: at_most
- id: text.p2.below_p1_dinov2
  where: Sec. exp:p2_lora
  released: 'true'
  fn: less
  args:
  - p2.pi05.siglip_base.p2_mse
  - text.pi05.spatial.seed42.dinov2_small
  how: P2 SigLIP (0.0238) < seed-42 P1 DINOv2 (0.0243) on pi0.5 spatial
- id: text.pool.siglip_base.perceiver_gain
  where: Sec. exp:pool
  released: '17'
  fn: rel_gain
  args:
  - pool.siglip_base.avgpool_mse
  - pool.siglip_base.perceiver_mse
  how: (AvgPool - Perceiver) / AvgPool, in %
  approx: true
- id: text.pool.siglip_base.order
  where: Sec. exp:pool
  released: perceiver < avgpool < attnpool
  fn: order
  args:
  - pool.siglip_base.avgpool_mse
  - pool.siglip_base.attnpool_mse
  - pool.siglip_base.perceiver_mse
  how: pooling order by MSE
  names:
  - avgpool
  - attnpool
  - perceiver
- id: text.pool.siglip_base.attnpool_trainable
  where: Table tab:pool_ablation
  released: '1.54'
  fn: attnpool_params_m
  args:
  - text.channels.siglip_base
  - text.width.smolvla
  how: 64*W (queries) + C*W + W (keys) + 2C + C*W + W (LayerNorm + Linear), in M
- id: text.pool.siglip_base.avgpool_trainable
  where: Table tab:pool_ablation
  released: '0.74'
  fn: projector_params_m
  args:
  - text.channels.siglip_base
  - text.width.smolvla
  how: 2C + C*W + W (LayerNorm + Linear), in M
- id: text.pool.dinov2_small.perceiver_gain
  where: Sec. exp:pool
  released: '14'
  fn: rel_gain
  args:
  - pool.dinov2_small.avgpool_mse
  - pool.dinov2_small.perceiver_mse
  how: (AvgPool - Perceiver) / AvgPool, in %
  approx: true
- id: text.pool.dinov2_small.order
  where: Sec. exp:pool
  released: perceiver < avgpool < attnpool
  fn: order
  args:
  - pool.dinov2_small.avgpool_mse
  - pool.dinov2_small.attnpool_mse
  - pool.dinov2_small.perceiver_mse
  how: pooling order by MSE
  names:
  - avgpool
  - attnpool
  - perceiver
- id: text.pool.dinov2_small.attnpool_trainable
  where: Table tab:pool_ablation
  released: '0.80'
  fn: attnpool_params_m
  args:
  - text.channels.dinov2_small
  - text.width.smolvla
  how: 64*W (queries) + C*W + W (keys) + 2C + C*W + W (LayerNorm + Linear), in M
- id: text.pool.dinov2_small.avgpool_trainable
  where: Table tab:pool_ablation
  released: '0.37'
  fn: projector_params_m
  args:
  - text.channels.dinov2_small
  - text.width.smolvla
  how: 2C + C*W + W (LayerNorm + Linear), in M
- id: text.pool.avgpool.siglip_below_dinov2
  where: Sec. exp:pool
  released: 'true'
  fn: less
  args:
  - pool.siglip_base.avgpool_mse
  - pool.dinov2_small.avgpool_mse
  how: SigLIP < DINOv2 under avgpool
- id: text.pool.attnpool.siglip_below_dinov2
  where: Sec. exp:pool
  released: 'true'
  fn: less
  args:
  - pool.siglip_base.attnpool_mse
  - pool.dinov2_small.attnpool_mse
  how: SigLIP < DINOv2 under attnpool
- id: text.pool.perceiver.siglip_below_dinov2
  where: Sec. exp:pool
  released: 'true'
  fn: less
  args:
  - pool.siglip_base.perceiver_mse
  - pool.dinov2_small.perceiver_mse
  how: SigLIP < DINOv2 under perceiver
- id: text.pool.perceiver_shared_core
  where: Table tab:pool_ablation
  released: '0'
  fn: diff_of_diffs
  args:
  - pool.siglip_base.perceiver_trainable_m
  - pool.dinov2_small.perceiver_trainable_m
  - pool.siglip_base.avgpool_trainable_m
  - pool.dinov2_small.avgpool_trainable_m
  how: '(Perceiver SigLIP - Perceiver DINOv2) - (AvgPool SigLIP - AvgPool DINOv2): the resampler is the same for both encoders'
- id: text.pool.param_cost
  where: Sec. exp:pool ('a near 100x trainable-parameter cost')
  released: '100'
  fn: ratio
  args:
  - pool.siglip_base.perceiver_trainable_m
  - pool.siglip_base.avgpool_trainable_m
  how: Perceiver / AvgPool trainable parameters (SigLIP)
  compare: within_factor_2
- id: text.projector.min
  where: Sec. method:graft ('0.37M-1.58M')
  released: '0.37'
  fn: projector_params_m
  args:
  - text.channels.dinov2_small
  - text.width.smolvla
  how: 'DINOv2 (C=384) -> 960: 2C + C*W + W, in M'
- id: text.projector.max
  where: Sec. method:graft ('0.37M-1.58M')
  released: '1.58'
  fn: projector_params_m
  args:
  - text.channels.siglip_base
  - text.width.pi05
  how: 'SigLIP (C=768) -> 2048: 2C + C*W + W, in M'
- id: text.confound.siglip_lowest_imagenet
  where: Sec. exp:confound
  released: siglip_base
  fn: argmin
  args:
  - meta.siglip_base.imagenet_top1
  - meta.dinov2_small.imagenet_top1
  - meta.fastvit_sa12.imagenet_top1
  - meta.repvit_m1.imagenet_top1
  how: lowest ImageNet top-1 of the pool
- id: text.confound.largest
  where: Sec. exp:confound ('DINOv2 is not the largest')
  released: siglip_base
  fn: argmax
  args:
  - meta.siglip_base.params_m
  - meta.dinov2_small.params_m
  - meta.fastvit_sa12.params_m
  - meta.repvit_m1.params_m
  how: largest encoder
- id: text.confound.slowest
  where: Sec. exp:confound ('nor the slowest')
  released: siglip_base
  fn: argmax
  args:
  - meta.siglip_base.latency_ms
  - meta.dinov2_small.latency_ms
  - meta.fastvit_sa12.latency_ms
  - meta.repvit_m1.latency_ms
  how: slowest encoder
- id: text.hw.smolvla_matrix_hours
  where: Sec. exp:hw ('completes in approx 3 hours')
  released: '3'
  fn: product_hours
  args:
  - text.hw.runs_per_backbone
  - text.hw.smolvla.minutes_per_run
  how: 20 runs x 9 minutes, in hours
  approx: true
- id: text.hw.pi05_matrix_hours
  where: Sec. exp:hw ('approx 100 hours')
  released: '100'
  fn: product
  args:
  - text.hw.runs_per_backbone
  - text.hw.pi05.hours_per_run
  how: 20 runs x 5 hours
  approx: true
