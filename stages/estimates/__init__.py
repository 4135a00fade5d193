"""First-run guesses of what a node does (pipeline.yaml `estimate`), for the scheduler (longest
expected path first) and the progress line's time left, before the store has recorded any time.
Once a node ran, its recorded time is used instead.

Each function is `fn(cell, cfg) -> Work` (graftbench.engine.speed): `cell` is the node's typed
matrix cell (graftbench.records: Cell, BaseCell, FeaturesCell) or None, `cfg` the typed profile
(graftbench.profile_schema.Profile: attribute access, every default filled in). A `Work` is how
much of each generic kind of work the node does at the profile's sizes -- GFLOP of matrix products
and of convolutions from the models' widths, depths and token counts, GB of memory traffic from
the frames and checkpoints it moves, interpreter work -- and the engine divides it by this
machine's probed speed of each kind (engine/speed.py). So the guesses follow the machine (a 2.4x
slower matmul is 2.4x more seconds) and the profile (real-size models, 2 steps instead of 100,
five-episode stand-in suites), not the machine and profile they were first measured on. A
`Work` also says what the node occupies while it runs (its threads, child processes side by side)
and what a worker process does once for whichever of its nodes needs it first
(`first_in_process`: timm's import, a released checkpoint's sha256, which the process memoises).

The constants below are the measured part: how much of the probe's peak each kind of node work
reaches, and the interpreter work per step, batch or image of the tiny models (which do almost no
arithmetic: kernel launches, collation, lerobot's pre- and post-processing). They are seconds
measured on the idle development machine (docs/history/measurements-log.md) written as work with
that machine's probe readings, REFERENCE, which the progress line's first line prints beside this
machine's; the real-size decoder's efficiency is fitted on SmolVLA at real size and the issue's
pi0.5 training time. How well they predict: docs/progress.md (bench/eta_replay.py).

No stage imports this module, so refining a guess re-keys nothing.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

from graftbench.engine.speed import Work
from graftbench.graft.encoders import model_entry
from graftbench.graft.protocols import protocol
from graftbench.recipe.grid_cache import cacheable
from graftbench.recipe.train import cell_steps

from .architectures import ENCODERS, ConvNet, Policy, policy

ROOT = Path(__file__).resolve().parents[2]

# what the development machine's probe read when the constants below were fitted (engine/speed.py)
REFERENCE = {"matmul": 92.0, "matmul_bf16": 3.0, "conv": 87.0, "copy": 17.0, "python": 53.0}


# ---- what the measured constants are -------------------------------------------------------------
# Measured on the development machine when it was idle (docs/history/measurements-log.md), whose
# probe reads REFERENCE: each is written as seconds there, times that kind's speed there (`_py`:
# interpreter seconds as Mop of the python probe, `_gb`: memory-bound seconds as GB).
def _py(seconds: float) -> float:
    return seconds * REFERENCE["python"]


def _gb(seconds: float) -> float:
    return seconds * REFERENCE["copy"]


# The share of the probe's peak that each kind of model work reaches, with the FLOPs counted above:
VIT_EFFICIENCY = 0.8  # SigLIP-B: 0.115 s an image at 112 px (8.5 GFLOP), DINOv2-S 0.042 s (2.8 GFLOP)
CONV_EFFICIENCY = 0.42  # FastViT-SA12 0.018 s, RepViT-M1 0.009 s an image at 112 px
# a real-size decoder stack, per backbone: above 1 where the count above includes padded prompt
# tokens and a full input gradient that lerobot's frozen stack partly skips. SmolVLA's fitted at
# real size (bench/train_step.py: 2.30 s a micro-batch of 2, one thread); pi0.5's on the
# rehearsal's P1 training (bench/eta_runs/rehearsal-idle.json: 66.5 s a cell, 2 steps at 30.2 s,
# 2 threads, 95 GFLOP/s; the run: about 59 s on an 89 GFLOP/s machine). A released
# policy's native vision tower is a ViT: VIT_EFFICIENCY (at 1.3 the native cells ran 1.2-1.4x
# their estimates there)
LM_EFFICIENCY = 1.3
LM_EFFICIENCY_OF = {"pi05": 1.05}
BACKWARD = 1.0  # the input gradient through a frozen stack costs about its forward
LORA_BACKWARD = 1.2  # through the encoder with its LoRA (P2: 2.2 forwards in all, smoke 26d30bc)
# The tiny models' interpreter work (their arithmetic is counted above), refitted per backbone on
# the cached cells of the idle tour, smoke and calibration recordings (bench/eta_runs, 8-34 cells a
# group): pi0.5's trainings took 15.6-15.9 s a cell on the tour and smoke and SmolVLA's 12.9-13.3,
# where one estimate of 13.6 held both (pi0.5's micro-batches are 4x smaller, 4x as many); their
# evaluations 2.2-2.5 and 2.8-2.9 s (calibration, 3x the windows: 4.2 and 5.5) against 3.0 and 4.9
# for both: a tiny evaluation's build and cache opening, and each backbone's share of the
# per-window work
STEP_MOP = {"smolvla": _py(0.033), "pi05": _py(0.0105)}  # a micro-batch's forward, backward, optimizer
SAMPLE_MOP = _py(0.0064)  # collating one window (cache rows, actions, the tokenizer)
EVAL_BATCH_MOP = _py(0.01)  # a batch of validation windows, beyond its arithmetic
EVAL_NODE_MOP = _py(1.5)
EVAL_WINDOW_SHARE = {"smolvla": 1.4, "pi05": 0.83}
PRETRAIN_SAMPLE_MOP = _py(0.025)  # a tiny base's native training: 0.025 s a sample
ONLINE_IMAGE_MOP = _py(0.016)  # resizing, permuting and batching an image for an online pass (1.13 cached passes)
NODE_MOP = _py(2.0)  # a node's imports, opening the frame cache, building a tiny policy
# building timm encoders: timm's import and registry once per worker process (2.35 s on a cold
# one, `Work.first_in_process`), then the weights' random initialisation, 13-15 ns a parameter on
# one thread for each of the four candidates (SigLIP-B 1.23 s for 93M, RepViT-M1 0.07 s for 4.7M)
TIMM_IMPORT_MOP = _py(2.35)
INIT_MOP_PER_PARAM = _py(14e-9)
# a planted-information rung's image (a colour mask and a small product, graft.rungs) and the
# features stage's batching and writing of any image: the calibration's 8 rung caches of 2,304
# images took 0.8-1.7 s each
RUNG_IMAGE_MOP = _py(0.0003)
CACHED_IMAGE_MOP = _py(0.0001)
# moving a real checkpoint into a built policy (safetensors' reads of the held tensors, dtype casts,
# lerobot's checks): GB of memory traffic per GB of fp32 parameters. pi0.5 at 2 layers: 2.3-3.3 s
# (`backbone_load.load_s` in the rehearsal-idle run's manifests; 13.1 s before meta-device loading)
LOAD_TRAFFIC = _gb(2.8) / (4 * 1.24)
FETCH_FRAME_MOP = _py(0.016)  # a synthetic frame (two 128 px images) drawn and written by lerobot's writer
# a frame decoded, resized to frames.size and written to the cache, per camera: the tour's frames
# node used 43 s of CPU in both recorded runs (bench/eta_runs/) for 7,040 frames x 2 cameras
FRAME_DECODE_MOP = _py(0.0026)
HASH_SHARE = 1 / 16  # sha256 runs at about 1/16 of a memory copy
PROCESS_S = 2.0  # a child process started and its imports (fixed: no faster machine helps much)
FLOW_STEPS = 10  # the policies' flow-matching steps per sampled chunk (SmolVLA num_steps, pi0.5 num_inference_steps)


def encoder_work(encoder: str, side: int, images: float) -> Work:
    """`images` frozen forward passes of a candidate encoder (or of a planted-information rung)."""
    arch = ENCODERS.get(encoder)
    if arch is None:
        if _is_rung(encoder):
            return Work(python=images * RUNG_IMAGE_MOP)
        arch = ENCODERS["dinov2_small"]  # a registry entry of unknown widths: a small ViT
    if isinstance(arch, ConvNet):
        return Work(conv=images * arch.gflop(side) / CONV_EFFICIENCY)
    return Work(matmul=images * arch.gflop(side) / VIT_EFFICIENCY)


def _builds(encoder: str) -> Work:
    """Building a timm encoder: its random initialisation by its parameters (pretrained weights
    loaded over it are not counted), timm's import once per worker process. A planted-information
    rung builds no network."""
    arch = ENCODERS.get(encoder)
    if arch is None:
        if _is_rung(encoder):
            return Work()
        arch = ENCODERS["dinov2_small"]  # a registry entry of unknown widths: a small ViT
    return Work(python=arch.params() * INIT_MOP_PER_PARAM) + _timm_import()


def _is_rung(encoder: str) -> bool:
    try:
        return model_entry(encoder).is_rung
    except (KeyError, ValueError):  # not a registry entry (a test's toy, a profile's own name)
        return False


# ---- the data's sizes ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Suite:
    episodes: int
    frames: int  # every frame of every episode
    starts: int  # window starts of every episode (split.window_rule)
    val_starts: int  # the validation episodes' window starts


def suite_size(name: str, cfg) -> Suite:
    """A suite's size: a synthetic one's from its profile entry; a hub one's from the profile's
    input lock (a stand-in's from the stand-in writer, a real one's from its data files' bytes)."""
    spec = cfg.data.suites[name]
    if spec.kind == "synthetic":
        episodes, mean_length = spec.episodes, sum(spec.length) / 2
    else:
        episodes, mean_length = _hub_size(spec.repo_id, cfg.name)
    chunk = cfg.split.chunk
    per_episode = max(mean_length - chunk + 1, 0) if cfg.split.window_rule == "full_chunk" else mean_length
    val_episodes = max(1, round(episodes * cfg.split.val_fraction))
    return Suite(
        episodes, round(episodes * mean_length), round(episodes * per_episode), round(val_episodes * per_episode)
    )


# LIBERO-spatial's size (README: 52,970 frames in 432 episodes): what a hub suite is taken to be
# when the profile's lock does not say
HUB_EPISODES, HUB_EPISODE_LENGTH = 432, 122.6
HUB_BYTES_PER_FRAME = 6_000  # a lerobot/libero_*_image parquet row: two 256 px PNG frames and the vectors


def _hub_size(repo_id: str, profile: str) -> tuple[int, float]:
    entry = _lock(profile).get("inputs", {}).get(repo_id)
    if entry is None:
        return HUB_EPISODES, HUB_EPISODE_LENGTH
    if entry.get("standin"):
        from graftbench.standins import DATASETS

        spec = DATASETS.get(repo_id)
        if spec is not None:
            return spec["episodes"], sum(spec["length"]) / 2
    data = sum(f.get("size", 0) for path, f in entry.get("files", {}).items() if path.startswith("data/"))
    return max(1, round(data / HUB_BYTES_PER_FRAME / HUB_EPISODE_LENGTH)), HUB_EPISODE_LENGTH


@functools.lru_cache(maxsize=8)
def _lock(profile: str) -> dict:
    """The profile's input lock (data_hashes/<profile>.lock.json), {} when it has none."""
    try:
        return json.loads((ROOT / "data_hashes" / f"{profile}.lock.json").read_text())
    except (OSError, ValueError):
        return {}


def _lock_gb(repo_id: str, profile: str, suffix: str = "") -> float:
    entry = _lock(profile).get("inputs", {}).get(repo_id) or {}
    return sum(f.get("size", 0) for path, f in entry.get("files", {}).items() if path.endswith(suffix)) / 1e9


# ---- the stages ---------------------------------------------------------------------------------
def fetch_s(cell, cfg) -> Work:
    """Synthetic suites are generated side by side, one child process each on a core of its own
    (`side_by_side`): the longest one; a hub suite's files are re-hashed from the local copy
    (their bytes from the lock)."""
    each = []
    for spec in cfg.data.suites.values():
        if spec.kind == "synthetic":
            frames = spec.episodes * sum(spec.length) / 2
            each.append(Work(python=frames * FETCH_FRAME_MOP * (spec.image_size / 128) ** 2))
        else:
            each.append(Work(copy=_lock_gb(spec.repo_id, cfg.name) / HASH_SHARE, python=NODE_MOP / 2))
    longest = max(each, key=lambda w: w.python + 20 * w.copy, default=Work())
    children = sum(spec.kind == "synthetic" for spec in cfg.data.suites.values())
    started = Work(fixed_s=PROCESS_S + 3.0) if children else Work()  # a child's start and lerobot's writer
    return (longest + started).side_by_side(children)


def split_s(cell, cfg) -> Work:
    """Window starts and normalisation statistics of every suite: 0.3-0.8 s in every recording."""
    return Work(python=_py(0.6))


def frames_s(cell, cfg) -> Work:
    """Every frame of every suite, per camera, decoded and resized into the memory-mapped cache."""
    frames = sum(suite_size(name, cfg).frames for name in cfg.data.suites)
    images = frames * len(cfg.data.features.cameras)
    pixels = (cfg.frames.size / 224) ** 2
    return Work(python=NODE_MOP + images * FRAME_DECODE_MOP * pixels, copy=images * 224 * 224 * 3 * 4 * pixels / 1e9)


def features_s(cell, cfg) -> Work:
    """One frozen pass of the cell's encoder over its suite's window-start frames, both cameras."""
    images = suite_size(cell.suite, cfg).starts * len(cfg.data.features.cameras)
    work = encoder_work(cell.encoder, cfg.train.encoder_input, images) + _builds(cell.encoder)
    return (work + Work(python=NODE_MOP / 4 + images * CACHED_IMAGE_MOP)).on(cfg.features.threads)


def backbone_s(cell, cfg) -> Work:
    """A tiny base's native training (pretrain); a shipped one, the checks of its training data and
    file; a released one, its checkpoint hashed against the lock."""
    pretrain = cfg.backbones[cell.backbone].pretrain
    if pretrain is None:
        return Work(python=NODE_MOP / 4) + _checkpoint_hash(cell.backbone, cfg)
    if pretrain.shipped:  # the training data's digest and the file's sha256: 0.8-0.9 s in the tour
        return Work(python=_py(0.9))
    return Work(python=NODE_MOP + pretrain.steps * pretrain.batch * PRETRAIN_SAMPLE_MOP)


def _prefix(p: Policy, cell, cfg, native: bool) -> int:
    """Tokens of the prefix: every camera's image tokens (the native connector's, or the interface's
    pool_grid^2), then the language (and state) tokens."""
    grid = cfg.backbones[cell.backbone].pool_grid
    return len(cfg.data.features.cameras) * (p.native_tokens if native else grid * grid) + p.text_tokens


def _checkpoint_hash(backbone: str, cfg) -> Work:
    """A locked checkpoint's files checked against the lock: once per worker process, which
    memoises the digests (graftbench.remote), by the first of its nodes that opens it."""
    variant = cfg.backbones[backbone].variant
    gb = _lock_gb(variant, cfg.name, ".safetensors")
    return Work().first_in_process(f"sha256 {variant}", Work(copy=gb / HASH_SHARE)) if gb else Work()


def _timm_import() -> Work:
    return Work().first_in_process("import timm", Work(python=TIMM_IMPORT_MOP))


def _load_work(p: Policy, backbone: str, cfg) -> Work:
    """Building the policy: a tiny one's imports and allocation; a released one's checkpoint moved
    in (and hashed, if no node of this process did)."""
    if not p.real:
        return Work(python=NODE_MOP)
    # building lerobot's policy around the checkpoint: 2.7-3.9 s beyond the arithmetic and the load
    # in the rehearsal-idle run's cached evaluations of either backbone (a warm worker's)
    return Work(python=NODE_MOP * 1.5, copy=p.params() * 4 / 1e9 * LOAD_TRAFFIC) + _checkpoint_hash(backbone, cfg)


def _arithmetic(gflop: float, p: Policy, cfg, backbone: str, tower: float = 0.0) -> Work:
    """The policy's matrix products -- `gflop` of its decoder stacks and `tower` of its native
    vision tower -- in the cell's CPU precision (train.precision: one name, or one per device)."""
    prec = cfg.train.precision
    name = prec if isinstance(prec, str) else prec.cpu
    gflop = (
        gflop / (LM_EFFICIENCY_OF.get(backbone, LM_EFFICIENCY) if p.real else VIT_EFFICIENCY) + tower / VIT_EFFICIENCY
    )
    return Work(matmul_bf16=gflop) if name in ("bf16", "fp16") else Work(matmul=gflop)


def train_s(cell, cfg) -> Work:
    """`steps` optimizer steps of micro x accumulation windows: the backbone's forward and the
    input gradient through it to the trained part (the connector, the projector or the pooling
    head); an encoder that the feature cache cannot serve (P2, shuffled-image) runs online, with
    its LoRA's backward under P2."""
    p = policy(cell.backbone, cfg)
    batch = cfg.backbones[cell.backbone].batch
    micro_batches = cell_steps(cfg.train, cell.protocol) * batch.accumulation
    samples = micro_batches * batch.micro
    proto = protocol(cell.protocol)
    native = proto.vision != "encoder"
    prefix, chunk = _prefix(p, cell, cfg, native), cfg.split.chunk
    stack = p.lm.gflop(prefix) + p.expert.gflop(chunk, prefix + chunk)
    # the native connector trains behind the native tower (vision: native): no gradient into the
    # tower; native_tower's tokens pass the fixed interface, whose head trains: none either
    tower = len(cfg.data.features.cameras) * p.tower.gflop(p.tower_side) if native else 0.0
    work = _load_work(p, cell.backbone, cfg) + Work(
        python=micro_batches * STEP_MOP[cell.backbone] + samples * SAMPLE_MOP
    )
    work = work + _arithmetic(samples * stack * (1 + BACKWARD), p, cfg, cell.backbone, tower=samples * tower)
    if not native and not cacheable(cell.protocol)[0]:
        images = samples * len(cfg.data.features.cameras)
        online = encoder_work(cell.encoder, cfg.train.encoder_input, images)
        work = work + online * ((1 + LORA_BACKWARD) if proto.lora else 1.0) + Work(python=images * ONLINE_IMAGE_MOP)
        work = work + _builds(cell.encoder)
    return work.on(cfg.train.threads)


def evaluate_s(cell, cfg) -> Work:
    """The validation windows in batches of `evaluate.batch_size`, `FLOW_STEPS` flow-matching steps
    each: the prefix once, the expert at every step; an online encoder once per window and camera."""
    p = policy(cell.backbone, cfg)
    windows = suite_size(cell.suite, cfg).val_starts
    batches = -(-windows // cfg.evaluate.batch_size)
    proto = protocol(cell.protocol)
    native = proto.vision != "encoder"
    cameras = len(cfg.data.features.cameras)
    prefix, chunk = _prefix(p, cell, cfg, native), cfg.split.chunk
    per_window = p.lm.gflop(prefix) + FLOW_STEPS * p.expert.gflop(chunk, prefix + chunk)
    tower = cameras * p.tower.gflop(p.tower_side) if native else 0.0
    loop = Work(python=batches * EVAL_BATCH_MOP + windows * SAMPLE_MOP)
    if p.real:
        work = _load_work(p, cell.backbone, cfg) + loop
    else:
        work = Work(python=EVAL_NODE_MOP) + loop * EVAL_WINDOW_SHARE.get(cell.backbone, 1.0)
    work = work + _arithmetic(windows * per_window, p, cfg, cell.backbone, tower=windows * tower)
    if not native and not cacheable(cell.protocol)[0]:
        images = windows * cameras
        online = encoder_work(cell.encoder, cfg.train.encoder_input, images) + _builds(cell.encoder)
        work = work + online + Work(python=images * ONLINE_IMAGE_MOP)
    return work.on(cfg.train.threads)


def latency_s(cell, cfg) -> Work:
    """`iterations` + `warmup` batch-1 forwards of every candidate encoder at `size`, each encoder
    built first with random weights (timm's import: once per worker process)."""
    lat = cfg.latency
    names = [e for e in cfg.encoders if e != "native"]
    work = Work(python=NODE_MOP / 4)
    for name in names:
        work = work + _builds(name) + encoder_work(name, lat.size, lat.iterations + lat.warmup)
    return work.on(lat.threads)


def controls_s(cell, cfg) -> Work:
    return Work(python=_py(0.5))


def stats_s(cell, cfg) -> Work:
    """Tables, the paired bootstrap and six figures (matplotlib's import included): 6 s with 1,000
    resamples."""
    return Work(python=_py(5.0 + cfg.stats.bootstrap.resamples * 0.001))


def resources_s(cell, cfg) -> Work:
    return Work(python=_py(1.0))


def paper_s(cell, cfg) -> Work:
    """latexmk's passes over the report (a child process: its own start is most of it): 2 s."""
    return Work(python=_py(1.0), fixed_s=1.0)


def browse_s(cell, cfg) -> Work:
    """The report page (stages/browse.py): a few MCAP windows and SVG plots per cell, the figures inlined."""
    return Work(python=_py(0.4), fixed_s=0.3)
