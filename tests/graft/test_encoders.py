"""The encoder registry: parameter counts as loaded, feature taps, projector sizes."""

from __future__ import annotations

import pytest
import torch

from graftbench.graft.encoders import ENCODERS, add_lora, build_encoder, parameter_count
from graftbench.graft.interface import AvgPoolHead, InterfaceSpec

# the study's table of image-tower parameters as loaded (millions), and the grid each tap gives at 224
LOADED_M = {"siglip_base": 92.88, "dinov2_small": 22.06, "fastvit_sa12": 10.56, "repvit_m1": 4.71}
GRID = {"siglip_base": (768, 14), "dinov2_small": (384, 16), "fastvit_sa12": (512, 7), "repvit_m1": (384, 7)}


@pytest.fixture(scope="module")
def encoders():
    return {name: build_encoder(name) for name in ENCODERS}


def test_registry_is_the_pre_registered_pool():
    import yaml

    from tests.conftest import ROOT

    assert set(ENCODERS) == set(yaml.safe_load((ROOT / "freeze.yaml").read_text())["axes"]["encoder"])


def test_registry_carries_the_report_vocabulary():
    """Display names and colours live on the registry entries, the native tower's included."""
    from graftbench.graft.encoders import NATIVE, colour, display_name, spec

    names = [*ENCODERS, NATIVE.name]
    assert all(spec(n).display and spec(n).colour for n in names)
    assert len({colour(n) for n in names}) == len(names), "every encoder its own colour"
    assert display_name("siglip_base") == "SigLIP-B/16" and display_name("native") == "native"
    assert display_name("not_registered") == "not_registered" and colour("not_registered") is None
    assert NATIVE.name not in ENCODERS  # the native tower is built by the backbone, not by build_encoder


@pytest.mark.parametrize("name", sorted(LOADED_M))
def test_loaded_parameter_count_matches_the_paper(encoders, name):
    assert round(parameter_count(encoders[name]) / 1e6, 2) == LOADED_M[name]


@pytest.mark.parametrize("name", sorted(GRID))
def test_feature_tap_is_a_grid(encoders, name):
    with torch.no_grad():
        grid = encoders[name](torch.zeros(1, 3, 224, 224))
    channels, side = GRID[name]
    assert tuple(grid.shape) == (1, channels, side, side) and encoders[name].channels == channels


@pytest.mark.parametrize("name", sorted(GRID))
def test_projector_sizes_fall_in_the_papers_range(name):
    channels, _ = GRID[name]
    sizes = {w: parameter_count(AvgPoolHead(InterfaceSpec(channels, w, 8))) / 1e6 for w in (960, 2048)}
    assert all(0.37 <= round(s, 2) <= 1.58 for s in sizes.values()), sizes


def test_projector_sizes_quoted_by_the_paper():
    def size(c, w):
        return round(parameter_count(AvgPoolHead(InterfaceSpec(c, w, 8))) / 1000000.0, 2)

    assert size(768, 960) == 0.74 and size(384, 960) == 0.37 and size(768, 2048) == 1.58


def test_encoders_are_frozen_and_stay_in_eval_mode(encoders):
    enc = encoders["repvit_m1"]
    assert not any(p.requires_grad for p in enc.parameters())
    enc.train()
    assert not enc.training and not any(m.training for m in enc.modules())


@pytest.mark.parametrize("name", ["siglip_base", "fastvit_sa12"])
def test_lora_adds_only_trainable_adapters(name):
    enc = build_encoder(name)
    targets = add_lora(enc, 8)
    trainable = [n for n, p in enc.named_parameters() if p.requires_grad]
    assert targets and trainable and all("lora_" in n for n in trainable)
    frozen = parameter_count(enc) - parameter_count(enc, trainable_only=True)
    assert round(frozen / 1e6, 2) == LOADED_M[name]


def test_unknown_encoder_lists_the_registry():
    with pytest.raises(KeyError, match="registered"):
        build_encoder("resnet50")


def test_local_weights_file_is_checked_and_loaded(tmp_path):
    """The paper profile's offline path: pretrained weights from a file, verified by sha256."""
    import hashlib

    import timm

    src = timm.create_model("repvit_m1", pretrained=False, num_classes=0)
    torch.nn.init.constant_(next(src.parameters()), 0.125)
    path = tmp_path / "repvit_m1.pth"
    torch.save(src.state_dict(), path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(ValueError, match="sha256"):
        build_encoder("repvit_m1", weights_file=path, weights_sha256="0" * 64)
    enc = build_encoder("repvit_m1", weights_file=path, weights_sha256=digest)
    loaded = dict(enc.model.state_dict())
    assert all(torch.equal(loaded[k], v) for k, v in src.state_dict().items())
