"""The shared training loop (recipe.train.fit) and the precision setting, on a toy policy: no engine.

The loop's contract: an interrupted run resumed from its last checkpoint ends bitwise equal to an
uninterrupted one; checkpoints are safetensors + JSON (nothing to unpickle); `train.precision`
picks the autocast per device."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graftbench.recipe import precision
from graftbench.recipe.train import Checkpointer, Recipe, fit


class ToyWindows:
    """A WindowDataset stand-in: items in lerobot's dict form, and the frames that start them."""

    def __init__(self, n: int = 12):
        g = torch.Generator().manual_seed(0)
        self.x, self.y = torch.randn(n, 4, generator=g), torch.randn(n, 1, generator=g)
        self.starts = np.arange(n)

    def __len__(self):
        return len(self.starts)

    def __getitem__(self, i):
        return {"observation.state": self.x[i], "action": self.y[i], "task": "toy"}


class ToyPolicy(torch.nn.Module):
    def __init__(self):
        super().__init__()
        torch.manual_seed(0)
        self.net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.Dropout(0.3), torch.nn.Linear(16, 1))

    def forward(self, batch):  # uses the torch RNG (dropout), as the flow-matching noise does
        return ((self.net(batch["observation.state"]) - batch["action"]) ** 2).mean(), {}


RECIPE = Recipe(steps=9, lr=1e-2, micro=2, accumulation=2, weight_decay=1e-4, seed=3, checkpoint_every=2)


class Killed(Exception):
    pass


def _stop_after(n):
    def progress(steps, desc):
        for i, step in enumerate(steps):
            if i == n:
                raise Killed
            yield step

    return progress


def _fit(folder, progress=lambda it, desc: it):
    policy = ToyPolicy()
    torch.manual_seed(1)
    fitted = fit(policy, lambda b: b, ToyWindows(), RECIPE, "cpu", folder, progress=progress, log=lambda m: None)
    return policy, fitted


def test_an_interrupted_run_resumes_bitwise(tmp_path):
    whole, whole_fit = _fit(tmp_path / "a")
    with pytest.raises(Killed):
        _fit(tmp_path / "b", progress=_stop_after(5))  # steps 0-4 done, checkpoint at step 4
    assert Checkpointer(tmp_path / "b").latest().name == "step-0000004"
    resumed, resumed_fit = _fit(tmp_path / "b")
    assert resumed_fit.resumed_from == 4 and whole_fit.resumed_from == 0
    assert resumed_fit.losses == whole_fit.losses and len(whole_fit.losses) == RECIPE.steps
    assert all(
        torch.equal(a, b) for a, b in zip(whole.state_dict().values(), resumed.state_dict().values(), strict=True)
    )


def test_checkpoints_are_safetensors_and_json(tmp_path):
    _fit(tmp_path)
    ckpt = Checkpointer(tmp_path).latest()
    assert sorted(p.name for p in ckpt.iterdir()) == [
        "optimizer.safetensors",
        "rng.safetensors",
        "state.json",
        "trainable.safetensors",
    ]
    from safetensors.torch import load_file

    assert load_file(ckpt / "rng.safetensors")["torch"].dtype == torch.uint8


def test_no_checkpoints_without_checkpoint_every(tmp_path):
    policy = ToyPolicy()
    recipe = Recipe(steps=3, lr=1e-2, micro=2)
    assert len(fit(policy, lambda b: b, ToyWindows(), recipe, "cpu", tmp_path / "c", log=lambda m: None).losses) == 3
    assert not (tmp_path / "c").exists()


def test_precision_follows_the_setting():
    from graftbench.profile_schema import Precision

    setting = Precision(cuda="bf16", cpu="fp32")
    assert precision.resolve(setting, "cuda") == "bf16" and precision.resolve(setting, "cpu") == "fp32"
    assert precision.resolve("fp16", "cpu") == "fp16"
    with pytest.raises(ValueError, match="not one of"):
        precision.resolve("int8", "cpu")
    with pytest.raises(ValueError, match="no precision for device 'tpu'"):
        precision.resolve(setting, "tpu")
    x = torch.ones(2, 2)
    with precision.autocast("cpu", "bf16"):
        assert (x @ x).dtype == torch.bfloat16
    with precision.autocast("cpu", "fp32"):
        assert (x @ x).dtype == torch.float32
    assert not precision.grad_scaler("cpu", "bf16").is_enabled()
