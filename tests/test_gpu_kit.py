"""`make gpu-kit` end to end (slow; docs/gpu-node.md): the wheelhouse for an offline GPU node whose
Python already has torch.

1. builds the kit (scripts/gpu_kit.py) into a temporary folder (PyPI is reachable here and in CI:
   about a minute, most of it downloading); checks its size ceiling and that no torch, torchvision,
   torchcodec, triton, nvidia-* or cuda-* wheel (and none of the heavy packages it leaves out) is
   in it;
2. makes a "node": a fresh environment holding only the locked torch and torchvision and their own
   requirements, installed from uv's cache with `uv sync --frozen --offline` (scripts/setup.sh
   filled that cache on this machine: nothing is downloaded);
3. runs the kit's install.sh against the node's interpreter with no index (pip --no-index, no
   find-links but the kit, no pip configuration), then, from the repository checkout, the
   imports the check's path makes lazily, `python -m graftbench.cli --help` and
   `bench/gpu_check.py --self-test` (skipped, saying so, while the check has no --self-test).

Each phase's time goes to the terminal (`gpu-kit:` lines).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import time
import tomllib
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow

SCRIPT = ROOT / "scripts" / "gpu_kit.py"
NODE = ("torch", "torchvision")  # what the node provides (with their own requirements)
# imported lazily (inside functions) on the check's path: the stages fetch..evaluate and the check's
# own set-up; the kit must bring each of them
LAZY_IMPORTS = [
    "graftbench.cli",
    "stages.fetch",
    "stages.split",
    "stages.frames",
    "stages.features",
    "stages.backbone",
    "stages.train",
    "stages.evaluate",
    "lerobot.policies.smolvla",
    "lerobot.policies.pi05",
    "lerobot.datasets.lerobot_dataset",
    "transformers",
    "timm",
    "peft",
    "accelerate",
    "draccus",
    "datasets.fingerprint",
    "safetensors.torch",
    "huggingface_hub",
    "mcap.writer",
    "pyarrow.parquet",
    "PIL",
    "yaml",
    "lerobot_policy_graftbench",
]
LEFT_OUT = ["rerun", "jax", "matplotlib", "torchcodec"]  # not in the kit, not on the node: must not import


def _gpu_kit():
    spec = importlib.util.spec_from_file_location("gpu_kit", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _python() -> str:
    return subprocess.run([ROOT / "scripts" / "find-python"], check=True, capture_output=True, text=True).stdout.strip()


def _uv() -> str:
    uv = shutil.which("uv") or str(ROOT / ".tools" / "uv" / "bin" / "uv")
    if not Path(uv).is_file():
        pytest.fail("no uv: run scripts/setup.sh (make setup) first")
    return uv


def _say(request, line: str) -> None:
    """A timing line on the terminal, past pytest's capture."""
    capman = request.config.pluginmanager.get_plugin("capturemanager")
    if capman is None:
        print(f"gpu-kit: {line}", flush=True)
        return
    with capman.global_and_fixture_disabled():
        print(f"\ngpu-kit: {line}", flush=True)


def _run(cmd, timeout, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    assert (
        proc.returncode == 0
    ), f"{' '.join(map(str, cmd))} exited {proc.returncode}:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return proc


def torch_closure() -> set[str]:
    """The lock's torch and torchvision with everything they need (extras followed: torch's CUDA
    libraries come through cuda-toolkit's extras): what a node's own torch install brings."""
    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    pkgs = {p["name"]: p for p in lock["package"]}
    seen: set[tuple[str, tuple[str, ...]]] = set()
    todo = [(n, ()) for n in NODE]
    while todo:
        name, extras = todo.pop()
        if (name, extras) in seen:
            continue
        seen.add((name, extras))
        deps = list(pkgs[name].get("dependencies", []))
        for extra in extras:
            deps += pkgs[name].get("optional-dependencies", {}).get(extra, [])
        todo += [(d["name"], tuple(d.get("extra", ()))) for d in deps]
    return {name for name, _ in seen}


@pytest.fixture(scope="module")
def kit(tmp_path_factory, request):
    out = tmp_path_factory.mktemp("gpu-kit") / "kit"
    t = time.time()
    proc = _run([_python(), SCRIPT, "--out", out], timeout=1200, cwd=ROOT)
    summary = [line.split(": ", 1)[1] for line in proc.stdout.splitlines() if "MB in all" in line]
    _say(request, f"kit built in {time.time() - t:.0f} s: {summary[0] if summary else proc.stdout[-300:]}")
    return out, proc.stdout


def test_the_kit_holds_the_locked_closure_without_torch_within_its_ceiling(kit):
    out, log = kit
    gk = _gpu_kit()
    wheels = sorted(out.glob("*.whl"))
    names = {gk.norm(w.name.split("-")[0]) for w in wheels}
    assert not [n for n in names if gk.FORBIDDEN.match(n)], "a torch/CUDA wheel is in the kit"
    assert not names & {gk.norm(n) for n in gk.EXCLUDED_DISTS}, "an excluded package is in the kit"
    for must in ("lerobot", "transformers", "huggingface-hub", "timm", "safetensors", "accelerate", "draccus"):
        assert must in names
    assert {"graftbench", "lerobot-policy-graftbench"} <= names
    total = sum(w.stat().st_size for w in wheels)
    assert total <= gk.CEILING_MB * 1e6, f"{total / 1e6:.0f} MB, over the {gk.CEILING_MB} MB ceiling"
    assert f"{total / 1e6:.1f} MB in all" in log

    reqs = [line.split()[0] for line in (out / "requirements.txt").read_text().splitlines() if line[:1].isalnum()]
    assert len(reqs) == len(wheels) == len(names)
    assert "transformers==5.5.4" in reqs  # lerobot 0.6.1 needs < 5.6: the kit pins the locked one
    meta = json.loads((out / "kit.json").read_text())
    assert meta["python"] == "3.12" and meta["torch"] and meta["torchvision"]
    assert os.access(out / "install.sh", os.X_OK)
    # every locked version of what the kit holds is the lock's
    locked = {p["name"]: p["version"] for p in tomllib.loads((ROOT / "uv.lock").read_text())["package"]}
    for req in reqs:
        name, version = req.split("==")
        assert locked.get(name, version) == version, req


def test_the_kit_installs_offline_over_a_torch_only_python_and_runs_the_check(kit, tmp_path, request):
    out, _ = kit
    uv = _uv()
    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    every = {p["name"] for p in lock["package"] if "registry" in p["source"]}
    node = tmp_path / "node"
    skip = [a for name in sorted(every - torch_closure()) for a in ("--no-install-package", name)]
    t = time.time()
    env = dict(os.environ, UV_PROJECT_ENVIRONMENT=str(node), UV_PYTHON_DOWNLOADS="never")
    sync = subprocess.run(
        [uv, "sync", "--frozen", "--offline", "--no-dev", "--no-install-workspace", "--python", _python(), *skip],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if sync.returncode != 0:
        msg = f"the locked torch is not in uv's cache (run scripts/setup.sh first): {sync.stderr.strip()[-600:]}"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    listed = _run([uv, "pip", "list", "--python", node / "bin" / "python"], timeout=60, env=env).stdout
    assert "torch " in listed and "lerobot" not in listed and "transformers" not in listed, listed
    _say(request, f"node (torch, torchvision from uv's cache) in {time.time() - t:.0f} s")

    venv = tmp_path / "venv"
    offline = dict(os.environ, PIP_NO_INDEX="1", PIP_CONFIG_FILE=os.devnull)
    for var in ("PYTHONPATH", "PIP_FIND_LINKS", "PIP_INDEX_URL", "PIP_EXTRA_INDEX_URL"):
        offline.pop(var, None)
    t = time.time()
    proc = _run(["bash", out / "install.sh", venv, node / "bin" / "python"], timeout=1200, env=offline, cwd=tmp_path)
    _say(request, f"install.sh in {time.time() - t:.0f} s")
    assert re.search(r"torch +2\.11\.0 +node", proc.stdout) and re.search(
        r"lerobot +0\.6\.1 +kit", proc.stdout
    ), proc.stdout
    assert "warning" not in proc.stdout, proc.stdout
    vpy = venv / "bin" / "python"

    t = time.time()
    code = (
        "import importlib, sys\n"
        f"for m in {LAZY_IMPORTS!r}:\n"
        "    importlib.import_module(m)\n"
        "import graftbench, torch\n"
        "assert graftbench.__file__.startswith(sys.prefix), graftbench.__file__  # the kit's wheel\n"
        "assert not torch.__file__.startswith(sys.prefix), torch.__file__  # the node's\n"
        f"for m in {LEFT_OUT!r}:\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except ImportError:\n"
        "        continue\n"
        "    sys.exit(f'{m} imports: the node or the kit has it')\n"
    )
    in_repo = dict(offline, PYTHONPATH=str(ROOT))  # `stages` from the checkout, as the check has it
    _run([vpy, "-c", code], timeout=600, env=in_repo, cwd=ROOT)
    helped = _run([vpy, "-m", "graftbench.cli", "--help"], timeout=300, env=offline, cwd=ROOT)
    assert "run" in helped.stdout
    _say(request, f"lazy imports and graftbench --help in {time.time() - t:.0f} s")

    if "--self-test" not in (ROOT / "bench" / "gpu_check.py").read_text():
        pytest.skip("bench/gpu_check.py has no --self-test yet: installed and imported, the check not run")
    t = time.time()
    check = _run(
        [vpy, "bench/gpu_check.py", "--self-test", "--work", tmp_path / "check"], timeout=1800, env=offline, cwd=ROOT
    )
    _say(request, f"bench/gpu_check.py --self-test in {time.time() - t:.0f} s")
    assert "RESULT" in check.stdout, check.stdout[-3000:]
