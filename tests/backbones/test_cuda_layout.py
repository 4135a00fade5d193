"""The CUDA layout on the CPU: every protocol of both backbones held as a CUDA run holds it.

On CUDA the study holds each backbone's frozen weights in bf16 as lerobot holds them
(`cuda_dtype: bf16`), keeps what a protocol trains in fp32, and runs every forward under bf16
autocast (backbones.base.Built). CPU autocast supports bf16, so the same layout runs here: a few
optimizer steps of the recipe's loop, `token_grid`, evaluation's sampling, latency's forward, a
zero-image grid, and an exported policy's `select_action`. Before the layout rule, SmolVLA's
native cell failed in `token_grid` ("expected m1 and m2 to have the same dtype"): the bf16 tower's
output met the fp32 connector outside autocast.

Random weights, tiny variants, small frames: this checks that each path runs and holds the
layout, not what it computes.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
import torch

from graftbench.backbones import build
from graftbench.backbones.features import Features
from graftbench.recipe import grid_cache
from graftbench.recipe.cell import CellData
from graftbench.recipe.evaluate import evaluate
from graftbench.recipe.train import Recipe, fit
from tests.backbones.test_graft import NORM_STATS
from tests.conftest import pinned_tag

CAMERAS = ("observation.images.image", "observation.images.wrist_image")
CHUNK = 10
FRAMES = 12
FEATURES = Features(CAMERAS, state_dim=8, action_dim=7, chunk=CHUNK, image_size=32)
ENCODER_INPUT = 112  # the encoders see 112 px (train.encoder_input), as in the smoke profile: a quarter of 224's cost

# every protocol of both backbones, each encoder at least once (the cheap ones where any would do)
CASES = [
    (backbone, protocol, encoder)
    for backbone, pairs in {
        "smolvla": [
            ("native", "native"),
            ("native_through_interface", "native"),
            ("P1", "dinov2_small"),
            ("P2", "fastvit_sa12"),
            ("zero_image", "repvit_m1"),
            ("shuffled_image", "repvit_m1"),
            ("attnpool", "repvit_m1"),
            ("perceiver", "repvit_m1"),
            ("avgpool_ablation", "fastvit_sa12"),
        ],
        "pi05": [
            ("native", "native"),
            ("native_through_interface", "native"),
            ("P1", "siglip_base"),
            ("P2", "repvit_m1"),
            ("zero_image", "fastvit_sa12"),
            ("shuffled_image", "dinov2_small"),
            ("attnpool", "repvit_m1"),
            ("perceiver", "fastvit_sa12"),
            ("avgpool_ablation", "repvit_m1"),
        ],
    }.items()
    for protocol, encoder in pairs
]


def _data() -> CellData:
    """A one-episode frame cache of FRAMES small frames, in the FrameCache's attributes."""
    rng = np.random.default_rng(0)
    cache = types.SimpleNamespace(
        images={cam: rng.integers(0, 256, (FRAMES, 32, 32, 3), dtype=np.uint8) for cam in CAMERAS},
        state=rng.uniform(-1, 1, (FRAMES, 8)).astype(np.float32),
        action=rng.uniform(-1, 1, (FRAMES, 7)).astype(np.float32),
        episodes=[{"episode_index": 0, "to": FRAMES}],
        episode_index=np.zeros(FRAMES, dtype=np.int64),
        task_index=np.zeros(FRAMES, dtype=np.int64),
        tasks=["pick up the block and place it in the tray"],
    )
    return CellData(cache, np.arange(0, 4), np.arange(4, 6), NORM_STATS, CHUNK)


def _spec(protocol: str, encoder: str, backbone: str) -> dict:
    spec = {"protocol": protocol, "encoder": encoder, "grid": 8, "seed": 0}
    if encoder != "native":
        spec.update(pretrained_tag=pinned_tag(encoder), input_size=ENCODER_INPUT)
    return spec


def _held(built) -> tuple[set, set]:
    """The dtypes of the frozen parameters and of the trained ones."""
    params = list(built.policy.parameters())
    return {p.dtype for p in params if not p.requires_grad}, {p.dtype for p in params if p.requires_grad}


def _grids(built, protocol: str, data: CellData):
    """What the train stage gives the loop for this protocol: a zero-image grid, cached grids of
    the encoder (as the features stage writes them: recipe.grid_cache), or None (online)."""
    ok, _ = grid_cache.cacheable(protocol)
    if not ok:
        return None
    if built.vision.spec.image_control == "zero":
        return grid_cache.ConstantGrid(built, FEATURES.image_size, len(CAMERAS))
    return _InMemoryGrids(built, data)


class _InMemoryGrids:
    """GridCache's lookup over grids computed here by grid_cache.compute's own encoder pass."""

    def __init__(self, built, data: CellData):
        import tempfile
        from pathlib import Path

        self.folder = Path(tempfile.mkdtemp(prefix="grids-"))
        frames = np.unique(np.concatenate([data.train, data.val]))
        grid_cache.compute(built.vision, data.cache, frames, self.folder, 4, autocast=built.autocast)
        self.cache = grid_cache.GridCache(self.folder)

    def per_camera(self, frames):
        return self.cache.per_camera(frames)


@pytest.mark.parametrize(("backbone", "protocol", "encoder"), CASES, ids=[f"{b}-{p}-{e}" for b, p, e in CASES])
def test_every_protocol_runs_in_the_bf16_layout(backbone, protocol, encoder):
    torch.manual_seed(0)
    built = build(backbone, "tiny", _spec(protocol, encoder, backbone), FEATURES, NORM_STATS, compute_dtype="bf16")
    assert (built.compute_dtype, built.precision) == ("bf16", "bf16")
    frozen, trained = _held(built)
    assert torch.bfloat16 in frozen and trained == {torch.float32}, (frozen, trained)

    data = _data()
    grids = _grids(built, protocol, data)
    recipe = Recipe(steps=2, lr=1e-4, micro=1, accumulation=2, precision=built.precision)
    fitted = fit(
        built.policy, built.preprocessor, data.windows("train"), recipe, "cpu", vision=built.vision, grids=grids
    )
    assert len(fitted.losses) == 2 and all(np.isfinite(fitted.losses))
    assert _held(built)[1] == {torch.float32}  # AdamW stepped the fp32 master weights

    width = built.policy.adapter.width(built.policy)
    assert built.token_grid() == f"64x{width}"

    metrics, predictions = evaluate(built, data, grids, sampling_seed=0, control_seed=0, batch_size=2)
    assert metrics["n_windows"] == 2 and np.isfinite(metrics["val_mse"])
    assert len(predictions) == 2 and len(predictions[0]["pred"]) == CHUNK

    built.policy.reset()
    batch = built.preprocessor(_frame(data))
    with torch.no_grad(), built.autocast():
        action = built.policy.select_action({k: v for k, v in batch.items() if k != "action"})
    assert action.shape[-1] >= 7 and torch.isfinite(action.float()).all()

    if encoder != "native":  # latency's forward: the encoder alone, under the CUDA precision
        from stages.latency import measure

        assert measure(built.vision.encoder, "cpu", ENCODER_INPUT, iterations=1, warmup=0, precision="bf16") > 0


def _frame(data: CellData) -> dict:
    """One validation window as a batch of one (what select_action is given after the preprocessor)."""
    from graftbench.recipe.cell import collate

    return collate([data.windows("val")[0]])


@pytest.mark.parametrize("backbone", ["smolvla", "pi05"])
def test_an_exported_policy_runs_select_action_in_the_bf16_layout(backbone):
    """lerobot's route for an exported cell (plugins/lerobot_policy_graftbench) with the study's
    CUDA layout asked for in its config: built bf16, every call under bf16 autocast."""
    from lerobot_policy_graftbench import GraftbenchConfig, GraftbenchPolicy

    inputs, outputs = FEATURES.policy_features()
    config = GraftbenchConfig(
        backbone=backbone,
        variant="tiny",
        graft={"protocol": "native", "encoder": "native", "grid": 8},
        chunk_size=CHUNK,
        n_action_steps=CHUNK,
        input_features=inputs,
        output_features=outputs,
        device="cpu",
        compute_dtype="bf16",
        precision="bf16",
    )
    policy = GraftbenchPolicy(config, norm_stats=NORM_STATS)
    pre, _ = policy.graftbench_processors
    assert torch.bfloat16 in {p.dtype for p in policy.parameters()}
    batch = pre(_frame(_data()))
    with torch.no_grad():
        action = policy.select_action({k: v for k, v in batch.items() if k != "action"})
    assert torch.isfinite(action.float()).all()


def test_a_bf16_layout_without_bf16_autocast_is_refused_in_the_exported_config():
    from lerobot_policy_graftbench import GraftbenchConfig

    inputs, outputs = FEATURES.policy_features()
    with pytest.raises(ValueError, match="compute_dtype bf16 needs precision bf16"):
        GraftbenchConfig(input_features=inputs, output_features=outputs, compute_dtype="bf16", precision="fp32")
