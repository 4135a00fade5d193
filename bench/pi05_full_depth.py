"""One pi0.5 P1 cell at full depth on CPU, from the real-size F32 stand-in: load peak, step time, peak.

    flock /tmp/graftbench-heavy.lock python bench/pi05_full_depth.py --hub /tmp/<you>/hub [--steps 1]

A documented one-off, not CI (docs/rehearsal.md, "pi0.5 at full depth"). The rehearsal profile
runs pi0.5 at 2 of its 18 Gemma layers; this runs the rehearsal's pi0.5 SigLIP P1 cell (suite
spatial, seed 42) with all 18:

1. the stand-ins it reads (graftbench.standins: lerobot/pi05_base all float32, 14.5 GB, the
   spatial dataset, SigLIP's weights) into `--hub`, unless they are up to date there;
2. a scratch copy of the repository with a generated profile (the rehearsal profile, full depth,
   `--steps` steps, that one cell), locked from the cache; the pipeline up to `features` and
   `backbone` (HF_HUB_OFFLINE=1), so the cell reads the real frame cache, split and SigLIP grids;
3. in a fresh child process, what the train stage does for the cell (`stages.train.cell_setup`'s
   calls: recipe.cell.build_cell at the locked commit, in the compute dtype recipe.precision
   gives for CPU, then recipe.train.fit): the peak resident memory when loading is done, then
   the optimizer steps' time and peak. `--compare-layers N` first does the load alone at N layers,
   with this code and, with `--old-src`, with another checkout's (the path before meta-device
   loading), for comparison.

Lerobot's own gradient checkpointing (PI05Config.gradient_checkpointing: the same gradients,
activations recomputed per layer) is on by default, since the 18-layer fp32 activations of a
micro-batch of 2 would not fit beside the weights on a 24 GB machine; `--no-checkpointing` turns
it off. Ends with one `RESULT pi05_full_depth ...` line (and one per comparison load). Random
weights: the times and memory are the real sizes' cost; the loss means nothing.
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
PROFILE = "fulldepth"
CELL = {"backbone": "pi05", "suite": "spatial", "encoder": "siglip_base", "seed": 42, "protocol": "P1"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hub", required=True, help="HF_HOME holding (or to receive) the stand-ins")
    ap.add_argument("--work", help="scratch folder (default: a new temporary one, removed at the end)")
    ap.add_argument("--steps", type=int, default=1, help="optimizer steps (default 1)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-checkpointing", action="store_true", help="keep every layer's activations")
    ap.add_argument("--compare-layers", type=int, help="also time the load alone at this depth")
    ap.add_argument("--old-src", help="another checkout's src/ whose loader the comparison also runs")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return _child(json.loads(args.child))

    hub = Path(args.hub).resolve()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="pi05-full-depth-"))
    os.environ.update(HF_HOME=str(hub), HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1")
    sys.path[:0] = [str(ROOT / "src"), str(ROOT)]
    context = _machine()
    try:
        t0 = time.time()
        repo = _prepare(work, hub, args.steps, args.threads)
        prepare_s = round(time.time() - t0)
        print(f"prepared in {prepare_s} s", flush=True)
        job = {"repo": str(repo), "work": str(work), "threads": args.threads, "steps": args.steps}
        if args.compare_layers:
            for label, src in [("meta", str(ROOT / "src"))] + ([("old", args.old_src)] if args.old_src else []):
                try:
                    r = _run_child({**job, "layers": args.compare_layers, "load_only": True, "src": src})
                except SystemExit as failed:  # a comparison that fails does not stop the full-depth run
                    r = {"failed": repr(str(failed))}
                print(f"RESULT pi05_load path={label} layers={args.compare_layers} " + _fields(r, context), flush=True)
        r = _run_child({**job, "layers": None, "load_only": False, "src": str(ROOT / "src"),
                        "checkpointing": not args.no_checkpointing})  # fmt: skip
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    print(f"RESULT pi05_full_depth layers=18 prepare_s={prepare_s} " + _fields(r, context), flush=True)
    return 0


def _fields(r: dict, context: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in {**r, **context}.items())


def _machine() -> dict:
    """The context the numbers are measured in: load average and available memory at the start."""
    load1 = os.getloadavg()[0]
    with open("/proc/meminfo") as f:
        avail = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:"))
    return {"load_avg_at_start": round(load1, 2), "mem_available_gb_at_start": round(avail / 2**20, 1)}


def _prepare(work: Path, hub: Path, steps: int, threads: int) -> Path:
    """Stand-ins, a repository copy with the generated profile, its lock, the stages up to features."""
    import yaml

    from graftbench import lock, standins

    t0 = time.time()
    standins.write(hub, [standins.PI05, standins.SPATIAL, standins.timm_repo("siglip_base")], log=print)
    print(f"stand-ins in {time.time() - t0:.0f} s", flush=True)
    repo = work / "repo"
    shutil.rmtree(repo, ignore_errors=True)
    repo.mkdir(parents=True)
    for name in ("pipeline.yaml", "freeze.yaml"):
        shutil.copy(ROOT / name, repo / name)
    for name in ("profiles", "paper", "data_hashes", "stages"):
        shutil.copytree(ROOT / name, repo / name, ignore=shutil.ignore_patterns("__pycache__", "*.lock.json"))
    prof = yaml.safe_load((ROOT / "profiles" / "rehearsal.yaml").read_text())
    prof["name"] = PROFILE
    prof["description"] = "one pi0.5 P1 cell at full depth (bench/pi05_full_depth.py; random weights)"
    prof["data"]["suites"] = {"spatial": prof["data"]["suites"]["spatial"]}
    prof["backbones"]["pi05"].pop("layers", None)  # full depth
    prof["backbones"]["smolvla"]["variant"] = "tiny"  # its bound constants stay; not a remote input, not run
    for name, cfg in prof["encoders"].items():
        if name not in ("native", "siglip_base"):
            cfg["pretrained"] = False
    prof["train"].update(steps=steps, threads=threads)
    prof["features"].update(threads=threads)
    prof["matrix"] = {
        "bases": [{"backbone": "pi05", "suite": "spatial"}],
        "features": [{"encoder": "siglip_base", "suite": "spatial"}],
        "runs": [CELL],
    }
    (repo / "profiles" / f"{PROFILE}.yaml").write_text(yaml.safe_dump(prof, sort_keys=False))
    from graftbench.profile_schema import Profile

    lock.lock(Profile.model_validate(prof), PROFILE, repo, hf_home=hub, log=print)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), str(ROOT)]))
    cmd = [sys.executable, "-m", "graftbench.cli", "run", "--profile", PROFILE, "features", "backbone"]
    cmd += ["--root", str(repo), "--store", str(work / "store"), "--results", str(work / "results")]
    proc = subprocess.run(cmd, env=env, cwd=repo, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"RESULT pi05_full_depth: the pipeline up to features failed: {proc.stderr.strip()[-2000:]}")
    return repo


def _run_child(job: dict) -> dict:
    """`job` in a fresh process (its peak memory is its own), with `job['src']` first on the path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([job["src"], str(ROOT)]), OMP_NUM_THREADS=str(job["threads"]))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--hub", os.environ["HF_HOME"], "--child", json.dumps(job)]
    proc = subprocess.run(cmd, env=env, cwd=job["repo"], stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"RESULT pi05_full_depth: the child failed (exit {proc.returncode}); its stderr is above")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _status_gb(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return round(int(line.split()[1]) / 2**20, 2)
    return float("nan")


def _guard(min_available_gb: float = 1.0) -> None:
    """Exit this process (code 137) if the machine's available memory drops under `min_available_gb`:
    on a shared machine, better this run fails than the kernel's OOM killer picks another process."""
    import threading

    def watch():
        while True:
            with open("/proc/meminfo") as f:
                avail = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:")) / 2**20
            if avail < min_available_gb:
                print(
                    f"pi05_full_depth: {avail:.1f} GB available, under {min_available_gb} GB: stopping", file=sys.stderr
                )
                os._exit(137)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()


def _child(job: dict) -> int:
    import torch
    import yaml

    _guard()

    from graftbench import remote
    from graftbench.recipe import grid_cache, precision
    from graftbench.recipe.cell import build_cell, features_of, graft_spec, load_data
    from graftbench.recipe.train import Recipe, fit

    torch.set_num_threads(job["threads"])
    repo, work = Path(job["repo"]), Path(job["work"])
    from graftbench.profile_schema import Profile
    from graftbench.records import Cell

    prof = Profile.model_validate(yaml.safe_load((repo / "profiles" / f"{PROFILE}.yaml").read_text()))
    cell = Cell(**CELL)
    folders = _artifacts(work)
    out_of = {
        p: next(f for label, f in folders.items() if label.startswith(p)) for p in ("split", "frames", "features[")
    }
    data = load_data(out_of["split"], out_of["frames"], "spatial")
    features = features_of(prof.data.features, data.chunk, prof.frames.size)
    bcfg = prof.backbones["pi05"].model_copy(update={"layers": job["layers"]})
    spec = graft_spec(cell, bcfg, prof.encoders["siglip_base"], prof.train)
    dtype = precision.compute_dtype(bcfg.cuda_dtype, prof.train.precision, "cpu")
    with remote.pinned(repo, PROFILE):
        t0 = time.perf_counter()
        remote.folder(bcfg.variant)  # the files checked against the lock (sha256), once per process
        check_s = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        built = build_cell(cell.backbone, spec, bcfg, features, data.norm_stats, "cpu", dtype)
    out = {
        "lock_check_s": check_s,
        "load_s": round(time.perf_counter() - t0, 1),
        "load_peak_rss_gb": _status_gb("VmHWM"),
        "params": sum(p.numel() for p in built.policy.parameters()),
        "held": ",".join(sorted({str(p.dtype).removeprefix("torch.") for p in built.policy.parameters()})),
    }
    if job["load_only"]:
        print(json.dumps(out))
        return 0
    from graftbench.engine.stamp import reset_peak_rss

    if job["checkpointing"]:
        built.policy.model.gradient_checkpointing_enable()  # lerobot's own (PI05Config.gradient_checkpointing)
    recipe = Recipe.for_cell(prof.train, bcfg.batch, cell, precision.resolve(prof.train.precision, "cpu"))
    times: list[float] = []

    def timed(iterable, desc):
        for item in iterable:
            t = time.perf_counter()
            yield item
            times.append(round(time.perf_counter() - t, 1))

    reset_peak_rss()
    windows = data.windows("train")
    fitted = fit(built.policy, built.preprocessor, windows, recipe, "cpu", vision=built.vision,
                 grids=grid_cache.GridCache(out_of["features["]), progress=timed)  # fmt: skip
    out.update(
        compute_dtype=dtype,
        trainable=sum(p.numel() for p in built.policy.parameters() if p.requires_grad),
        token_grid=built.token_grid(),
        steps=recipe.steps,
        micro=recipe.micro,
        accumulation=recipe.accumulation,
        checkpointing=int(job["checkpointing"]),
        step_s=",".join(str(t) for t in times),
        train_peak_rss_gb=_status_gb("VmHWM"),
        loss=round(fitted.losses[-1], 4),
        threads=job["threads"],
    )
    print(json.dumps(out))
    return 0


def _artifacts(work: Path) -> dict[str, Path]:
    """{node label: its output folder} (results/<profile>/artifacts.json)."""
    index = json.loads((work / "results" / PROFILE / "artifacts.json").read_text())
    out = {}
    for label, value in index.items():
        folder = Path(value if isinstance(value, str) else value["folder"])
        out[label] = folder / "out" if (folder / "out").is_dir() else folder
    return out


if __name__ == "__main__":
    sys.exit(main())
