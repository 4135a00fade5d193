"""The encoder registry: parameter counts as loaded, feature taps, projector sizes."""

from __future__ import annotations

import pytest
import torch

from graftbench.graft.encoders import ENCODERS, VIEWS, add_lora, build_encoder, parameter_count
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

    pool = set(yaml.safe_load((ROOT / "freeze.yaml").read_text())["axes"]["encoder"])
    assert {n for n, s in ENCODERS.items() if not s.exploratory} == pool
    # every other entry says why it is outside the pool (the calibration ladder)
    assert {n for n, s in ENCODERS.items() if s.exploratory} == {f"calib_{v}" for v in VIEWS}


def test_calibration_views_see_less_and_less_of_the_image():
    """Two images with the same colours in different places: the full and low-passed views tell
    them apart (the low-passed one less), the colour view does not, the blind view sees nothing."""
    a = torch.full((1, 3, 64, 64), -0.2)
    b = a.clone()
    a[:, 0, 4:12, 4:12], b[:, 0, 44:52, 44:52] = 0.9, 0.9  # a red-ish square, top-left vs bottom-right
    seen = {v: [VIEWS[v](x, **ENCODERS[f"calib_{v}"].view_params) for x in (a, b)] for v in VIEWS}
    diff = {v: (va - vb).abs().amax().item() for v, (va, vb) in seen.items()}  # the largest pixel change
    assert diff["full"] > diff["lowpass"] > 0 and diff["colour"] == pytest.approx(0) and diff["blind"] == 0
    colour = VIEWS["colour"](a)
    assert torch.allclose(colour, colour[..., :1, :1].expand_as(colour))  # no layout left
    assert colour[0, 0, 0, 0] > a[0, 0].mean()  # the square's tint outweighs the grey it sits on
    assert torch.allclose(VIEWS["lowpass"](a, grid=4).mean((2, 3)), a.mean((2, 3)), atol=1e-6)


def test_calibration_encoders_share_one_architecture(encoders):
    calib = [encoders[f"calib_{v}"] for v in VIEWS]
    assert len({e.spec.timm_id for e in calib}) == 1
    x = torch.rand(2, 3, 112, 112) * 2 - 1
    with torch.no_grad():
        blind = encoders["calib_blind"](x)
    assert torch.allclose(blind[0], blind[1])  # the blind view's grid does not depend on the image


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
