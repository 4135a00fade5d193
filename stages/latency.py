"""latency: each candidate encoder's batch-1 forward time, for the confound analysis.

Median of `latency.iterations` forwards of one 224x224 image (after `latency.warmup` untimed
ones), bf16 autocast on CUDA and fp32 on CPU, labelled with the device it ran on. Latency does
not depend on the weights, so the encoders are built with random weights (no download).
Parameter counts are the loaded encoders' (classifier removed), as in the confound table.
latency.json is the one measured output: its times are this run's, on the device its label names.
"""

from __future__ import annotations

import json
import platform
import statistics
import time

import torch

from graftbench.engine.context import StageContext
from graftbench.graft.encoders import NATIVE, build_encoder, parameter_count
from graftbench.recipe.precision import autocast

PRECISION = {"cuda": "bf16", "cpu": "fp32"}  # what the latency table reports, whatever the training precision


def device_label(device: str, threads: int) -> str:
    if device == "cuda":
        return f"{torch.cuda.get_device_name(0)} (CUDA, {PRECISION[device]} autocast)"
    return f"{platform.processor() or platform.machine()} CPU, {threads} thread(s), {PRECISION[device]}"


def measure(encoder, device: str, size: int, iterations: int, warmup: int, precision: str | None = None) -> float:
    """Median forward time in milliseconds of one (1, 3, size, size) image, under `precision`'s
    autocast (default: the table's, PRECISION)."""
    x = torch.rand(1, 3, size, size, device=device) * 2 - 1
    times = []
    with torch.no_grad(), autocast(device, precision or PRECISION[device]):
        for i in range(warmup + iterations):
            if device == "cuda":
                torch.cuda.synchronize()
            start = time.perf_counter()
            encoder(x)
            if device == "cuda":
                torch.cuda.synchronize()
            if i >= warmup:
                times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def run(ctx: StageContext) -> None:
    cfg = ctx.cfg.latency
    threads = cfg.threads
    torch.set_num_threads(threads)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    configured = ctx.cfg.encoders
    names = [e for e in configured if e != NATIVE]  # every candidate the profile configures
    result = {
        "device": device_label(device, threads),
        "size": cfg.size,
        "iterations": cfg.iterations,
        "warmup": cfg.warmup,
        "encoders": {},
    }
    for name in ctx.progress(names, "encoders"):
        encoder = build_encoder(name, pretrained=False, pretrained_tag=configured[name].pretrained_tag)
        encoder = encoder.to(device)
        result["encoders"][name] = {
            "latency_ms": measure(encoder, device, cfg.size, cfg.iterations, cfg.warmup),
            "params_m": parameter_count(encoder) / 1e6,
            "pretrained_tag": encoder.pretrained_tag,  # the weights the table's other columns are of
            "hf_hub_id": encoder.hf_hub_id,
        }
        ctx.log(f"{name}: {result['encoders'][name]['latency_ms']:.2f} ms on {result['device']}")
    # not sorted: the encoders stay in the profile's order, which the latency table keeps
    (ctx.out / "latency.json").write_text(json.dumps(result, indent=1))
