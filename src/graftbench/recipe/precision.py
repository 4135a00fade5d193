"""Numeric precision of a run: the profile's `train.precision` ({cuda: bf16, cpu: fp32}, or one value
for every device), resolved for the device the run is on.

  fp32   no autocast
  bf16   torch.autocast(device, bfloat16)
  fp16   torch.autocast(device, float16), with a gradient scaler when training (loss scaling keeps
         fp16 gradients from underflowing)
"""

from __future__ import annotations

import contextlib

import torch

PRECISIONS = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}


def resolve(setting: str | dict, device: str) -> str:
    """`train.precision` for `device` ("cuda" / "cpu"); raises ValueError naming what is wrong."""
    value = setting.get(device) if isinstance(setting, dict) else setting
    if value is None:
        raise ValueError(f"no precision for device '{device}' (it names {sorted(setting)})")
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
