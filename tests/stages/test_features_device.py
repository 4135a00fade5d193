"""The features stage runs its encoder on the cell's device, not where the encoder was built.

No GPU here, so the cell's device is the meta device: shapes only, no values, and any tensor op
that a stage runs on the CPU instead shows up in a dispatch mode that records the device of every
heavy op (convolutions, matmuls, attention). Only the one copy per batch back to the host is
replaced (a meta tensor has no bytes to copy)."""

from __future__ import annotations

import types

import numpy as np
import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import stages.features as features_stage
from graftbench.profile_schema import Precision
from graftbench.recipe import grid_cache
from graftbench.records import FeaturesCell
from tests.backbones.test_cuda_layout import _data
from tests.conftest import pinned_tag

HEAVY = ("convolution", "mm", "addmm", "bmm", "matmul", "linear", "scaled_dot_product", "baddbmm")


class DevicesOfHeavyOps(TorchDispatchMode):
    """{device type: count} of the heavy aten ops run while it is active."""

    def __init__(self):
        super().__init__()
        self.devices: dict[str, int] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.__name__
        if any(h in name for h in HEAVY):
            for a in args:
                if isinstance(a, torch.Tensor):
                    self.devices[a.device.type] = self.devices.get(a.device.type, 0) + 1
                    break
        return func(*args, **(kwargs or {}))


def _ctx(tmp_path, encoder: str):
    enc = types.SimpleNamespace(
        pretrained=False, pretrained_tag=pinned_tag(encoder), weights_file=None, weights_sha256=None
    )
    cfg = types.SimpleNamespace(
        features=types.SimpleNamespace(threads=1, batch_size=4),
        encoders={encoder: enc},
        train=types.SimpleNamespace(
            normalisation="unified", encoder_input=112, precision=Precision(cuda="bf16", cpu="fp32")
        ),
    )
    out = tmp_path / "out"
    out.mkdir()
    notes = {}
    return types.SimpleNamespace(
        cfg=cfg,
        cell=FeaturesCell(encoder=encoder, suite="spatial"),
        input=lambda stage: tmp_path,
        root=tmp_path,
        profile="device-test",
        out=out,
        progress=lambda it, desc: it,
        log=lambda message: None,
        note=notes.update,
        notes=notes,
    )


@pytest.mark.parametrize("encoder", ["repvit_m1", "dinov2_small"])
def test_the_features_stage_encodes_on_the_cells_device(tmp_path, monkeypatch, encoder):
    monkeypatch.setattr(features_stage, "device", lambda: "meta")
    monkeypatch.setattr(features_stage, "load_data", lambda *args: _data())
    copies = []

    def to_host(grids, buffer):
        copies.append(tuple(grids.shape))
        return torch.zeros(grids.shape, dtype=grids.dtype), lambda: None

    monkeypatch.setattr(grid_cache, "to_host", to_host)
    ctx = _ctx(tmp_path, encoder)
    with DevicesOfHeavyOps() as seen:
        features_stage.run(ctx)
    assert seen.devices.get("meta", 0) > 0 and set(seen.devices) == {"meta"}, seen.devices
    frames = len(np.unique(np.concatenate([_data().train, _data().val])))
    assert len(copies) == -(-frames // 4) and all(c[1] == 2 for c in copies)  # one copy per batch, both cameras
    assert ctx.notes["device"] == "meta" and ctx.notes["images_per_s"] > 0
    assert np.load(ctx.out / "grid.npy").shape[:2] == (frames, 2)


def test_the_cached_grids_are_the_in_place_encoder_run_on_the_cpu(tmp_path):
    """On the CPU in fp32 the batched, device-aware pass writes the grids an encoder run in place
    gives, to the bit (the features' bytes stay what they were)."""
    from graftbench.backbones.base import GraftSpec, frozen_encoder
    from graftbench.graft.interface import GraftedVision, InterfaceSpec

    torch.set_num_threads(1)
    spec = GraftSpec(encoder="repvit_m1", pretrained_tag=pinned_tag("repvit_m1"), input_size=112)
    encoder = frozen_encoder(spec)
    vision = GraftedVision(InterfaceSpec(encoder.channels, 1, 1, input_size=112), encoder)
    data = _data()
    frames = np.arange(6)
    grid_cache.compute(vision, data.cache, frames, tmp_path, batch=4)
    written = np.load(tmp_path / "grid.npy")
    with torch.no_grad():
        for start in (0, 4):
            idx = frames[start : start + 4]
            for c, cam in enumerate(data.cache.images):
                x = torch.from_numpy(data.cache.images[cam][idx]).permute(0, 3, 1, 2).float().div_(255) * 2 - 1
                expected = vision.grid_features(x).float().numpy()
                assert np.array_equal(written[start : start + 4, c], expected)
