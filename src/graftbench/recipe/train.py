"""The training loop, shared by every cell and by the tiny base policies: `fit`.

A `Recipe` says everything the loop needs: AdamW (lr, weight decay, betas), no schedule; the step
budget; effective batch = micro-batch x gradient accumulation; the precision (`train.precision`:
autocast, see recipe.precision); the seed of the minibatch order; how often to checkpoint. The
minibatch order is a pure function of (seed, sample number) -- epoch e is
np.random.default_rng([seed, e]).permutation(windows) -- so a resumed run draws exactly the batches
an uninterrupted one would.

Cells (`Recipe.for_cell`) train the protocol's trainable tensors with the profile's `train` block,
checkpointing into the engine's scratch folder; the backbone stage trains a tiny base policy
natively (`Recipe.for_base`, `backbones.<name>.pretrain`) through the same loop.

Checkpoints (every `checkpoint_every` steps): a folder per step, written under a temporary name and
renamed whole, holding the trainable tensors and the optimizer's tensors (safetensors), the torch
RNG states (uint8 tensors, safetensors) and the rest as JSON (step, loss curve, optimizer param
groups and scalars, gradient-scaler state). Nothing is unpickled. A run killed at any point and
started again resumes from the last checkpoint and ends bitwise-identical on CPU.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ..engine.stamp import peak_rss_mb
from .cell import collate
from .precision import autocast, grad_scaler

if TYPE_CHECKING:
    from ..profile_schema import Batch, Pretrain, Train
    from ..records import Cell


def batch_indices(seed: int, n_windows: int, step: int, batch: int) -> np.ndarray:
    """Window positions of the `batch` samples drawn at optimizer-step position `step`."""
    out = []
    for sample in range(step * batch, (step + 1) * batch):
        epoch, pos = divmod(sample, n_windows)
        out.append(np.random.default_rng([seed, epoch]).permutation(n_windows)[pos])
    return np.array(out)


def trainable_state(policy) -> dict[str, torch.Tensor]:
    # clones: safetensors refuses tensors that share storage (tied weights)
    return {n: p.detach().cpu().clone().contiguous() for n, p in policy.named_parameters() if p.requires_grad}


def peak_memory_mb(device: str) -> dict:
    """Peak resident memory of this process, and of the GPU when on CUDA (for `ctx.note`): both
    since this node started (the engine resets them per node: engine.stamp.reset_peaks)."""
    out = {"peak_rss_mb": peak_rss_mb()}
    if device == "cuda":
        out["gpu_peak_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def _synchronize(device: str) -> None:
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def cell_steps(train: Train, protocol: str) -> int:
    """The step budget of a `protocol` cell: `train.steps`, unless `train.steps_by_protocol` gives it
    its own (a declared deviation of the smoke profile: its P2 cells)."""
    return train.steps_by_protocol.get(protocol, train.steps)


@dataclasses.dataclass(frozen=True)
class Recipe:
    steps: int
    lr: float
    micro: int
    accumulation: int = 1
    weight_decay: float = 0.0
    betas: tuple[float, float] = (0.9, 0.999)
    seed: int = 0  # the minibatch order
    precision: str = "fp32"  # resolved for the device (recipe.precision.resolve)
    checkpoint_every: int | None = None  # None: no checkpoints

    @classmethod
    def for_cell(cls, train: Train, batch: Batch, cell: Cell, precision: str) -> Recipe:
        """A matrix cell: the profile's `train` block and its backbone's `batch`."""
        opt = train.optimizer
        return cls(
            steps=cell_steps(train, cell.protocol),
            lr=opt.lr,
            weight_decay=opt.weight_decay,
            betas=tuple(opt.betas),
            micro=batch.micro,
            accumulation=batch.accumulation,
            seed=cell.seed,
            precision=precision,
            checkpoint_every=train.checkpoint_every,
        )

    @classmethod
    def for_base(cls, pretrain: Pretrain) -> Recipe:
        """A tiny base policy trained natively (`backbones.<name>.pretrain`), in fp32."""
        return cls(
            steps=pretrain.steps,
            lr=pretrain.lr,
            weight_decay=pretrain.weight_decay,
            micro=pretrain.batch,
            seed=pretrain.seed,
            checkpoint_every=pretrain.checkpoint_every,
        )


@dataclasses.dataclass
class Fitted:
    losses: list[float]  # mean loss of each optimizer step
    resumed_from: int  # the step a checkpoint was restored at (0: from scratch)
    wall_s: float  # this process's training time
    first_step_s: float = 0.0  # of which the first step (warm-up, allocation)
    steps_run: int = 0  # optimizer steps this process ran

    def s_per_step(self) -> float | None:
        """Seconds per optimizer step after the first (None: fewer than two steps ran)."""
        if self.steps_run < 2:
            return None
        return round((self.wall_s - self.first_step_s) / (self.steps_run - 1), 4)


def fit(
    policy,
    preprocessor,
    windows,
    recipe: Recipe,
    device: str,
    checkpoints: Path | None = None,
    vision=None,
    grids=None,
    progress=lambda it, desc: it,
    log=print,
) -> Fitted:
    """Train the parameters of `policy` that require grad on `windows` (a WindowDataset).

    `grids`: a GridCache / ConstantGrid whose encoder grids `vision` (the cell's GraftedVision)
    uses instead of running its encoder, or None. `checkpoints`: the folder to checkpoint into
    and resume from (None, or a recipe without `checkpoint_every`: neither)."""
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=recipe.lr, weight_decay=recipe.weight_decay, betas=tuple(recipe.betas))
    scaler = grad_scaler(device, recipe.precision)
    ckpt = Checkpointer(checkpoints) if checkpoints is not None and recipe.checkpoint_every else None
    start, losses = ckpt.restore(policy, opt, scaler) if ckpt else (0, [])
    if start:
        log(f"resuming at step {start}/{recipe.steps} from {ckpt.latest().name}")
    policy.train()
    feed = _micro_batches(preprocessor, windows, recipe, start, vision, grids, device)
    upcoming = next(feed, None)
    unread: list[torch.Tensor] = []  # step losses still on the device: read in one copy (_read_losses)
    t0 = time.perf_counter()
    first_step_s = 0.0
    for step in progress(range(start, recipe.steps), "train"):
        opt.zero_grad(set_to_none=True)
        # float64 on the device, summed in the order Python summed loss.item() / accum: the same bits
        step_loss = torch.zeros((), dtype=torch.float64, device=device)
        for _ in range(recipe.accumulation):
            batch, cached = upcoming
            with cached, autocast(device, recipe.precision):
                loss, _ = policy.forward(batch)
            scaler.scale(loss / recipe.accumulation).backward()
            upcoming = next(feed, None)  # the host prepares the next micro-batch while the device runs this one
            step_loss += loss.detach().double() / recipe.accumulation
        scaler.step(opt)
        scaler.update()
        if step == start:  # one sync per run: the first step (warm-up, allocation) timed apart
            _synchronize(device)
            first_step_s = time.perf_counter() - t0
        unread.append(step_loss)
        if len(unread) >= LOSS_READ_EVERY:
            _read_losses(unread, losses)
        if ckpt and ((step + 1) % recipe.checkpoint_every == 0 or step + 1 == recipe.steps):
            _read_losses(unread, losses)
            ckpt.save(step + 1, policy, opt, scaler, losses)
    _read_losses(unread, losses)
    _synchronize(device)
    return Fitted(losses, start, round(time.perf_counter() - t0, 3), round(first_step_s, 3), recipe.steps - start)


LOSS_READ_EVERY = 50  # optimizer steps between two reads of the step losses (one host sync each)


def _read_losses(unread: list[torch.Tensor], losses: list[float]) -> None:
    """Move the step losses still on the device to `losses`, in one copy, and empty `unread`."""
    if unread:
        losses.extend(torch.stack(unread).tolist())
        unread.clear()


def _micro_batches(preprocessor, windows, recipe: Recipe, start: int, vision, grids, device: str):
    """(processed batch, encoder-grid context) of every micro-batch from optimizer step `start` on,
    in training order: the windows `batch_indices` draws, collated and run through the policy's
    preprocessor (which moves them to the device), with the cached encoder grids they need, sent
    to a GPU from pinned memory without blocking (bench/host_syncs.py counted the blocking copy)."""
    micro = recipe.micro
    for step in range(start, recipe.steps):
        picks = [int(i) for i in batch_indices(recipe.seed, len(windows), step, micro * recipe.accumulation)]
        for m in range(recipe.accumulation):
            part = picks[m * micro : (m + 1) * micro]
            batch = preprocessor(collate([windows[i] for i in part]))
            cached = (
                vision.precomputed(_to_device(grids.per_camera([int(windows.starts[i]) for i in part]), device))
                if grids is not None
                else contextlib.nullcontext()
            )
            yield batch, cached


def _to_device(tensors: list[torch.Tensor], device: str) -> list[torch.Tensor]:
    if torch.device(device).type != "cuda":
        return tensors
    return [t if t.is_cuda else t.pin_memory().to(device, non_blocking=True) for t in tensors]


class Checkpointer:
    """Resume state in safetensors + JSON (see the module docstring); the newest checkpoint only."""

    TRAINABLE, OPTIMIZER, RNG, STATE = "trainable.safetensors", "optimizer.safetensors", "rng.safetensors", "state.json"

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def save(self, step: int, policy, opt, scaler, losses: list) -> None:
        from safetensors.torch import save_file

        tmp = self.folder / f".step-{step}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        save_file(trainable_state(policy), tmp / self.TRAINABLE)
        tensors, optimizer = _split_optimizer_state(opt.state_dict())
        save_file(tensors, tmp / self.OPTIMIZER)
        save_file(_rng_state(), tmp / self.RNG)
        (tmp / self.STATE).write_text(
            json.dumps(
                {"step": step, "losses": losses, "optimizer": optimizer, "grad_scaler": scaler.state_dict()},
                sort_keys=True,
            )
        )
        final = self.folder / f"step-{step:07d}"
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)  # a checkpoint folder is complete or absent, never half-written
        for old in sorted(self.folder.glob("step-*"))[:-1]:  # keep the newest only
            shutil.rmtree(old)

    def latest(self) -> Path | None:
        done = sorted(self.folder.glob("step-*"))
        return done[-1] if done else None

    def restore(self, policy, opt, scaler) -> tuple[int, list]:
        from safetensors.torch import load_file

        ckpt = self.latest()
        if ckpt is None:
            return 0, []
        state = json.loads((ckpt / self.STATE).read_text())
        params = dict(policy.named_parameters())
        for name, value in load_file(ckpt / self.TRAINABLE).items():
            params[name].data.copy_(value)
        opt.load_state_dict(
            _join_optimizer_state(
                load_file(ckpt / self.OPTIMIZER), state["optimizer"], opt.state_dict()["param_groups"]
            )
        )
        if state["grad_scaler"]:
            scaler.load_state_dict(state["grad_scaler"])
        _set_rng_state(load_file(ckpt / self.RNG))
        return state["step"], state["losses"]


def _split_optimizer_state(sd: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """An optimizer state_dict -> ({"<param>/<name>": tensor}, JSON: param groups and non-tensor state)."""
    tensors, scalars = {}, {}
    for index, per_param in sd["state"].items():
        for name, value in per_param.items():
            if isinstance(value, torch.Tensor):
                tensors[f"{index}/{name}"] = value.detach().cpu().clone().contiguous()
            else:
                scalars.setdefault(str(index), {})[name] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _join_optimizer_state(tensors: dict[str, torch.Tensor], doc: dict, current_groups: list[dict]) -> dict:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        index, name = key.split("/", 1)
        state.setdefault(int(index), {})[name] = value
    for index, values in doc["scalars"].items():
        state.setdefault(int(index), {}).update(values)
    # JSON has no tuples: give each group value back the type the optimizer built it with (betas)
    groups = [
        {k: tuple(v) if isinstance(mine.get(k), tuple) else v for k, v in saved.items()}
        for saved, mine in zip(doc["param_groups"], current_groups, strict=False)
    ]
    return {"state": state, "param_groups": groups}


def _rng_state() -> dict[str, torch.Tensor]:
    out = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        out.update({f"cuda/{i}": s for i, s in enumerate(torch.cuda.get_rng_state_all())})
    return out


def _set_rng_state(saved: dict[str, torch.Tensor]) -> None:
    torch.set_rng_state(saved["torch"])
    cuda = [saved[k] for k in sorted((k for k in saved if k.startswith("cuda/")), key=lambda k: int(k.split("/")[1]))]
    if cuda:
        torch.cuda.set_rng_state_all(cuda)


def save_result(built, out: Path, summary: dict) -> None:
    """A train artifact: the trained tensors, the graft, and the (deterministic) run summary."""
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
        raise RuntimeError(
            f"{train_dir}: trained tensors {sorted(set(state) ^ expected)[:4]} do not match the cell's graft"
        )
    for name, value in state.items():
        params[name].data.copy_(value.to(params[name].device))


def fit_node(ctx, built, data, recipe: Recipe, device: str, **kwargs) -> Fitted:
    """`fit` on a stage node's training windows: checkpoints in the node's scratch folder (a
    killed run resumes), progress and log through the node's context, and what the run cost
    (wall time, resume point, device, peak memory) as the node's notes, not in its outputs."""
    checkpoints = ctx.scratch / "checkpoints" if ctx.scratch is not None else None
    fitted = fit(
        built.policy,
        built.preprocessor,
        data.windows("train"),
        recipe,
        device,
        checkpoints,
        progress=ctx.progress,
        log=ctx.log,
        **kwargs,
    )
    ctx.note(
        wall_s=fitted.wall_s,
        first_step_s=fitted.first_step_s,
        s_per_step=fitted.s_per_step(),
        resumed_from=fitted.resumed_from,
        device=device,
        **peak_memory_mb(device),
    )
    return fitted
