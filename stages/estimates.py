"""First-run guesses of how long a node takes (pipeline.yaml `estimate`), for the scheduler (longest
expected path first) and the progress line's time left, before the store has recorded any time.
Once a node ran, its recorded time is used instead.

No stage imports this module, so refining a guess re-keys nothing. The constants are seconds on
one CPU thread, measured on the smoke profile from an empty store (docs/measurements.md, commit
aaed1d4): a GPU or a real-size backbone is a different machine, and the guesses are then only an
order for the first run.
"""

from __future__ import annotations

from graftbench.graft.protocols import protocol
from graftbench.recipe.grid_cache import cacheable
from graftbench.recipe.train import cell_steps

# one frozen forward pass of the encoder per image at 112 px (the feature caches: 816 images each)
FORWARD_S = {"siglip_base": 0.10, "dinov2_small": 0.037, "fastvit_sa12": 0.018, "repvit_m1": 0.009}
FORWARD_DEFAULT_S = 0.05
BACKWARD_FACTOR = 3.0  # a LoRA step's forward and backward through the encoder, per forward
CACHED_SAMPLE_S = 0.014  # the backbone's forward and backward per training sample, encoder grid cached
VAL_WINDOWS = 100  # the smoke suites have 67-100 validation windows


def _forward_s(encoder: str, params: dict) -> float:
    # a stage declares either the whole `train` block or `train.encoder_input` alone
    side = params.get("train.encoder_input") or params.get("train", {}).get("encoder_input") or 224
    return FORWARD_S.get(encoder, FORWARD_DEFAULT_S) * (side / 112) ** 2


def _cameras(params: dict) -> int:
    return len(params.get("data.features", {}).get("cameras", [None, None]))  # features: both cameras


def _online_s(cell: dict, params: dict, training: bool) -> float:
    """Seconds an online encoder adds per sample (0 when the features stage's cache serves it);
    training a LoRA in it (P2) also back-propagates through it."""
    name = cell.get("protocol", "P1")
    if cacheable(name)[0] or cell.get("encoder") == "native":
        return 0.0
    factor = BACKWARD_FACTOR if training and protocol(name).lora else 1.0
    return _cameras(params) * _forward_s(cell.get("encoder", ""), params) * factor


def backbone_s(cell: dict, params: dict) -> float:
    """A tiny base's native training: about 25 ms per sample; a released base costs nothing here."""
    pretrain = params.get(f"backbones.{cell.get('backbone')}", {}).get("pretrain") or {}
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
    """The validation windows, ten flow-matching steps each: 1-4 s with the cache, up to 30 s online."""
    return 3.0 + VAL_WINDOWS * _online_s(cell, params, training=False) * 1.2
