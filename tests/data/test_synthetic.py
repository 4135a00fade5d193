"""The synthetic suites: deterministic bytes, and the truth they were designed to carry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graftbench.data import hashes, synthetic
from graftbench.data.frame_cache import FrameCache
from tests.conftest import ROOT, out_dir

RED = np.array(synthetic.COLOURS["red"])


def _mask(img: np.ndarray, colour) -> np.ndarray:
    return np.abs(img.astype(int) - np.array(colour)).sum(-1) < 30


def _centroid_xy(img: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(_mask(img, RED))
    size = img.shape[0]
    return np.array([cols.mean(), rows.mean()]) / (size - 1) * 2 - 1


def _shuffle(img: np.ndarray, rng) -> np.ndarray:
    flat = img.reshape(-1, 3)
    return flat[rng.permutation(len(flat))].reshape(img.shape)  # one permutation for all channels


def _first_frames(smoke, suite):
    fetch = out_dir(smoke, "fetch")
    truth = json.loads((fetch / "truth" / f"{suite}.json").read_text())
    cache = FrameCache(out_dir(smoke, "frames") / suite)
    return truth, cache


def test_regeneration_reproduces_the_committed_manifest(smoke):
    """The session's fetch generated the suite afresh (a new store, a child process): its bytes are
    data_hashes/' (checked again here, apart from fetch's own check)."""
    manifest = hashes.load_manifest(ROOT / "data_hashes" / "synthetic_spatial.json")
    generated = json.loads((out_dir(smoke, "fetch") / "datasets.json").read_text())["spatial"]
    assert generated["params"] == manifest["params"]
    hashes.verify_against(
        out_dir(smoke, "fetch") / "synthetic_spatial", ROOT / "data_hashes" / "synthetic_spatial.json"
    )


def test_spatial_target_is_in_the_image_and_nowhere_else(smoke):
    truth, cache = _first_frames(smoke, "spatial")
    fetch = out_dir(smoke, "fetch")
    from graftbench.data import lerobot_io

    frames = {
        e["episode_index"]: e["from"]
        for e in lerobot_io.episodes(fetch / "synthetic_spatial", "local/synthetic_spatial")
    }
    raw = {
        idx: img
        for idx, imgs in lerobot_io.iter_images(fetch / "synthetic_spatial", synthetic.CAMERAS[0])
        for idx, img in zip(idx, imgs, strict=False)
    }
    rng = np.random.default_rng(0)
    errors, shuffled_errors, colour_counts = [], [], set()
    for ep in truth:
        img = raw[frames[ep["episode_index"]]]
        target = np.array(ep["target_xy"])
        errors.append(np.abs(_centroid_xy(img) - target).max())
        shuffled_errors.append(np.abs(_centroid_xy(_shuffle(img, rng)) - target).max())
        colour_counts.add(tuple(int(_mask(img, synthetic.COLOURS[c]).sum()) for c in ("red", "green", "blue")))
    pixel = 2 / (raw[0].shape[0] - 1)
    assert max(errors) <= pixel, "the red block's centroid gives the target position"
    assert np.mean(shuffled_errors) > 10 * pixel, "a pixel shuffle destroys it"
    assert len(colour_counts) == 1, "colour statistics are the same in every episode: they carry no target"
    assert set(cache.tasks.values()) == {synthetic.TASKS["synthetic_spatial"]}, "the task text carries no target"
    # the state holds the effector, not the target: action dims 0-1 = REACH_GAIN x (target - effector)
    for ep in truth:
        t0 = frames[ep["episode_index"]]
        np.testing.assert_allclose(
            cache.action[t0, :2] / synthetic.REACH_GAIN + cache.state[t0, :2], ep["target_xy"], atol=1e-5
        )


def test_object_class_survives_a_shuffle_and_decides_the_action(smoke):
    truth, cache = _first_frames(smoke, "object")
    rng = np.random.default_rng(0)
    by_class: dict[str, list] = {}
    for ep in truth:
        e = cache.episodes[ep["episode_index"]]
        img = np.asarray(cache.images[synthetic.CAMERAS[0]][e["from"]])
        for view in (img, _shuffle(img, rng)):
            counts = {c: _mask(view, synthetic.COLOURS[c]).sum() for c in synthetic.OBJECT_CLASSES}
            assert max(counts, key=counts.get) == ep["object_class"]
        by_class.setdefault(ep["object_class"], []).append(cache.action[e["from"]])
    assert len(by_class) >= 3, "the seed shows several classes"
    for cls, first_actions in by_class.items():
        assert np.ptp(np.stack(first_actions), axis=0).max() < 1e-6, f"{cls}: position does not change the action"
    assert set(cache.tasks.values()) == {synthetic.TASKS["synthetic_object"]}


@pytest.mark.parametrize("suite", ["spatial", "object"])
def test_fetched_suite_has_the_libero_layout(smoke, suite):
    info = json.loads((out_dir(smoke, "fetch") / "datasets.json").read_text())[suite]
    meta = json.loads((out_dir(smoke, "fetch") / info["folder"] / "meta" / "info.json").read_text())
    assert meta["codebase_version"] == "v3.0" and meta["fps"] == 10
    assert meta["features"]["observation.state"]["shape"] == [8]
    assert meta["features"]["action"]["shape"] == [7]
    for cam in synthetic.CAMERAS:
        assert meta["features"][cam]["dtype"] == "image"
    assert info["episodes"] == 64
