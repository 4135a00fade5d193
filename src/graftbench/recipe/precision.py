"""Numeric precision of a run: the profile's `train.precision` ({cuda: bf16, cpu: fp32}, or one value
for every device), resolved for the device the run is on.

  fp32   no autocast
  bf16   torch.autocast(device, bfloat16)
  fp16   torch.autocast(device, float16), with a gradient scaler when training (loss scaling keeps
         fp16 gradients from underflowing)

Beside the autocast, each backbone's frozen weights are held in a compute dtype (`compute_dtype`):
on CUDA the profile's `backbones.<name>.cuda_dtype` (a frozen constant, freeze.yaml `cuda_dtype`),
on any other device what the device's precision says (bf16 -> bf16, fp32 or fp16 -> fp32: on CPU
the weights follow the autocast, so an fp32 CPU run is fp32 throughout and bitwise reproducible).
The cast happens once, when the checkpoint is loaded (backbones.loading.load_base_file).
"""

from __future__ import annotations

import contextlib

import torch

PRECISIONS = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}


def resolve(setting, device: str) -> str:
    """`train.precision` (one name, or the schema's per-device `Precision`) for `device` ("cuda" /
    "cpu"); raises ValueError naming what is wrong."""
    value = setting if isinstance(setting, str) else getattr(setting, device, None)
    if value is None:
        raise ValueError(f"no precision for device '{device}'")
    if value not in PRECISIONS:
        raise ValueError(f"{value!r} is not one of {sorted(PRECISIONS)}")
    return value


def autocast(device: str, precision: str):
    """The autocast context of `precision` on `device` (a no-op for fp32)."""
    dtype = PRECISIONS[precision]
    return contextlib.nullcontext() if dtype is None else torch.autocast(device, dtype=dtype)


def grad_scaler(device: str, precision: str) -> torch.amp.GradScaler:
    """Loss scaling for fp16; a pass-through (scale, step and update change nothing) otherwise."""
    return torch.amp.GradScaler(device, enabled=precision == "fp16")


def compute_dtype(cuda_dtype: str, setting, device: str) -> str:
    """The dtype ("fp32" / "bf16") a backbone's frozen weights are held in on `device` (see the module
    docstring). A bf16 layout on CUDA needs bf16 autocast there: the fp32 trainable modules beside
    the bf16 frozen ones (SmolVLA's native connector reads the bf16 tower) meet in autocast's matmuls.
    Raises ValueError naming what is wrong."""
    if cuda_dtype not in ("fp32", "bf16"):
        raise ValueError(f"{cuda_dtype!r} is not one of ['bf16', 'fp32']")
    if cuda_dtype == "bf16" and resolve(setting, "cuda") != "bf16":
        raise ValueError(
            f"bf16 weights need bf16 autocast on CUDA, and train.precision gives {resolve(setting, 'cuda')}"
        )
    if device == "cuda":
        return cuda_dtype
    return "bf16" if resolve(setting, device) == "bf16" else "fp32"
