"""train / evaluate / controls on the smoke profile: results rows (deterministic outputs, provenance
and notes joined by the engine), MCAP logs, Rerun recordings, the grid cache's equivalence, and
bitwise resume after SIGKILL."""

from __future__ import annotations

import copy
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml

from graftbench.recipe import mcap_log
from graftbench.records import JoinedRow, ResultRow
from tests.conftest import ROOT, SMOKE_CELLS, out_dir, pinned_tag

# what run.json holds: only what the inputs determine (the typed record, graftbench.records)
RUN_KEYS = set(ResultRow.model_fields)
# what the engine joins into each line of the published log
PROVENANCE = set(JoinedRow.model_fields) - RUN_KEYS
TRAIN_KEYS = {"losses", "steps", "trainable_params", "token_grid", "encoder_path"}


def test_outputs_hold_only_what_the_inputs_determine(evaluated):
    for cell in SMOKE_CELLS.values():
        row = json.loads((out_dir(evaluated, "evaluate", cell) / "run.json").read_text())
        assert set(row) == RUN_KEYS, set(row) ^ RUN_KEYS
        summary = json.loads((out_dir(evaluated, "train", cell) / "train.json").read_text())
        assert set(summary) == TRAIN_KEYS, set(summary) ^ TRAIN_KEYS


def test_results_log_rows(evaluated):
    rows = [json.loads(line) for line in (evaluated.results_dir / "runs.jsonl").read_text().splitlines()]
    cells = {
        f"backbone={r['backbone']},suite={r['suite']},encoder={r['encoder']},seed={r['seed']},protocol={r['protocol']}"
        for r in rows
    }
    assert set(SMOKE_CELLS.values()) <= cells
    for r in rows:
        assert set(r) >= RUN_KEYS | PROVENANCE, (RUN_KEYS | PROVENANCE) - set(r)
        assert math.isfinite(r["val_mse"]) and r["val_mse"] > 0 and r["exploratory"] is False
        # which weights the encoder stands for: the pinned tag, never timm's default
        assert r["pretrained_tag"] == pinned_tag(r["encoder"]) and r["hf_hub_id"] == "timm/" + r["pretrained_tag"]
        assert r["encoder_pretrained"] is False  # smoke: random weights
        assert r["freeze_digest"] == evaluated.freeze_digest
        # the volatile facts, from the nodes' ctx.note: this cell's evaluate and its train
        assert r["notes"]["train"]["wall_s"] > 0 and r["notes"]["train"]["resumed_from"] == 0
        assert r["notes"]["train"]["peak_rss_mb"] > 0 and r["notes"]["evaluate"]["device"] in ("cpu", "cuda")
        # the frozen weights' dtype: in the row, and how the load held them in each node's notes
        assert r["compute_dtype"] == r["notes"]["train"]["compute_dtype"] == r["notes"]["evaluate"]["compute_dtype"]
        assert r["compute_dtype"] == ("bf16" if r["notes"]["evaluate"]["device"] == "cuda" else "fp32")
        n = sum(e["n"] for e in r["per_episode"].values())
        assert n == r["n_windows"] * 50 * 7
        assert sum(e["sse"] for e in r["per_episode"].values()) / n == pytest.approx(r["val_mse"], rel=1e-6)


def test_mcap_log_has_the_loss_curve_and_every_window(evaluated):
    folder = out_dir(evaluated, "evaluate", SMOKE_CELLS["smolvla"])
    row = json.loads((folder / "run.json").read_text())
    losses = mcap_log.read(folder / "run.mcap", "/train/loss")
    preds = mcap_log.read(folder / "run.mcap", "/eval/prediction")
    assert [m["step"] for m in losses] == list(range(1, row["steps"] + 1))
    assert len(preds) == row["n_windows"] and len(preds[0]["pred"]) == 50 and len(preds[0]["pred"][0]) == 7
    from mcap.reader import make_reader

    with open(folder / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}


def test_inspect_writes_a_rerun_recording(evaluated, tmp_path):
    from graftbench.inspect_run import write_rrd

    path = write_rrd(evaluated, SMOKE_CELLS["pi05"], None, tmp_path / "run.rrd")
    assert path.stat().st_size > 10_000
    assert path.read_bytes()[:4] == b"RRF2"


@pytest.mark.parametrize(
    "backbone,protocol", [("smolvla", "P1"), ("pi05", "P1"), ("smolvla", "attnpool"), ("pi05", "perceiver")]
)
def test_cached_tokens_give_the_same_loss_as_the_encoder(evaluated, backbone, protocol):
    """The grid cache is an optimisation, not a different model: same batch, same noise, any head."""
    from graftbench.recipe import grid_cache
    from graftbench.recipe.cell import build_cell, collate, features_of, graft_spec, load_data
    from graftbench.records import Cell

    axes = dict(kv.split("=") for kv in SMOKE_CELLS[backbone].split(","))
    cell = Cell(**{**axes, "seed": int(axes["seed"]), "protocol": protocol})
    prof = evaluated.profile.typed
    data = load_data(out_dir(evaluated, "split"), out_dir(evaluated, "frames"), cell.suite)
    feats = features_of(prof.data.features, data.chunk, prof.frames.size)
    bcfg = prof.backbones[backbone]
    built = build_cell(
        backbone,
        graft_spec(cell, bcfg, prof.encoders[cell.encoder], prof.train),
        bcfg,
        feats,
        data.norm_stats,
        "cpu",
    )
    features_dir = out_dir(evaluated, "features", f"suite={cell.suite},encoder={cell.encoder}")
    grids = grid_cache.GridCache(features_dir)
    windows = data.windows("train")
    batch = built.preprocessor(collate([windows[i] for i in range(4)]))
    frames = [int(windows.starts[i]) for i in range(4)]
    losses = []
    for cached in (False, True):
        torch.manual_seed(0)
        with built.vision.precomputed(grids.per_camera(frames)) if cached else torch.no_grad():
            losses.append(built.policy.forward(copy.deepcopy(batch))[0].item())
    assert losses[0] == pytest.approx(losses[1], rel=1e-5, abs=1e-6)


def test_uncacheable_protocols_say_why():
    from graftbench.recipe.grid_cache import cacheable

    for p in ("P1", "avgpool_ablation", "attnpool", "perceiver"):
        assert cacheable(p) == (True, "cached")
    assert cacheable("zero_image")[0] is True
    for p in ("shuffled_image", "P2", "native", "native_through_interface"):
        ok, why = cacheable(p)
        assert not ok and why


@pytest.mark.slow  # three runs of the cell in child processes, one of them killed: half a minute
def test_killed_training_resumes_bitwise(evaluated, tmp_path):
    """SIGKILL mid-run, run again: the result equals an uninterrupted run's, bit for bit (CPU)."""
    from safetensors.torch import load_file

    prof = yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text())
    prof["train"].update(steps=40, checkpoint_every=5)
    path = tmp_path / "resume.yaml"
    path.write_text(yaml.safe_dump(prof))
    cell = SMOKE_CELLS["smolvla"]
    store = evaluated.store.root
    cmd = [
        sys.executable,
        "-m",
        "graftbench.cli",
        "run",
        "train",
        "--profile",
        str(path),
        "--store",
        str(store),
        "--only",
        cell,
    ]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=ROOT)
    from graftbench.engine.workspace import Workspace

    ws = Workspace(ROOT, str(path), store_root=store)
    key = ws.store.read_ref(ws.profile.name, "train", cell)["key"]
    uninterrupted = load_file(ws.store.out_dir(key) / "trainable.safetensors")
    losses = json.loads((ws.store.out_dir(key) / "train.json").read_text())["losses"]

    proc = subprocess.Popen(cmd + ["--force"], env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoints = store / "scratch" / key / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline and not any(p.name >= "step-0000010" for p in checkpoints.glob("step-*")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = sorted(p.name for p in checkpoints.glob("step-*"))
    assert left and left[-1] < "step-0000040", f"the kill came too late: {left}"
    out = subprocess.run(cmd + ["--force"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "resuming at step" in out.stderr
    resumed = load_file(ws.store.out_dir(key) / "trainable.safetensors")
    assert resumed.keys() == uninterrupted.keys()
    assert all(torch.equal(resumed[k], uninterrupted[k]) for k in resumed)
    summary = json.loads((ws.store.out_dir(key) / "train.json").read_text())
    assert summary["losses"] == losses
    # a volatile fact: in the manifest (the node's ctx.note), not in the output
    assert ws.store.manifest(key).execution["notes"]["resumed_from"] > 0


def test_control_gaps_by_hand():
    from stages.controls import gaps

    base = {"backbone": "b", "suite": "s", "seed": 42}
    rows = [
        dict(base, protocol="P1", encoder="siglip_base", val_mse=0.10),
        dict(base, protocol="zero_image", encoder="siglip_base", val_mse=0.15),
        dict(base, protocol="shuffled_image", encoder="siglip_base", val_mse=0.12),
        dict(base, protocol="native", encoder="native", val_mse=0.08),
        dict(base, protocol="native_through_interface", encoder="native", val_mse=0.04),
    ]
    g = gaps(rows, "siglip_base", 42)["b/s"]
    assert g["vision_gap"] == pytest.approx(0.5) and g["shuffle_gap"] == pytest.approx(0.2)
    assert g["wrapper_gap"] == pytest.approx(-0.5)
    assert gaps(rows[:1], "siglip_base", 42)["b/s"]["vision_gap"] is None
    # the reference cell comes from the arguments (freeze.yaml's study.controls), not from the code
    assert gaps(rows, "siglip_base", 43)["b/s"]["vision_gap"] is None
    assert gaps(
        [dict(r, encoder="dinov2_small") if r["encoder"] == "siglip_base" else r for r in rows], "dinov2_small", 42
    )["b/s"]["vision_gap"] == pytest.approx(0.5)


def test_controls_note_comes_from_the_fetched_data():
    from stages.controls import synthetic_note

    assert "spatial" in synthetic_note({"spatial": {"kind": "synthetic"}, "object": {"kind": "hub"}})
    assert "object" not in synthetic_note({"spatial": {"kind": "synthetic"}, "object": {"kind": "hub"}})
    assert synthetic_note({"spatial": {"kind": "hub"}}) == ""
