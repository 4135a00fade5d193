"""bench/host_syncs.py's counter: a known `.item()` counts once per step and nothing else does, and the
training loop reads no loss on the host per step (the loop that did, one `loss.item()` per micro-batch,
counts at least one per micro-batch). Tiny pi0.5 (micro 2 x accumulation 4), 2 steps, a few seconds."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import host_syncs  # noqa: E402

# train.py's last version reading `loss.item()` every micro-batch (the loss read moved to the device after it)
ITEM_PER_MICRO_BATCH = "3a20201"


def _toy(steps: int, item: bool) -> dict:
    """A toy loop: forward, backward, AdamW (whose step counters stay on the host), and `.item()` of
    the loss when `item`; a host tensor read on the side (from numpy: no sync either way)."""
    torch.manual_seed(0)
    w = torch.zeros(3, requires_grad=True)
    opt = torch.optim.AdamW([w], lr=0.1)
    counter = host_syncs.HostSyncs()
    with counter.counting():
        for _ in range(steps):
            counter.mark()
            loss = ((w - 1) ** 2).sum()
            loss.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)
            if item:
                loss.item()
            float(torch.from_numpy(np.ones(3)).sum())
        counter.mark()
    return counter.summary(accumulation=1)


def test_the_counter_counts_a_known_item_once_per_step():
    with_item, without = _toy(3, item=True), _toy(3, item=False)
    assert with_item["per_step"] == {**without["per_step"], "recipe": 1}
    assert sum(without["per_step"].values()) == 0, without["detail_per_step"]
    assert list(with_item["detail_per_step"]) == [f"recipe | item | tests/{Path(__file__).name}:{_item_line()}"]


def _item_line() -> int:
    lines = Path(__file__).read_text().splitlines()
    return next(i for i, line in enumerate(lines, 1) if line.strip() == "loss.item()")


def test_the_loop_reads_no_loss_per_step_and_the_old_one_did():
    try:
        before = host_syncs.load_before(ITEM_PER_MICRO_BATCH)
    except subprocess.CalledProcessError:
        pytest.skip(f"no git history here: {ITEM_PER_MICRO_BATCH} is the loop to compare with")
    assert "loss.item()" in Path(before.__file__).read_text()
    after = host_syncs.load_after()
    built = host_syncs.build("pi05", tiny=True, encoder="repvit_m1")
    data = host_syncs.frame_data(windows=8)
    batch = host_syncs.PAPER["pi05"]
    micro, accumulation = batch["micro"], batch["accumulation"]
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        grids = host_syncs.grid_cache(built, host_syncs.FRAMES, Path(folder))
        runs = {
            label: host_syncs.measure(mod, built, data.windows("train"), grids, micro, accumulation, steps=2)
            for label, mod in (("before", before), ("after", after))
        }
    assert runs["after"]["per_step"]["recipe"] == 0, runs["after"]["detail_per_step"]
    assert runs["before"]["per_step"]["recipe"] >= accumulation, runs["before"]["detail_per_step"]
    # the counter sees inside the policy too: lerobot's forward reads its loss (loss_dict), once per call
    assert runs["after"]["per_step"]["forward"] >= accumulation
    # what the loop reads once per run: the losses, in one copy
    assert sum(v for k, v in runs["after"]["per_run"].items() if k.startswith("recipe | tolist")) == 1
