"""Peak GPU memory is each node's own: one worker runs many nodes, and without a reset every node
after a pi0.5 node reported pi0.5's peak. No GPU here: torch.cuda is replaced by a fake that keeps
a peak counter the way the CUDA caching allocator does (max since the last reset), served where
the engine looks for torch.cuda (stamp._cuda_in_use)."""

from __future__ import annotations

import json

import torch

from graftbench.engine import stamp


class FakeCuda:
    def __init__(self):
        self.peak, self.emptied, self.resets = 0, 0, 0

    def allocate(self, mb: int):
        self.peak = max(self.peak, mb * 2**20)

    def max_memory_allocated(self):
        return self.peak

    def reset_peak_memory_stats(self):
        self.peak, self.resets = 0, self.resets + 1

    def empty_cache(self):
        self.emptied += 1


def test_peak_gpu_memory_is_reset_per_node_and_recorded(toy, monkeypatch):
    cuda = FakeCuda()
    monkeypatch.setattr(stamp, "_cuda_in_use", lambda: cuda)
    # the toy's square cells "allocate" x GB each (a big node first), one process runs them all
    sizes = {1: 9000, 2: 100, 3: 500}
    import graftbench.engine.execute as execute

    original = execute._call_stage

    def call_stage(ws, node, entry, ctx, work):
        original(ws, node, entry, ctx, work)
        if node.cell:
            cuda.allocate(sizes[int(node.cell["x"])])

    monkeypatch.setattr(execute, "_call_stage", call_stage)
    report = toy.run(["square"])
    assert not report.failed and cuda.resets == cuda.emptied == len(report.ran) == 4  # gen and 3 squares
    peaks = {}
    for manifest_file in (toy.store / "objects").glob("*/manifest.json"):
        doc = json.loads(manifest_file.read_text())
        if doc.get("cell"):
            peaks[int(doc["cell"]["x"])] = doc["execution"]["peak_gpu_mb"]
    assert peaks == {x: float(mb) for x, mb in sizes.items()}, peaks


def test_no_gpu_peak_without_cuda(monkeypatch):
    """This process never initialised CUDA (the CPU runs): nothing to reset, no peak recorded."""
    monkeypatch.setattr(torch.cuda, "is_initialized", lambda: False)
    stamp.reset_peak_gpu()
    assert stamp.peak_gpu_mb() is None
