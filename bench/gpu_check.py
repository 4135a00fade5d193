"""The GPU check: one prepared script for a GPU node that cannot reach the hub (docs/gpu-node.md).

    python bench/gpu_check.py [--steps 10] [--workers 4] [--work DIR]
    python bench/gpu_check.py --self-test        # the same phases on the CPU, tiny variants: minutes

It drives the pipeline's own stages (`graftbench run`: the cell set-up that train and evaluate
share, the features stage, the recipe's loop), never a parallel build of them, and reads what it
reports from the nodes' manifests (their notes: device, load time, seconds per step, peak memory):

0. `graftbench doctor`'s machine checks (torch's CUDA build, driver, GPU, bf16, GPU memory, free
   disk), as `doctor:` lines; a failing one ends the check in one RESULT line, exit 2;
1. writes the stand-in hub cache (graftbench.standins: the real repository ids, sizes and dtypes,
   random weights) for suite spatial, SigLIP-B, SmolVLA and pi0.5, and locks it like the paper
   profile; generates two profiles from the rehearsal profile (docs/rehearsal.md);
2. the sweep (`gpucheck-sweep`): every protocol the rehearsal registers for each backbone, one
   optimizer step, `token_grid` and the evaluation of the stand-in suite's validation windows, in
   the CUDA layout (frozen weights bf16 as lerobot holds them, trained tensors fp32, bf16
   autocast), pi0.5 at the rehearsal's declared depth; and the features stage on the GPU;
3. the timing (`gpucheck-timing`): P1 (cached encoder grids) and P2 (the encoder online, LoRA) of
   both backbones at full depth and the paper's batch, 1 + `--steps` optimizer steps each;
4. RESULT lines: each sweep cell ok or its one-line error; seconds per step, first step, load
   time and peak GPU memory per node; features images per second; and the 70-cell paper matrix's
   projected GPU-hours with loading, the features stage and evaluation counted, beside the targets
   (pi0.5 P1 run <= 10 min, SmolVLA run <= 2 min, matrix <= 6 GPU-hours on one H100).

Sized for under 8 minutes on one H100 (stand-ins about 3 minutes, most of it pi0.5's 14.5 GB
file; the sweep's nodes side by side on `--workers`). Random weights: the times and memory are
the real sizes' cost, the losses mean nothing. `--self-test` runs phases 2-4 on the CPU on the
smoke profile's tiny variants and synthetic suite (no stand-ins, no lock): a test of this script,
not a measurement, and its RESULT lines say so.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP, TIMING = "gpucheck-sweep", "gpucheck-timing"
PAPER_STEPS = 2000
PAPER_WINDOWS = {"train": 24913, "val": 6457}  # per suite (the paper's data section)
TARGETS = {"pi05": 10 * 60, "smolvla": 2 * 60}  # seconds per 2,000-step P1 run on one H100
TARGET_MATRIX_H = 6.0
SELF_TEST = "CPU self-test of the script, not a result"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10, help="timed optimizer steps after the first (default 10)")
    ap.add_argument("--workers", type=int, help="sweep nodes side by side (default 4; a self-test: 2)")
    ap.add_argument("--work", help="working folder (default: a new temporary one, removed at the end)")
    ap.add_argument("--self-test", action="store_true", help=SELF_TEST)
    args = ap.parse_args()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="gpu-check-"))
    hf_home = work / "hf"
    # huggingface_hub reads HF_HOME when it is first imported: set it before anything imports it
    os.environ.update(HF_HOME=str(hf_home), HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1")
    sys.path[:0] = [str(ROOT / "src"), str(ROOT)]
    t_start = time.time()
    try:
        if not args.self_test and not doctor_first(work):
            return 2
        repo = prepare(work, hf_home, args.self_test, 2 if args.self_test else args.steps)
        print(f"prepared in {time.time() - t_start:.0f} s", flush=True)
        sweep = run_profile(repo, work, SWEEP, "evaluate", args.workers or (2 if args.self_test else 4))
        timing = run_profile(repo, work, TIMING, "train", 1)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    report(sweep, timing, args, time.time() - t_start)
    return 0 if not sweep["failed"] and not timing["failed"] else 1


def doctor_first(work: Path) -> bool:
    """`graftbench doctor`'s machine checks against the paper's peaks at full depth, and free disk
    in `work` for the stand-ins (the rehearsal lock's total), as `doctor:` lines. False, after one
    RESULT line, when one fails. No hub token or paper lock is needed: the stand-ins are written here."""
    import yaml

    from graftbench import doctor, lock

    machine = doctor.probe_machine()
    unusable = doctor.cuda_unusable(machine)
    if unusable:
        print(f"RESULT gpu_check: doctor: no usable CUDA: {unusable.detail} (fix: {unusable.fix}): nothing measured")
        return False
    from graftbench.profile_schema import Profile

    typed = Profile.model_validate(yaml.safe_load((ROOT / "profiles" / "rehearsal.yaml").read_text()))
    full_depth = {b: c.model_copy(update={"layers": None}) for b, c in typed.backbones.items()}
    need = doctor.gpu_need(doctor.released_peaks(ROOT), full_depth)
    checks = doctor.machine_checks(machine, "bf16", need)
    doc = lock.load(ROOT, "rehearsal")
    if doc:
        stand_ins = sum(int(f["size"]) for e in doc["inputs"].values() for _, f in doctor.iter_files(e))
        free = doctor.free_bytes(work)
        ok = free >= stand_ins
        detail = f"{work}: {doctor.fmt_gb(free)} free; the stand-ins take up to {doctor.fmt_gb(stand_ins)}"
        checks.append(
            doctor.Check("disk", "ok" if ok else "fail", detail, "" if ok else "give --work DIR on a disk with room")
        )
    for check in checks:
        print(f"doctor: {check.line()}", flush=True)
    failed = [c for c in checks if c.failed]
    if failed:
        print(f"RESULT gpu_check: doctor: {'; '.join(c.sentence() for c in failed)}: nothing measured")
    return not failed


def prepare(work: Path, hf_home: Path, self_test: bool, steps: int) -> Path:
    """A repository copy with the two generated profiles (locked, unless a self-test), and the
    stand-ins they read."""
    import yaml

    repo = work / "repo"
    shutil.rmtree(repo, ignore_errors=True)
    repo.mkdir(parents=True)
    for name in ("pipeline.yaml", "freeze.yaml"):
        shutil.copy(ROOT / name, repo / name)
    for name in ("profiles", "paper", "data_hashes", "stages", "registry", "bases"):
        shutil.copytree(ROOT / name, repo / name, ignore=shutil.ignore_patterns("__pycache__", "*.lock.json"))
    (repo / "src").symlink_to(ROOT / "src")  # a registry entry's code is found there, as in the checkout
    base = yaml.safe_load((ROOT / "profiles" / ("smoke.yaml" if self_test else "rehearsal.yaml")).read_text())
    sweep, timing = sweep_profile(base, self_test), timing_profile(base, self_test, steps)
    for prof in (sweep, timing):
        (repo / "profiles" / f"{prof['name']}.yaml").write_text(yaml.safe_dump(prof, sort_keys=False))
    if self_test:
        return repo
    from graftbench import lock, standins

    t0 = time.time()
    needed = [standins.SPATIAL, standins.timm_repo("siglip_base"), standins.SMOLVLA, standins.PI05]
    standins.write(hf_home, needed, log=lambda m: print(m, flush=True))
    print(f"stand-ins in {time.time() - t0:.0f} s", flush=True)
    for prof in (sweep, timing):
        from graftbench.profile_schema import Profile

        lock.lock(Profile.model_validate(prof), prof["name"], repo, hf_home=hf_home, log=lambda m: print(m, flush=True))
    return repo


def _common(base: dict, name: str, self_test: bool) -> dict:
    """What both generated profiles change in the base profile: one suite, the encoders the check
    does not load as random weights, threads for the node's cores."""
    prof = json.loads(json.dumps(base))
    prof["name"] = name
    prof["description"] = f"bench/gpu_check.py ({'self-test' if self_test else 'stand-ins'}; random weights)"
    prof["data"]["suites"] = {"spatial": prof["data"]["suites"]["spatial"]}
    for encoder, cfg in prof["encoders"].items():
        if encoder not in ("native", "siglip_base"):
            cfg["pretrained"] = False
    threads = 1 if self_test else max(1, min(8, os.cpu_count() or 1))
    for block in ("train", "features"):
        prof[block]["threads"] = threads
    prof["matrix"]["bases"] = [{"backbone": ["smolvla", "pi05"], "suite": "spatial"}]
    prof["matrix"]["features"] = [{"encoder": ENCODER[self_test], "suite": "spatial"}]
    prof.setdefault("freeze_overrides", {})["steps"] = (
        "bench/gpu_check.py: a check of the GPU path, not a run of the study"
    )
    prof["executor"] = {"require_cuda": not self_test, "local": {"workers": 1}}
    return prof


ENCODER = {False: "siglip_base", True: "repvit_m1"}  # the self-test's: the cheapest on a CPU


def sweep_profile(base: dict, self_test: bool) -> dict:
    """Every protocol of both backbones (those the rehearsal registers), one step each; pi0.5 at
    the rehearsal's declared depth. A self-test sweeps P1, P2 and native only (the quick tests run
    every protocol in this layout: tests/backbones/test_cuda_layout.py)."""
    prof = _common(base, SWEEP, self_test)
    enc = ENCODER[self_test]
    prof["train"].update(steps=1, steps_by_protocol={})
    if self_test:
        prof["matrix"]["runs"] = [
            {"protocol": ["P1", "P2"], "backbone": ["smolvla", "pi05"], "suite": "spatial", "encoder": enc, "seed": 42},
            {
                "protocol": "native",
                "backbone": ["smolvla", "pi05"],
                "suite": "spatial",
                "encoder": "native",
                "seed": 42,
            },
        ]
        return prof
    prof["matrix"]["runs"] = [
        {
            "protocol": ["P1", "zero_image", "shuffled_image", "P2"],
            "backbone": ["smolvla", "pi05"],
            "suite": "spatial",
            "encoder": enc,
            "seed": 42,
        },
        {
            "protocol": ["native", "native_through_interface"],
            "backbone": ["smolvla", "pi05"],
            "suite": "spatial",
            "encoder": "native",
            "seed": 42,
        },
        {
            "protocol": ["avgpool_ablation", "attnpool", "perceiver"],
            "backbone": "smolvla",
            "suite": "spatial",
            "encoder": enc,
            "seed": 42,
        },
    ]
    return prof


def timing_profile(base: dict, self_test: bool, steps: int) -> dict:
    """P1 and P2 of both backbones at full depth and the paper's batch, 1 + `steps` steps."""
    prof = _common(base, TIMING, self_test)
    prof["backbones"]["pi05"].pop("layers", None)
    prof["train"].update(steps=1 + steps, steps_by_protocol={})
    protocols = ["P1"] if self_test else ["P1", "P2"]
    prof["matrix"]["runs"] = [
        {
            "protocol": protocols,
            "backbone": ["smolvla", "pi05"],
            "suite": "spatial",
            "encoder": ENCODER[self_test],
            "seed": 42,
        }
    ]
    return prof


def run_profile(repo: Path, work: Path, profile: str, stage: str, workers: int) -> dict:
    """`graftbench run <stage>` of a generated profile -> {"report": what ran and failed, "nodes":
    {label: manifest}, "failed": {label: one line}, "wall_s"}."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), str(ROOT)]))
    store, results = work / "store", work / "results"
    cmd = [sys.executable, "-m", "graftbench.cli", "run", stage, "--profile", profile, "--exploratory", "--json"]
    cmd += ["--workers", str(workers), "--root", str(repo), "--store", str(store), "--results", str(results)]
    t0 = time.time()
    proc = subprocess.run(cmd, env=env, cwd=repo, capture_output=True, text=True)
    wall = time.time() - t0
    try:
        report = json.loads(proc.stdout)
    except json.JSONDecodeError:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"RESULT gpu_check: `graftbench run {stage} --profile {profile}` failed: {last}") from None
    failed = {label: str(msg).splitlines()[-1] if msg else "failed" for label, msg in report.get("failed", {}).items()}
    index = results / profile / "artifacts.json"
    folders = json.loads(index.read_text()) if index.is_file() else {}
    nodes = {}
    for label, outputs in folders.items():  # each node's output folder; its manifest beside it
        manifest = Path(outputs).parent / "manifest.json"
        if manifest.is_file():
            nodes[label] = {**json.loads(manifest.read_text()), "outputs": outputs}
    counts = ", ".join(f"{k} {len(report.get(k) or [])}" for k in ("ran", "reused", "failed", "skipped"))
    print(f"{profile}: {counts} in {wall:.0f} s", flush=True)
    return {"report": report, "nodes": nodes, "failed": failed, "wall_s": wall}


def _cell(label: str) -> dict:
    """'train[backbone=pi05,...]' -> {"stage": "train", "backbone": "pi05", ...}."""
    stage, _, rest = label.partition("[")
    cell = dict(part.split("=", 1) for part in rest.rstrip("]").split(",") if "=" in part)
    return {"stage": stage, **cell}


def _facts(manifest: dict) -> dict:
    """A node's measured facts: its notes and what the engine recorded of its execution."""
    execution = manifest.get("execution", {})
    notes = execution.get("notes", {})
    load = (notes.get("backbone_load") or {}).get("load_s")
    return {
        "wall_s": execution.get("wall_s"),
        "device": notes.get("device"),
        "load_s": load,
        "s_per_step": notes.get("s_per_step"),
        "first_step_s": notes.get("first_step_s"),
        "peak_gpu_mb": execution.get("peak_gpu_mb", notes.get("gpu_peak_mb")),
        "peak_rss_mb": execution.get("peak_rss_mb"),
        "images_per_s": notes.get("images_per_s"),
        "compute_dtype": notes.get("compute_dtype"),
    }


def report(sweep: dict, timing: dict, args, wall: float) -> None:
    tag = f" ({SELF_TEST})" if args.self_test else ""
    for phase in (sweep, timing):
        for label, line in sorted(phase["failed"].items()):
            print(f"RESULT cell={label} ok=false error={json.dumps(line)}{tag}")
    for label, manifest in sorted(sweep["nodes"].items()):
        c, f = _cell(label), _facts(manifest)
        if c["stage"] in ("train", "evaluate"):
            print(
                f"RESULT cell={label} ok=true device={f['device']} compute_dtype={f['compute_dtype']} "
                f"load_s={f['load_s']} wall_s={f['wall_s']} peak_gpu_mb={f['peak_gpu_mb']}{tag}"
            )
        elif c["stage"] == "features":
            print(
                f"RESULT features encoder={c.get('encoder')} device={f['device']} images_per_s={f['images_per_s']}{tag}"
            )
    rates = {}
    for label, manifest in sorted(timing["nodes"].items()):
        c, f = _cell(label), _facts(manifest)
        if c["stage"] != "train":
            continue
        rates[(c["backbone"], c["protocol"])] = f
        run_min = f["s_per_step"] * PAPER_STEPS / 60 if f["s_per_step"] else None
        target = TARGETS.get(c["backbone"]) if c["protocol"] == "P1" else None
        print(
            f"RESULT timing backbone={c['backbone']} protocol={c['protocol']} s_per_step={f['s_per_step']} "
            f"first_step_s={f['first_step_s']} load_s={f['load_s']} peak_gpu_mb={f['peak_gpu_mb']} "
            f"run_min={None if run_min is None else round(run_min, 1)}"
            + (f" target_min={target / 60:.0f}" if target else "")
            + tag
        )
    projection = project(sweep, rates)
    print(
        f"RESULT matrix paper_gpu_hours={projection['total_h']} train_h={projection['train_h']} "
        f"load_h={projection['load_h']} features_h={projection['features_h']} evaluate_h={projection['evaluate_h']} "
        f"target_h={TARGET_MATRIX_H} check_wall_s={wall:.0f}{tag}"
    )


def project(sweep: dict, rates: dict) -> dict:
    """The paper matrix's GPU-hours: per train cell 2,000 steps at the timing's rate (P1's for the
    cells that read cached grids, P2's, an upper bound, for those that run the encoder online),
    two backbone loads (train, evaluate), an evaluation of the paper's validation windows at the
    sweep's rate per window; per features node the paper's window-start frames x 2 cameras at the
    sweep's images per second."""
    from graftbench.recipe import grid_cache

    cells, features_nodes = paper_nodes()
    hours = {"train_h": 0.0, "load_h": 0.0, "evaluate_h": 0.0, "features_h": 0.0}
    eval_s_per_window = _eval_rates(sweep)
    for cell in cells:
        b = cell.backbone
        mode = "P1" if grid_cache.cacheable(cell.protocol)[0] else "P2"
        rate = rates.get((b, mode)) or {}
        hours["train_h"] += (rate.get("s_per_step") or 0) * PAPER_STEPS / 3600
        hours["load_h"] += 2 * (rate.get("load_s") or 0) / 3600
        hours["evaluate_h"] += eval_s_per_window.get(b, 0) * PAPER_WINDOWS["val"] / 3600
    ips = [f["images_per_s"] for f in map(_facts, sweep["nodes"].values()) if f["images_per_s"]]
    images = sum(PAPER_WINDOWS.values()) * 2
    hours["features_h"] = len(features_nodes) * images / max(ips) / 3600 if ips else 0.0
    out = {k: round(v, 2) for k, v in hours.items()}
    out["total_h"] = round(sum(hours.values()), 2)
    return out


def _eval_rates(sweep: dict) -> dict[str, float]:
    """{backbone: evaluation seconds per validation window}, from the sweep's P1 evaluate nodes
    (wall time less the backbone load, over the windows the row counts)."""
    out = {}
    for label, manifest in sweep["nodes"].items():
        c, f = _cell(label), _facts(manifest)
        if c["stage"] != "evaluate" or c.get("protocol") != "P1":
            continue
        row = Path(manifest["outputs"]) / "run.json"
        windows = json.loads(row.read_text())["n_windows"] if row.is_file() else None
        if windows and f["wall_s"]:
            out[c["backbone"]] = max(0.0, f["wall_s"] - (f["load_s"] or 0)) / windows
    return out


def paper_nodes() -> tuple[list, list]:
    """The paper profile's train cells and features nodes, as its plan has them."""
    from graftbench.engine.workspace import Workspace

    ws = Workspace(ROOT, "paper", store_root=Path(tempfile.mkdtemp(prefix="gpu-check-store-")))
    return [node.cell for node in ws.nodes["train"]], list(ws.nodes["features"])


if __name__ == "__main__":
    sys.exit(main())
