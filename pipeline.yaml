# The study as a DAG. The engine (src/graftbench/engine) reads this file; it knows nothing else
# about the science. Per stage:
#   entry    module:function called with a StageContext (the modules are in stages/)
#   needs    upstream stages (their output folders arrive as ctx.inputs)
#   params   dotted profile keys the stage reads; "{axis}" takes the matrix cell's value, so a cell
#            depends only on its own backbone's/encoder's settings
#   files    repo-relative globs whose contents are part of the stage's cache key ("{profile}": the
#            profile's name, e.g. its input lock data_hashes/{profile}.lock.json)
#   outputs  files the stage must write (checked before anything is published)
#   matrix   name of a cell list under the profile's `matrix:`; one cache entry per cell
#   publish  outputs copied to results/<profile>/ (stable paths for people and scripts)
#   estimate module:function(cell, params) -> expected seconds of a node the store has no time for
#            yet (the progress line's ETA, and which ready node starts first: the longest path)
#   uses     registry entries the stage reads (registries: below), `<registry>.<entry>[.<section>]`
#            with `{axis}` for the cell's own entry or `*` for every entry: the key holds exactly
#            that data (and the `code` closure of each used entry), so adding an encoder re-keys
#            its own cells and the stages that read every entry, nothing else
#   planned  declared, not implemented yet: `graftbench run` stops before it and says so
version: 1

# The study's vocabulary as data: one entry per encoder, backbone and protocol, each checked
# against its typed schema when a workspace loads (docs/design.md, "Registries").
registries:
  encoders: {file: registry/encoders.yaml, schema: "graftbench.registry_schema:EncoderEntry"}
  backbones: {file: registry/backbones.yaml, schema: "graftbench.registry_schema:BackboneEntry"}
  protocols: {file: registry/protocols.yaml, schema: "graftbench.registry_schema:ProtocolEntry"}

# Every profile is checked against this typed schema (unknown keys refused, types and ranges).
profile_schema: graftbench.profile_schema:Profile

# The typed cell of each matrix (`ctx.cell.encoder`): a cell without one of its axes is refused
# when the profile loads.
cells:
  runs: graftbench.records:Cell
  bases: graftbench.records:BaseCell
  features: graftbench.records:FeaturesCell

# Code no stage's cache key holds, as none holds the engine's: these fetch, pin and check remote
# inputs, and what they fetch is checked against the profile's lock (data_hashes/<profile>.lock.json,
# a declared file of fetch) file by file, so a change here cannot change an output byte without
# failing the check. tests/engine/test_outside_keys.py proves it with the plan.
outside_keys:
  graftbench.lock: resolves, writes and checks the lock; the lock's digests are keyed
  graftbench.remote: points huggingface_hub at the locked commits, read from the lock
  graftbench.hub: hub and hub-cache access, file selection and their error lines

# Execution settings: read by the stages, recorded in every manifest and results row, never part
# of a cache key. `may_change_bits`: on CPU a different value can change the last bits of a
# result, so `graftbench verify --profile P` flags a results log whose rows mix values.
settings:
  train.threads: {may_change_bits: true, why: intra-op thread count changes float reduction order}
  train.checkpoint_every: {may_change_bits: false, why: a resumed run draws the same batches (recipe/train.py)}
  features.threads: {may_change_bits: true, why: intra-op thread count changes float reduction order}

# Checks `graftbench run` makes before doing anything: every remote input of the profile locked
# to a commit (data_hashes/<profile>.lock.json, written by `graftbench lock`); for a profile with
# `executor.require_cuda: true`, the machine (`graftbench doctor`: CUDA build, driver, GPU, bf16,
# GPU memory, disk, hub token).
preflight: [graftbench.lock:preflight, graftbench.doctor:preflight]

# What a release bundle holds (`graftbench export`) and `graftbench run --heads DIR` takes from one:
# the trained heads, and the bases trained here (the smoke profile's; the paper's come from the hub).
release:
  stages: [backbone, train]
  card: graftbench.release:model_card
  extra: graftbench.release:lerobot_policies   # policies/<cell>/ in lerobot's own format

# Distributions whose versions every manifest records.
stamp_libraries: [torch, lerobot, timm, transformers, huggingface_hub, safetensors, numpy]

stages:
  fetch:
    description: every suite as a hash-verified LeRobotDataset (hub at a pinned revision, a local copy, or synthetic)
    entry: stages.fetch:run
    estimate: stages.estimates:fetch_s
    params: [data]
    files: [data_hashes/*.json]
    outputs: [datasets.json]

  split:
    description: episode-level train/val split, T-step window starts, training-only normalisation statistics
    entry: stages.split:run
    estimate: stages.estimates:split_s
    needs: [fetch]
    params: [split]
    outputs: [split.json]
    publish: [split.json]

  frames:
    description: pre-decoded uint8 frame cache at the unified 224x224 bilinear resize (memory-mapped)
    entry: stages.frames:run
    estimate: stages.estimates:frames_s
    needs: [fetch]
    params: [frames, data.features.cameras]
    outputs: [frames.json]

  features:
    description: the frozen encoder's output grid for every window-start frame (shared by every backbone, seed and head)
    entry: stages.features:run
    needs: [split, frames]
    params: [features, "encoders.{encoder}", train.normalisation, train.encoder_input, train.precision]
    uses: ["encoders.{encoder}.model", "encoders.{encoder}.code"]
    matrix: features
    files: ["data_hashes/{profile}.lock.json"]   # remote inputs at their locked commits
    estimate: stages.estimates:features_s
    outputs: [features.json]

  backbone:
    description: the frozen base policy per (backbone, suite) -- the released checkpoint, or a tiny variant trained here
    entry: stages.backbone:run
    needs: [split, frames]
    params: ["backbones.{backbone}", data.features, frames.size, train.threads]
    uses: ["backbones.{backbone}", encoders.native.model, protocols.native.model]
    matrix: bases
    # remote inputs at their locked commits; the manifest of the shipped tiny bases (pretrain.shipped)
    files: ["data_hashes/{profile}.lock.json", "bases/*.json"]
    estimate: stages.estimates:backbone_s
    outputs: [base.json]

  train:
    description: one projector (or LoRA / pooling head) training run per matrix cell
    entry: stages.train:run
    needs: [split, frames, features, backbone]
    params: [train, "backbones.{backbone}", "encoders.{encoder}", data.features, frames.size]
    uses: ["backbones.{backbone}", "encoders.{encoder}.model", "encoders.{encoder}.code", "protocols.{protocol}.model"]
    files: ["data_hashes/{profile}.lock.json"]
    matrix: runs
    estimate: stages.estimates:train_s
    outputs: [trainable.safetensors, graft.json, train.json]

  evaluate:
    description: offline action MSE / L1 on the validation windows, one results row and MCAP log per run
    entry: stages.evaluate:run
    needs: [train, split, frames, features, backbone]
    params: [evaluate, train, "backbones.{backbone}", "encoders.{encoder}", data.features, frames.size]
    uses: ["backbones.{backbone}", "encoders.{encoder}.model", "encoders.{encoder}.code", "protocols.{protocol}.model"]
    files: ["data_hashes/{profile}.lock.json"]
    matrix: runs
    estimate: stages.estimates:evaluate_s
    outputs: [run.json, run.mcap]
    collect: ["run.json:runs.jsonl"]

  controls:
    description: sanity-control gaps per (backbone, suite) -- vision, shuffle and wrapper gaps -- from the results rows
    entry: stages.controls:run
    estimate: stages.estimates:controls_s
    needs: [evaluate, fetch]
    outputs: [controls.json]
    publish: [controls.json]

  latency:
    description: batch-1 224x224 forward latency of each candidate encoder (median of latency.iterations), labelled with the device
    entry: stages.latency:run
    estimate: stages.estimates:latency_s
    params: [latency, encoders]
    uses: ["encoders.*.model", "encoders.*.code"]   # it builds whatever the profile lists, rungs included
    outputs: [latency.json]
    publish: [latency.json]

  stats:
    description: tables, rank statistics, bootstrap intervals, figures (from the results rows only)
    entry: stages.stats:run
    estimate: stages.estimates:stats_s
    needs: [evaluate, controls, latency, fetch]
    params: [stats, encoders, backbones]
    uses: ["encoders.*.facts", "encoders.*.display", "backbones.*.display"]
    files: [paper/released.yaml, "data_hashes/{profile}.lock.json"]
    outputs: [stats.json, generated/tab_main.tex, generated/fig_ranking.png, generated/fig_ranking.pdf]
    publish: [stats.json]

  resources:
    description: compute per stage and in total, and a timeline, from the manifests of every node upstream
    entry: stages.resources:run
    estimate: stages.estimates:resources_s
    needs: [evaluate, controls, latency, stats]
    history: true
    outputs: [resources.json, generated/tab_resources.tex, generated/fig_timeline.png, generated/fig_timeline.pdf]
    publish: [resources.json]

  paper:
    description: the LaTeX report built with latexmk from the generated tables and figures
    entry: stages.paper:run
    estimate: stages.estimates:paper_s
    needs: [stats, resources]
    files: [paper/*.tex]
    outputs: [report.pdf]
    publish: [report.pdf]

  browse:
    description: report.html, the report to browse, from the PDF's rows, stats and figures (timings load from last_run.js)
    entry: stages.browse:run
    estimate: stages.estimates:browse_s
    needs: [evaluate, train, controls, stats, fetch]
    # the input lock (each cell's locked commits), the paper's printed control gaps, the page's style and script
    files: ["data_hashes/{profile}.lock.json", paper/released.yaml, "src/graftbench/stats/report_page/*"]
    outputs: [report.html]
    publish: [report.html]
