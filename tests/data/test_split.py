"""Episode split, windows, training-only statistics, and agreement with lerobot's own loader."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graftbench.data import lerobot_io
from graftbench.data import split as sp
from graftbench.data.frame_cache import FrameCache, WindowDataset, resize_uint8
from tests.conftest import out_dir


def test_split_is_disjoint_complete_and_deterministic():
    eps = list(range(432))
    a = sp.split_episodes(eps, 0.2, seed=0)
    assert not set(a["train"]) & set(a["val"])
    assert sorted(a["train"] + a["val"]) == eps
    assert len(a["val"]) == round(0.2 * 432)
    assert sp.split_episodes(eps, 0.2, seed=0) == a
    assert sp.split_episodes(eps, 0.2, seed=1) != a
    assert sp.split_digest(a) == sp.split_digest(sp.split_episodes(eps, 0.2, seed=0))


def test_window_counts_by_hand():
    eps = [{"from": 0, "length": 52}, {"from": 52, "length": 49}, {"from": 101, "length": 60}]
    full = sp.window_starts(eps, chunk=50, rule="full_chunk")
    # 52 - 50 + 1 = 3 starts, 49 < 50 gives none, 60 - 50 + 1 = 11
    assert full.tolist() == [0, 1, 2] + list(range(101, 112))
    padded = sp.window_starts(eps, chunk=50, rule="padded")
    assert len(padded) == 52 + 49 + 60 and padded[0] == 0 and padded[-1] == 160
    idx, pad = sp.chunk_indices(158, 161, 50)
    assert idx[:4].tolist() == [158, 159, 160, 160] and pad.sum() == 47
    with pytest.raises(ValueError, match="unknown window rule"):
        sp.window_starts(eps, 50, "sliding")


def test_norm_stats_use_training_frames_and_true_quantiles():
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(0, 1, (100, 2)), rng.normal(5, 1, (300, 2))])
    episode = np.repeat([0, 1], [100, 300])
    s = sp.norm_stats(values, episode)
    np.testing.assert_allclose(s["q01"], np.quantile(values, 0.01, axis=0))
    np.testing.assert_allclose(s["mean"], values.mean(0))
    lerobot_rule = (np.quantile(values[:100], 0.01, axis=0) * 100 + np.quantile(values[100:], 0.01, axis=0) * 300) / 400
    np.testing.assert_allclose(s["q01_lerobot_rule"], lerobot_rule)
    assert not np.allclose(s["q01"], s["q01_lerobot_rule"]), "the two rules differ on multi-modal data"


def test_split_stage_outputs(smoke):
    split = json.loads((out_dir(smoke, "split") / "split.json").read_text())
    fetch = out_dir(smoke, "fetch")
    datasets = json.loads((fetch / "datasets.json").read_text())
    for suite, s in split.items():
        assert not set(s["train_episodes"]) & set(s["val_episodes"])
        assert len(s["val_episodes"]) == round(0.2 * datasets[suite]["episodes"]) == 13
        root = fetch / datasets[suite]["folder"]
        eps = {e["episode_index"]: e for e in lerobot_io.episodes(root, datasets[suite]["repo_id"])}
        for part in ("train", "val"):
            starts = np.load(out_dir(smoke, "split") / "windows" / f"{suite}_{part}.npy")
            hand = sum(eps[e]["length"] - 49 for e in s[f"{part}_episodes"])
            assert len(starts) == s["windows"][part] == hand
        # normalisation statistics come from the training episodes only
        cols = lerobot_io.read_columns(root)
        train = np.isin(cols["episode_index"], s["train_episodes"])
        norm_stats = json.loads((out_dir(smoke, "split") / sp.NORM_STATS_DIR / f"{suite}.json").read_text())
        np.testing.assert_allclose(norm_stats["action"]["mean"], cols["action"][train].mean(0), rtol=1e-5, atol=1e-6)
        assert not np.allclose(norm_stats["action"]["mean"], cols["action"].mean(0), atol=1e-6)
    assert (smoke.results_dir / "split.json").read_text() == (out_dir(smoke, "split") / "split.json").read_text()


def test_cache_windows_equal_lerobot_delta_timestamps(smoke):
    """The cached loader serves what LeRobotDataset(delta_timestamps=...) serves, resized."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    fetch = out_dir(smoke, "fetch")
    info = json.loads((fetch / "datasets.json").read_text())["spatial"]
    chunk = 50
    ds = LeRobotDataset(
        info["repo_id"],
        root=fetch / info["folder"],
        delta_timestamps={"action": [i / info["fps"] for i in range(chunk)]},
    )
    cache = FrameCache(out_dir(smoke, "frames") / "spatial")
    eps = sorted(cache.episodes.values(), key=lambda e: e["from"])
    starts = np.array([0, 7, eps[1]["to"] - 3, eps[2]["from"]])  # includes a padded tail
    windows = WindowDataset(cache, starts, chunk)
    for i, t in enumerate(starts):
        ours, theirs = windows[i], ds[int(t)]
        assert torch_equal(ours["action"], theirs["action"])
        assert torch_equal(ours["action_is_pad"], theirs["action_is_pad"])
        assert torch_equal(ours["observation.state"], theirs["observation.state"])
        assert ours["task"] == theirs["task"]
        for cam in cache.images:
            native = (theirs[cam].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
            expected = resize_uint8(native[None], 224)[0]
            assert np.array_equal((ours[cam].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8), expected)
    assert windows[2]["action_is_pad"].sum() == chunk - 3


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a, b))


def test_the_unified_resize_does_not_depend_on_the_thread_count():
    import torch

    from graftbench.data.frame_cache import resize_uint8

    images = np.random.default_rng(0).integers(0, 256, (16, 128, 128, 3), dtype=np.uint8)
    before = torch.get_num_threads()
    try:
        outs = []
        for threads in (1, 2, 4):
            torch.set_num_threads(threads)
            outs.append(resize_uint8(images, 224))
            assert torch.get_num_threads() == threads  # the caller's setting is restored
    finally:
        torch.set_num_threads(before)
    assert all(np.array_equal(outs[0], o) for o in outs[1:])
