"""The typed schema of a graftbench profile (profiles/*.yaml): pydantic models, checked by
graftbench.engine.schema.

pipeline.yaml names it (`profile_schema: graftbench.profile_schema:Profile`); the engine checks
every profile against it, after `--set` overrides, before anything runs, and keeps the validated
data with every default filled in (so a default left out and written out give the same cache
key). A field without a default is required; `Field(...)` gives its range. Stages read their
declared slice of the typed model (`ctx.cfg`). Kept free of heavy imports: every command loads it.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Positive = Annotated[int, Field(ge=1)]  # a count: steps, sizes, batch sizes, threads
Seed = Annotated[int, Field(ge=0)]  # numpy / torch seeds are non-negative


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---- data ----------------------------------------------------------------------------------
class DataFeatures(_Section):
    """What every suite must provide (checked against each dataset's info.json by `fetch`)."""

    cameras: list[str]
    state_dim: Positive
    action_dim: Positive
    fps: Positive


class HubSuite(_Section):
    """A LeRobotDataset on the hub at a pinned revision (or its copy under `data.source`)."""

    kind: Literal["hub"]
    repo_id: str
    # data_hashes/<name>.json, repository-relative; optional once the profile is locked (the lock
    # holds every file's digest)
    manifest: str | None = None
    revision: str | None = None  # the dataset commit sha; null: the lock's (`graftbench lock`)


class SyntheticSuite(_Section):
    """A suite generated here, deterministically (graftbench.data.synthetic; `fetch` checks the name)."""

    kind: Literal["synthetic"]
    generator: str
    episodes: Annotated[int, Field(ge=2)]  # at least one training and one validation episode
    length: tuple[int, int]  # [shortest, longest] episode, in frames
    image_size: Positive
    seed: Seed
    manifest: str


class Data(_Section):
    features: DataFeatures
    suites: dict[
        str, Annotated[HubSuite | SyntheticSuite, Field(discriminator="kind")]
    ]  # suite name -> how to get it (told apart by `kind`)
    source: str | None = None  # a folder holding <repo_id>/ copies, for machines without hub access


class Split(_Section):
    val_fraction: Annotated[float, Field(gt=0, lt=1)]
    seed: Seed
    chunk: Positive  # action-chunk length T
    window_rule: Literal["full_chunk", "padded"]


class Frames(_Section):
    size: Positive  # the unified square resize of the frame cache


# ---- training ------------------------------------------------------------------------------
class Optimizer(_Section):
    name: Literal["adamw"]  # the recipe is AdamW, with no schedule
    lr: Annotated[float, Field(gt=0)]
    weight_decay: Annotated[float, Field(ge=0)]
    betas: tuple[float, float]
    schedule: Literal["none"]


PrecisionName = Literal["fp32", "bf16", "fp16"]  # graftbench.recipe.precision.PRECISIONS
ProtocolName = Literal[  # graftbench.graft.protocols.PROTOCOLS (tests/graft/test_protocols.py checks)
    "native",
    "native_through_interface",
    "P1",
    "avgpool_ablation",
    "P2",
    "zero_image",
    "shuffled_image",
    "attnpool",
    "perceiver",
]


class Precision(_Section):
    """Autocast per device (recipe.precision); one value instead of the mapping applies to every device."""

    cuda: PrecisionName
    cpu: PrecisionName


class Train(_Section):
    steps: Positive
    steps_by_protocol: dict[ProtocolName, Positive]  # protocol -> its cells' steps, if not `steps`
    optimizer: Optimizer
    lora_rank: Positive
    checkpoint_every: Positive
    precision: Precision | PrecisionName
    normalisation: Literal["unified", "official"]
    encoder_input: Positive  # candidate encoders' input side, in pixels
    threads: Positive


class Batch(_Section):
    micro: Positive
    accumulation: Positive  # effective batch = micro x accumulation


class Pretrain(_Section):
    """Native training of a tiny random-weight variant before the study freezes it."""

    steps: Positive
    lr: Annotated[float, Field(gt=0)]
    batch: Positive
    seed: Seed
    weight_decay: Annotated[float, Field(ge=0)] = 0.0
    checkpoint_every: Positive | None = None  # resume points for a long base training
    # bases/manifest.json: the bases this recipe trains, committed (stages/backbone.py checks recipe,
    # training data and sha256, and trains nothing); null: train them here (docs/tour.md)
    shipped: str | None = None


ComputeDtype = Literal["bf16", "fp32"]  # graftbench.backbones.loading.COMPUTE_DTYPES


class Backbone(_Section):
    variant: str  # "tiny", a hub id (lerobot/smolvla_base) or a local folder
    batch: Batch
    pool_grid: Positive  # image tokens per camera = pool_grid^2
    # the dtype the frozen weights are held in on CUDA, cast once at load (bf16: lerobot's own bf16
    # layout of the policy); on other devices train.precision's (recipe.precision.compute_dtype).
    # Frozen: freeze.yaml cuda_dtype
    cuda_dtype: ComputeDtype
    pretrain: Pretrain | None = None  # null: the released checkpoint is the frozen base
    # keep the first N layers of a released checkpoint's language model and expert (pi0.5 only): a
    # rehearsal deviation on CPU, declared in the profile; left out (null): the checkpoint's depth
    layers: Positive | None = None


class Encoder(_Section):
    pretrained: bool
    # timm's full pretrained tag, `<architecture>.<tag>` (`vit_base_patch16_siglip_224.webli`): which
    # weights (and pretrained config) the registry's architecture loads, never timm's default tag;
    # a frozen constant for the study's candidates (freeze.yaml encoder_weights); null for `native`
    pretrained_tag: str | None = None
    weights_file: str | None = None  # local weights instead of the hub's
    weights_sha256: str | None = None


# ---- the other stages ----------------------------------------------------------------------
class Features(_Section):
    batch_size: Positive
    threads: Positive


class Evaluate(_Section):
    sampling_seed: Seed
    control_seed: Seed
    batch_size: Positive


class Latency(_Section):
    size: Positive
    iterations: Positive
    warmup: Annotated[int, Field(ge=0)]
    threads: Positive


class Bootstrap(_Section):
    resamples: Positive
    seed: Seed


class Calibration(_Section):
    """A planted encoder order (graftbench.stats.calibration): per suite, tiers best first."""

    planted: dict[str, list[list[str]]]  # suite -> tiers of encoders; a tier's members are close together
    # a tier's members count as close within this share of the cell's span of seed means
    close_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.25


class Stats(_Section):
    bootstrap: Bootstrap
    calibration: Calibration | None = None  # the calibration profile's planted order; null elsewhere
    # the command that runs the registered cells this profile leaves out (the tour's: make smoke);
    # the report's first page names it next to what is left out
    rest: str | None = None


# ---- where it runs -------------------------------------------------------------------------
class LocalExecutor(_Section):
    workers: Positive | None = None  # null: one per visible GPU, else 1


class SlurmExecutor(_Section):
    partition: str | None = None
    gpus_per_node: Annotated[int, Field(ge=0)] | None = None
    cpus_per_task: Positive | None = None
    mem_gb: Positive | None = None
    timeout_min: Positive | None = None
    array_parallelism: Positive | None = None


class Executor(_Section):
    local: LocalExecutor | None = None
    slurm: SlurmExecutor | None = None
    # true: the profile needs a CUDA GPU; `graftbench run` then runs `graftbench doctor`'s checks
    # first and refuses in one line when one fails (graftbench.doctor.preflight)
    require_cuda: bool = False


# ---- the profile ---------------------------------------------------------------------------
class Profile(_Section):
    name: str
    data: Data
    split: Split
    frames: Frames
    train: Train
    backbones: dict[str, Backbone]  # backbone name -> its settings
    encoders: dict[str, Encoder]  # encoder name -> its weights ("native": the backbone's own)
    features: Features
    evaluate: Evaluate
    latency: Latency
    stats: Stats
    matrix: dict[str, list[dict[str, Any]]]  # matrix name -> blocks of axis -> value(s); checked by the engine
    description: str = ""
    executor: Executor = Field(default_factory=Executor)
    freeze_overrides: dict[str, str] = Field(default_factory=dict)  # frozen constant -> why this profile deviates
    exploratory: str | None = None  # why this profile's cells lie outside freeze.yaml (it always runs --exploratory)
