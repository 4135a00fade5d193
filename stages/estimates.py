"""First-run guesses of how long a node takes (pipeline.yaml `estimate`), for the scheduler (longest
expected path first) and the progress line's time left, before the store has recorded any time.
Once a node ran, its recorded time is used instead.

No stage imports this module, so refining a guess re-keys nothing. The constants are seconds on
one CPU thread, measured on the smoke profile from an empty store (docs/measurements.md, commit
aaed1d4): a GPU or a real-size backbone is a different machine, and the guesses are then only an
order for the first run.
"""

from __future__ import annotations

from graftbench.graft.encoders import model_entry
from graftbench.graft.protocols import protocol
from graftbench.recipe.grid_cache import cacheable
from graftbench.recipe.train import cell_steps

# one frozen forward pass of the encoder per image at 112 px (the feature caches: 744-816 images
# each); SigLIP-B and DINOv2-S re-measured on the tour at 2f35647 (86.1 s and 31.6 s for 744 images)
FORWARD_S = {"siglip_base": 0.115, "dinov2_small": 0.042, "fastvit_sa12": 0.018, "repvit_m1": 0.009}
# a pass inside a train or evaluate cell (shuffled-image, P2) also resizes, permutes and batches
# per step: the tour's shuffled-image cell took 0.131 s per SigLIP-B image against 0.116 cached
ONLINE_FACTOR = 1.13
FORWARD_DEFAULT_S = 0.05
RUNG_S = 0.0005  # a rung's per-image extraction (graft.rungs)
BACKWARD_FACTOR = (
    2.2  # a LoRA step's forward and backward through the encoder, per forward (smoke, 26d30bc: SigLIP-B P2 93-112 s)
)
CACHED_SAMPLE_S = 0.014  # the backbone's forward and backward per training sample, encoder grid cached
VAL_WINDOWS = 85  # the smoke suites have 67-100 validation windows
SHIPPED_BASE_S = 2.0


def _forward_s(encoder: str, params: dict) -> float:
    # a stage declares either the whole `train` block or `train.encoder_input` alone
    side = params.get("train.encoder_input") or params.get("train", {}).get("encoder_input") or 224
    return _per_image_s(encoder) * (side / 112) ** 2


def _per_image_s(encoder: str) -> float:
    """A candidate's measured pass, a planted-information rung's (a colour mask and a small matrix
    product, no network: the calibration profile's 8 feature caches took 0.8-1.7 s each)."""
    if encoder in FORWARD_S:
        return FORWARD_S[encoder]
    try:
        return RUNG_S if model_entry(encoder).is_rung else FORWARD_DEFAULT_S
    except (KeyError, ValueError):  # not a registry entry (a test's toy, a profile's own name)
        return FORWARD_DEFAULT_S


def _cameras(params: dict) -> int:
    return len(params.get("data.features", {}).get("cameras", [None, None]))  # features: both cameras


def _online_s(cell: dict, params: dict, training: bool) -> float:
    """Seconds an online encoder adds per sample (0 when the features stage's cache serves it);
    training a LoRA in it (P2) also back-propagates through it."""
    name = cell.get("protocol", "P1")
    if cacheable(name)[0] or cell.get("encoder") == "native":
        return 0.0
    factor = BACKWARD_FACTOR if training and protocol(name).lora else 1.0
    return _cameras(params) * _forward_s(cell.get("encoder", ""), params) * factor * ONLINE_FACTOR


def backbone_s(cell: dict, params: dict) -> float:
    """A tiny base's native training: about 25 ms per sample; a released base costs nothing here,
    a shipped one (pretrain.shipped) the checks of its training data (about 1 GB hashed) and file."""
    pretrain = params.get(f"backbones.{cell.get('backbone')}", {}).get("pretrain") or {}
    if pretrain.get("shipped"):
        return SHIPPED_BASE_S
    return 1.0 + pretrain.get("steps", 0) * pretrain.get("batch", 8) * 0.025


def features_s(cell: dict, params: dict) -> float:
    """One frozen pass over a suite's window-start frames (about 400 per smoke suite)."""
    return 2.0 + 400 * _cameras(params) * _forward_s(cell.get("encoder", ""), params)


def train_s(cell: dict, params: dict) -> float:
    train = params.get("train", {})
    batch = params.get(f"backbones.{cell.get('backbone')}", {}).get("batch", {})
    steps = cell_steps({"steps": 100, **train}, cell.get("protocol", "P1"))
    samples = steps * batch.get("micro", 8) * batch.get("accumulation", 1)
    return 2.0 + samples * (CACHED_SAMPLE_S + _online_s(cell, params, training=True))


def evaluate_s(cell: dict, params: dict) -> float:
    """The validation windows, ten flow-matching steps each: 1.2-4 s with the cache, 16-25 s online
    (smoke, 26d30bc)."""
    return 2.3 + VAL_WINDOWS * _online_s(cell, params, training=False)


# ---- the stages with one node each (measured on the smoke DAG from an empty store, commit aaed1d4)
GENERATE_FRAME_S = 0.016  # a synthetic frame (two 128 px images) written by lerobot's writer
HUB_SUITE_S = 60.0  # a hub suite: a download and a re-hash, unknowable here; a guess
FRAMES_S = 32.0  # both smoke suites' frame caches (7,000 frames x 2 cameras at 224 px)
LATENCY_BUILD_S = 3.0  # building one random-weight encoder, plus the stage's imports once


def fetch_s(cell: dict, params: dict) -> float:
    """Synthetic suites are generated side by side (one child process each): the longest one."""
    suites = (params.get("data") or {}).get("suites") or {}
    times = [
        GENERATE_FRAME_S * s.get("episodes", 0) * sum(s.get("length", (0, 0))) / 2
        if s.get("kind") == "synthetic"
        else HUB_SUITE_S
        for s in suites.values()
    ]
    return 5.0 + max(times, default=0.0)


def frames_s(cell: dict, params: dict) -> float:
    side = (params.get("frames") or {}).get("size", 224)
    return FRAMES_S * len(params.get("data.features.cameras") or [None, None]) / 2 * (side / 224) ** 2


def split_s(cell: dict, params: dict) -> float:
    return 3.0


def latency_s(cell: dict, params: dict) -> float:
    """`iterations` + `warmup` batch-1 forwards of every candidate encoder at `size`."""
    cfg = params.get("latency") or {}
    runs = cfg.get("iterations", 20) + cfg.get("warmup", 2)
    scale = (cfg.get("size", 224) / 112) ** 2
    names = [e for e in params.get("encoders") or {} if e != "native"]
    return LATENCY_BUILD_S * (1 + len(names)) + sum(runs * _per_image_s(e) * scale for e in names)


def controls_s(cell: dict, params: dict) -> float:
    return 0.5


def stats_s(cell: dict, params: dict) -> float:
    """Tables, the paired bootstrap and six figures (matplotlib's import included)."""
    return 6.0


def resources_s(cell: dict, params: dict) -> float:
    return 1.0


def paper_s(cell: dict, params: dict) -> float:
    """latexmk's passes over the report."""
    return 2.0
