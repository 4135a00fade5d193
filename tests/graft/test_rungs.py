"""The planted-information rungs (graftbench.graft.rungs) on frames of the synthetic suites.

Each extractor is checked on frames the generator drew, passed through the real image path (the
frame cache's resize to 224, the interface's resize to the 112-px encoder input): the red target's
centroid within a pixel, the colour class exactly, on both cameras. Then the degradation: the same
frame always gives the same grid bytes, the noise grows with the registry's levels (the ladder's
order in expectation), and the blind rung sees nothing.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graftbench.data import synthetic
from graftbench.data.frame_cache import resize_uint8
from graftbench.engine import registry
from graftbench.engine.errors import ConfigError
from graftbench.graft import rungs
from graftbench.graft.encoders import build_encoder, model_entry
from graftbench.graft.interface import GraftedVision, InterfaceSpec

SIZE, FRAMES, INPUT = 128, 224, 112
RUNGS = [n for n in registry.names("encoders") if model_entry(n).is_rung]


def _ladder(extractor: str) -> list[str]:
    """The registry's rungs of one extractor, by noise (the planted order)."""
    return sorted((n for n in RUNGS if model_entry(n).extractor == extractor), key=lambda n: model_entry(n).noise)


def encoder_input(images: list[np.ndarray], rung) -> torch.Tensor:
    """uint8 scenes -> exactly what the rung sees in a cell: the frame cache's 224-px frames, then
    the interface's resize and normalisation (unified)."""
    frames = resize_uint8(np.stack(images), FRAMES)
    vision = GraftedVision(InterfaceSpec(rung.channels, 1, 1, input_size=INPUT), rung)
    image = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255 * 2 - 1
    return vision.encoder_input(image)


def _drawn_centre(xy, size: int = SIZE) -> np.ndarray:
    """Where synthetic._draw puts the square's centre, in normalised coordinates: rows and columns
    [c - half, c + half) are filled, so the centre is half a pixel before the rounded position."""
    row, col = synthetic._to_px(np.asarray(xy), size)
    return np.array([-1 + 2 * (col - 0.5) / (size - 1), -1 + 2 * (row - 0.5) / (size - 1)])


def _pixels_apart(a: np.ndarray, b: np.ndarray, side: int = INPUT) -> np.ndarray:
    """Toroidal distance per axis in pixels of the encoder input."""
    return np.abs(rungs.wrap(torch.as_tensor(a - b)).numpy()) * (side - 1) / 2


@pytest.fixture(scope="module")
def spatial():
    rng = np.random.default_rng(7)
    return [synthetic.episode_spatial(rng, 52, SIZE) for _ in range(24)]


@pytest.fixture(scope="module")
def objects():
    rng = np.random.default_rng(8)
    return [synthetic.episode_object(rng, 52, SIZE) for _ in range(24)]


def test_the_registry_ladders():
    """Three centroid rungs, three class rungs and one blind rung, strictly ordered by noise, the
    first of each exact; every rung outside the study's pool (exploratory)."""
    assert len(_ladder("centroid")) == 3 and len(_ladder("colour_class")) == 3 and len(_ladder("blind")) == 1
    for extractor in ("centroid", "colour_class"):
        noise = [model_entry(n).noise for n in _ladder(extractor)]
        assert noise[0] == 0 and noise == sorted(set(noise))
    assert all(registry.section("encoders", n)["exploratory"] for n in RUNGS)


def test_centroid_within_a_pixel_on_the_main_camera(spatial):
    rung = build_encoder(_ladder("centroid")[0], pretrained_tag=None)
    x = encoder_input([e["main"][0] for e in spatial], rung)
    found = rungs.toroidal_centroid(rungs.red_weight(rungs.pixels(x))).numpy()
    drawn = np.stack([_drawn_centre(e["truth"]["target_xy"]) for e in spatial])
    truth = np.array([e["truth"]["target_xy"] for e in spatial])
    assert _pixels_apart(found, drawn).max() < 0.25  # the square as drawn, to a quarter pixel
    assert _pixels_apart(found, truth).max() < 1.0  # the generator's target, within a pixel


def test_centroid_within_a_pixel_on_the_wrist_camera_where_the_square_wraps(spatial):
    """The wrist camera is the scene rolled onto the end effector: the square sits at target - ee
    from the centre, split across an edge when that is over half the image; the torus centroid
    finds it there."""
    rung = build_encoder(_ladder("centroid")[0], pretrained_tag=None)
    images, expected, wrapped = [], [], 0
    for e in spatial:
        for t in (0, 20, 51):
            ee = e["state"][t, :2]
            row, col = synthetic._to_px(np.asarray(e["truth"]["target_xy"]), SIZE)
            ee_row, ee_col = synthetic._to_px(ee, SIZE)
            shifted = ((row + SIZE // 2 - ee_row) % SIZE, (col + SIZE // 2 - ee_col) % SIZE)
            half = max(SIZE // 16, 2)
            wrapped += not all(half <= p <= SIZE - half for p in shifted)
            images.append(e["wrist"][t])
            expected.append([-1 + 2 * (shifted[1] - 0.5) / (SIZE - 1), -1 + 2 * (shifted[0] - 0.5) / (SIZE - 1)])
    x = encoder_input(images, rung)
    found = rungs.toroidal_centroid(rungs.red_weight(rungs.pixels(x))).numpy()
    assert wrapped >= 3  # the case the torus is for occurs among these frames
    assert _pixels_apart(found, np.array(expected)).max() < 1.0


def test_colour_class_exactly_on_both_cameras(objects):
    rung = build_encoder(_ladder("colour_class")[0], pretrained_tag=None)
    images = [img for e in objects for img in (e["main"][0], e["wrist"][0], e["wrist"][40])]
    truth = [synthetic.OBJECT_CLASSES.index(e["truth"]["object_class"]) for e in objects for _ in range(3)]
    assert len(set(truth)) == len(synthetic.OBJECT_CLASSES)  # every class among the frames
    x = encoder_input(images, rung)
    assert rungs.colour_class(rungs.pixels(x)).tolist() == truth
    code = rung.code(x)  # one-hot in the class part of the code, nothing elsewhere
    assert code[:, rungs._CLASS : rungs._BLIND].argmax(1).tolist() == truth
    assert code.sum(1).tolist() == [1.0] * len(images)


def test_the_grid_holds_the_code_and_nothing_else(spatial):
    """The fixed map writes the code into 384 channels, the same in every cell of the 8x8 grid, and
    loses nothing: the code is read back from the grid exactly."""
    rung = build_encoder(_ladder("centroid")[1], pretrained_tag=None)
    x = encoder_input([e["main"][0] for e in spatial[:5]], rung)
    grid, code = rung.features(x), rung.code(x)
    assert grid.shape == (5, rungs.CHANNELS, rungs.GRID, rungs.GRID) and rungs.CHANNELS == 384
    assert torch.equal(grid, grid[:, :, :1, :1].expand_as(grid))
    back = torch.linalg.lstsq(rungs.MAP, grid[:, :, 0, 0].T).solution.T
    assert torch.allclose(back, code, atol=1e-4)
    assert torch.linalg.matrix_rank(rungs.MAP) == rungs.CODE


def test_the_grid_is_a_function_of_the_frame(spatial):
    """The noise is drawn from the frame's own pixels: the same frame gives the same bytes alone or
    in any batch, in any order; another frame another draw."""
    rung = build_encoder(_ladder("centroid")[-1], pretrained_tag=None)
    x = encoder_input([e["main"][0] for e in spatial[:6]] + [spatial[0]["wrist"][5]], rung)
    together = rung.features(x)
    alone = torch.cat([rung.features(x[i : i + 1]) for i in range(len(x))])
    reversed_ = rung.features(x.flip(0)).flip(0)
    assert together.numpy().tobytes() == alone.numpy().tobytes() == reversed_.numpy().tobytes()
    assert not torch.equal(together[0], together[1])


def _noisy_positions(name: str, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """(truth, what the rung writes) for n random centroids, through the rung's noise with per-frame
    draws from n distinct images, decoded from the population code by its bumps' circular mean."""
    rng = np.random.default_rng(0)
    truth = torch.as_tensor(rng.uniform(-0.75, 0.75, (n, 2)), dtype=torch.float32)
    frames = torch.as_tensor(rng.random((n, 3, 4, 4)), dtype=torch.float32)  # distinct frames, distinct draws
    xy = rungs.noisy_centroid(truth, rungs.frame_draws(frames), model_entry(name).noise)
    grid = rungs.centroid_code(xy)
    centres = -1 + 2 * torch.arange(rungs.BUMPS) / rungs.BUMPS
    decoded = []
    for lo in (rungs._X, rungs._Y):
        w = grid[:, lo : lo + rungs.BUMPS]
        angle = torch.atan2((w * torch.sin(np.pi * centres)).sum(1), (w * torch.cos(np.pi * centres)).sum(1))
        decoded.append(angle / np.pi)
    return truth.numpy(), torch.stack(decoded, 1).numpy()


def test_the_centroid_ladder_loses_position_in_order():
    """The ladder's order in expectation: the written position's error grows strictly with the
    planted noise, the exact rung's is the code's own resolution, and each level is what it says."""
    errors = []
    for name in _ladder("centroid"):
        truth, decoded = _noisy_positions(name)
        err = rungs.wrap(torch.as_tensor(decoded - truth)).numpy()
        errors.append(float(np.sqrt((err**2).mean())))
        sigma = model_entry(name).noise
        if sigma == 0:
            assert errors[-1] < 0.01  # the population code itself is read back exactly
        elif sigma < 0.5:  # little wrapping: the error's spread is the planted sigma
            assert errors[-1] == pytest.approx(sigma, rel=0.1)
    assert errors == sorted(errors) and len(set(errors)) == len(errors)


def test_the_class_ladder_flips_at_its_planted_rate():
    n = 6000
    rng = np.random.default_rng(1)
    truth = torch.as_tensor(rng.integers(0, len(synthetic.OBJECT_CLASSES), n))
    draws = rungs.frame_draws(torch.as_tensor(rng.random((n, 3, 4, 4)), dtype=torch.float32))
    rates = []
    for name in _ladder("colour_class"):
        e = model_entry(name).noise
        written = rungs.flipped(truth, draws, e)
        rates.append(float((written != truth).float().mean()))
        assert rates[-1] == pytest.approx(e, abs=4 * np.sqrt(max(e * (1 - e), 1e-9) / n) + 1e-9)
        # a flip goes to each other class alike
        wrong = (written - truth)[written != truth] % len(synthetic.OBJECT_CLASSES)
        if e:
            shares = np.bincount(wrong.numpy(), minlength=4)[1:] / len(wrong)
            assert np.allclose(shares, 1 / 3, atol=0.05)
    assert rates == sorted(rates) and rates[0] == 0


def test_the_blind_rung_sees_nothing(spatial, objects):
    blind = build_encoder(_ladder("blind")[0], pretrained_tag=None)
    x = encoder_input([spatial[0]["main"][0], objects[0]["main"][0], objects[1]["wrist"][3]], blind)
    grid = blind.features(x)
    assert torch.equal(grid[0], grid[1]) and torch.equal(grid[0], grid[2]) and grid.abs().sum() > 0
    assert blind.channels == rungs.CHANNELS and blind.pretrained_tag is None and blind.hf_hub_id is None
    assert not list(blind.parameters())  # nothing to train, nothing to load


def test_a_rung_has_no_weights_and_no_lora():
    from graftbench.graft.encoders import add_lora

    name = _ladder("centroid")[1]
    with pytest.raises(ValueError, match="has no weights"):
        build_encoder(name, pretrained=True, pretrained_tag=None)
    with pytest.raises(ValueError, match="no layers to adapt"):
        add_lora(build_encoder(name, pretrained_tag=None), 8)


CODE = "graftbench.graft.rungs"


def _validate(entry: dict) -> dict:
    from graftbench.engine.schema import validate
    from graftbench.registry_schema import EncoderEntry

    return validate(entry, EncoderEntry, "registry/encoders.yaml", prefix="calib_x")


def test_the_schema_keeps_timm_entries_as_they_were_and_checks_rungs():
    timm_entry = {"model": {"timm": "repvit_m1", "tap": "features", "lora": "pointwise"}, "display": {"name": "R"}}
    assert set(_validate(timm_entry)["model"]) == {"timm", "tap", "create_kwargs", "lora"}
    rung = _validate({"code": CODE, "model": {"extractor": "centroid", "noise": 0.2}, "display": {"name": "c"}})
    assert rung["model"] == {"extractor": "centroid", "noise": 0.2} and rung["code"] == CODE
    assert _validate(timm_entry)["code"] is None
    # a rung names the module that builds it (its closure joins only its cells' keys); timm builds the rest
    for entry, message in (
        ({"model": {"extractor": "centroid"}, "display": {"name": "c"}}, "names the module that builds it"),
        ({**timm_entry, "code": CODE}, "only a planted-information rung has `code`"),
    ):
        with pytest.raises(ConfigError, match=message):
            _validate(entry)
    bad = {
        "nois": "did you mean 'noise'",
        "tap": "takes only extractor and noise",
        "none": "give `tap`",
    }
    models = {
        "nois": {"extractor": "centroid", "nois": 0.2},
        "tap": {"extractor": "centroid", "tap": "tokens"},
        "none": {"timm": "repvit_m1"},
    }
    for case, message in bad.items():
        with pytest.raises(ConfigError, match=message) as info:
            _validate({"code": CODE, "model": models[case], "display": {"name": "c"}})
        assert "calib_x.model" in str(info.value) and "\n" not in str(info.value)
    for model, message in (
        ({"extractor": "blind", "noise": 0.1}, "noise must be 0"),
        ({"extractor": "colour_class", "noise": 0.8}, "past chance"),
    ):
        with pytest.raises(ConfigError, match=message):
            _validate({"code": CODE, "model": model, "display": {"name": "c"}})
