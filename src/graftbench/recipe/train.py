"""The training recipe of one cell: AdamW on the protocol's trainable tensors, fixed step budget.

AdamW (lr, weight decay, betas from the profile), no schedule; effective batch = micro-batch x
gradient accumulation; bf16 autocast on CUDA, fp32 on CPU. The cell's seed fixes the head's
initialisation (GraftSpec.seed) and the minibatch order; the order is a pure function of
(seed, sample number) -- epoch e is np.random.default_rng([seed, e]).permutation(windows) -- so a
resumed run draws exactly the batches an uninterrupted one would.

Checkpoints (every `checkpoint_every` steps, in the engine's scratch folder): trainable tensors
(safetensors), optimizer state, torch RNG state, step and loss curve. A run killed at any point
and started again resumes from the last checkpoint and ends bitwise-identical on CPU.
"""
from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from .cell import CellData, collate


def batch_indices(seed: int, n_windows: int, step: int, batch: int) -> np.ndarray:
    """Window positions of the `batch` samples drawn at optimizer-step position `step`."""
    out = []
    for sample in range(step * batch, (step + 1) * batch):
        epoch, pos = divmod(sample, n_windows)
        out.append(np.random.default_rng([seed, epoch]).permutation(n_windows)[pos])
    return np.array(out)


def trainable_state(policy) -> dict[str, torch.Tensor]:
    return {n: p.detach().cpu().clone() for n, p in policy.named_parameters() if p.requires_grad}


def peak_memory_mb() -> dict:
    out = {"cpu_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}
    if torch.cuda.is_available():
        out["gpu_peak_allocated_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def autocast(device: str):
    return torch.autocast("cuda", dtype=torch.bfloat16) if device == "cuda" else contextlib.nullcontext()


class Checkpointer:
    def __init__(self, folder: Path):
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)

    def save(self, step: int, policy, opt, losses: list) -> None:
        from safetensors.torch import save_file
        tmp = self.folder / f".step-{step}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        save_file(trainable_state(policy), tmp / "trainable.safetensors")
        torch.save({"optimizer": opt.state_dict(), "torch_rng": torch.get_rng_state(),
                    "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
                    "step": step, "losses": losses}, tmp / "state.pt")
        final = self.folder / f"step-{step:07d}"
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)  # a checkpoint is complete or absent, never half-written
        for old in sorted(self.folder.glob("step-*"))[:-1]:  # keep the newest only
            shutil.rmtree(old)

    def latest(self) -> Path | None:
        done = sorted(self.folder.glob("step-*"))
        return done[-1] if done else None

    def restore(self, policy, opt) -> tuple[int, list]:
        from safetensors.torch import load_file
        ckpt = self.latest()
        if ckpt is None:
            return 0, []
        state = torch.load(ckpt / "state.pt", weights_only=False)
        params = dict(policy.named_parameters())
        for name, value in load_file(ckpt / "trainable.safetensors").items():
            params[name].data.copy_(value)
        opt.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["torch_rng"])
        if state["cuda_rng"] is not None:
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        return state["step"], state["losses"]


def train(built, data: CellData, tokens, cfg: dict, batch_cfg: dict, seed: int, scratch: Path, device: str,
          progress=lambda it, desc: it, log=print) -> dict:
    """Run the recipe; `tokens` is a TokenCache / ConstantTokens for cached cells, else None."""
    policy, pre = built.policy, built.preprocessor
    opt_cfg = cfg["optimizer"]
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=opt_cfg["lr"], weight_decay=opt_cfg["weight_decay"], betas=tuple(opt_cfg["betas"]))
    micro, accum = batch_cfg["micro"], batch_cfg["accumulation"]
    steps, every = cfg["steps"], cfg["checkpoint_every"]
    ckpt = Checkpointer(scratch / "checkpoints")
    start, losses = ckpt.restore(policy, opt)
    if start:
        log(f"resuming at step {start}/{steps} from {ckpt.latest().name}")
    windows = data.windows("train")
    vision = built.vision
    policy.train()
    t0 = time.perf_counter()
    for step in progress(range(start, steps), "train"):
        picks = batch_indices(seed, len(windows), step, micro * accum)
        opt.zero_grad(set_to_none=True)
        step_loss = 0.0
        for m in range(accum):
            items = [windows[int(i)] for i in picks[m * micro:(m + 1) * micro]]
            batch = pre(collate(items))
            frames = [int(windows.starts[int(i)]) for i in picks[m * micro:(m + 1) * micro]]
            cached = vision.precomputed(tokens.per_camera(frames)) if tokens is not None else contextlib.nullcontext()
            with cached, autocast(device):
                loss, _ = policy.forward(batch)
            (loss / accum).backward()
            step_loss += loss.item() / accum
        opt.step()
        losses.append(step_loss)
        if (step + 1) % every == 0 or step + 1 == steps:
            ckpt.save(step + 1, policy, opt, losses)
    return {"losses": losses, "steps": steps, "resumed_from": start, "train_wall_s": round(time.perf_counter() - t0, 3),
            **peak_memory_mb()}


def save_result(built, out: Path, summary: dict) -> None:
    from safetensors.torch import save_file
    save_file(trainable_state(built.policy), out / "trainable.safetensors")
    (out / "graft.json").write_text(json.dumps(built.spec.to_dict(), indent=1, sort_keys=True))
    (out / "train.json").write_text(json.dumps(summary, indent=1, sort_keys=True))


def load_trained(built, train_dir: Path) -> None:
    """Put a train artifact's tensors into a freshly built cell policy (all of them, exactly)."""
    from safetensors.torch import load_file
    state = load_file(train_dir / "trainable.safetensors")
    params = dict(built.policy.named_parameters())
    expected = {n for n, p in params.items() if p.requires_grad}
    if set(state) != expected:
        raise RuntimeError(f"{train_dir}: trained tensors {sorted(set(state) ^ expected)[:4]} do not match the cell's graft")
    for name, value in state.items():
        params[name].data.copy_(value.to(params[name].device))
