"""`graftbench doctor` and the GPU profiles' preflight, on simulated machines: torch.cuda, torch's
build and the driver (cuda-bindings' cuDriverGetVersion and NVML) are monkeypatched, so no test
needs a GPU. Each broken machine gives its own FAIL line with a fix; a healthy one passes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch
import yaml
from huggingface_hub import constants

from graftbench import cli, doctor, lock
from graftbench.engine import schedule
from graftbench.engine.errors import GraftbenchError
from graftbench.engine.nodes import RunOptions
from graftbench.engine.workspace import Workspace
from graftbench.profile_schema import Profile
from tests.conftest import pinned_tag

ROOT = Path(__file__).resolve().parents[1]
H100 = ("NVIDIA H100 80GB HBM3", (9, 0), 79 * 10**9, 80 * 10**9)
T4 = ("Tesla T4", (7, 5), 15 * 10**9, 16 * 10**9)
SHA = iter(f"{i:040x}" for i in range(1, 10**6))


def fake_machine(monkeypatch, cuda_build="13.0", driver="580.65.06", driver_cuda=13000, gpus=(H100,), libcuda=True):
    """This process's torch and NVIDIA driver as a machine with `gpus` would show them.
    driver_cuda: what the loaded libcuda reports (cuDriverGetVersion), None: no driver at all;
    libcuda=False: NVML answers (for the kernel driver) but libcuda cannot be asked."""
    from cuda.bindings import driver as cu
    from cuda.bindings import nvml

    usable = (
        libcuda
        and cuda_build is not None
        and driver_cuda is not None
        and driver_cuda // 1000 >= int(cuda_build.split(".")[0])
    )
    gpus = list(gpus) if usable else []
    monkeypatch.setattr(torch.version, "cuda", cuda_build)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: bool(gpus))
    monkeypatch.setattr(torch.cuda, "device_count", lambda: len(gpus))
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda i=0: gpus[i][0])
    monkeypatch.setattr(torch.cuda, "get_device_capability", lambda i=0: gpus[i][1])
    monkeypatch.setattr(torch.cuda, "mem_get_info", lambda i=0: (gpus[i][2], gpus[i][3]))

    def driver_version():
        if driver_cuda is None or not libcuda:
            raise RuntimeError('"cuda" is an NVIDIA driver library and can only be found via system search')
        return cu.CUresult.CUDA_SUCCESS, driver_cuda

    def nvml_init():
        if driver is None:
            raise RuntimeError('"nvml" is an NVIDIA driver library')

    monkeypatch.setattr(cu, "cuDriverGetVersion", driver_version)
    monkeypatch.setattr(nvml, "init_v2", nvml_init)
    monkeypatch.setattr(nvml, "system_get_driver_version", lambda: driver)
    monkeypatch.setattr(nvml, "system_get_cuda_driver_version", lambda: driver_cuda)
    monkeypatch.setattr(nvml, "shutdown", lambda: None)
    monkeypatch.setattr(doctor.machine, "PROC_DRIVER_VERSION", Path("/nonexistent/nvidia/version"))


@pytest.fixture
def hub(tmp_path, monkeypatch):
    """An empty hub cache; online; a token in HF_TOKEN (tests that want none take it away)."""
    cache = tmp_path / "hf" / "hub"
    cache.mkdir(parents=True)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_IMPLICIT_TOKEN", False)
    monkeypatch.setattr(constants, "HF_TOKEN_PATH", str(tmp_path / "hf" / "token"))
    monkeypatch.delenv("HF_OIDC_RESOURCE", raising=False)
    monkeypatch.delenv("HUGGING_FACE_HUB_TOKEN", raising=False)
    monkeypatch.setenv("HF_TOKEN", "hf_test_token_never_sent")
    return cache


def write_lock(root: Path, profile: str = "paper", size: int = 1000) -> dict:
    """A lock of every remote input of the profile (and what its checkpoints load in turn), each
    at a commit, with one `size`-byte file per model repository and a dataset's info.json."""
    data = yaml.safe_load((root / "profiles" / f"{profile}.yaml").read_text())
    entries = {}
    for entry in [
        *lock.remote_inputs(Profile.model_validate(data)),
        lock.RemoteInput(lock.PI05_TOKENIZER, "model", "backbones.pi05 (tokenizer)"),
    ]:
        files = {"meta/info.json": {"size": 2, "sha256": "0" * 64}} if entry.repo_type == "dataset" else {}
        files["model.safetensors" if entry.repo_type == "model" else "data/chunk-000/file-000.parquet"] = {
            "size": size,
            "sha256": "0" * 64,
        }
        entries[entry.repo_id] = {
            "repo_type": entry.repo_type,
            "revision": next(SHA),
            "role": entry.role,
            "files": files,
        }
    doc = {"format": lock.FORMAT, "profile": profile, "inputs": entries}
    lock.lock_path(root, profile).write_text(json.dumps(doc))
    return doc


def cache_file(hub: Path, doc: dict, repo_id: str, rel: str, text: str) -> None:
    """One locked file placed in the hub cache at its locked commit, in huggingface_hub's layout."""
    entry = doc["inputs"][repo_id]
    folder = hub / f"{entry['repo_type']}s--{repo_id.replace('/', '--')}" / "snapshots" / entry["revision"]
    (folder / rel).parent.mkdir(parents=True, exist_ok=True)
    (folder / rel).write_text(text)


def workspace(root: Path, tmp_path: Path, profile: str = "paper", overrides=None) -> Workspace:
    return Workspace(root, profile, store_root=tmp_path / "store", overrides=overrides)


def by_name(report) -> dict:
    return {c.name: c for c in report.checks}


def failing(report) -> list[str]:
    return [c.name for c in report.checks if c.failed]


# ---- a healthy machine ---------------------------------------------------------------------
def test_a_healthy_machine_passes_every_check(monkeypatch, repo, hub, tmp_path, capsys):
    fake_machine(monkeypatch)
    write_lock(repo)
    ws = workspace(repo, tmp_path)
    report = doctor.diagnose(ws)
    assert failing(report) == [] and report.unusable is None
    checks = by_name(report)
    assert list(checks) == ["torch", "driver", "gpu", "bf16", "gpu memory", "hub cache", "store", "hub token"]
    assert "built for CUDA 13.0 (needs an NVIDIA driver of the R580 series or newer)" in checks["torch"].detail
    assert checks["driver"].detail.startswith("580.65.06, whose libcuda supports CUDA 13.0")
    assert "NVIDIA H100 80GB HBM3 (compute 9.0)" in checks["gpu"].detail
    assert checks["bf16"].status == "ok"
    # the paper's largest printed peak among the profile's backbones (pi0.5, 14.7 GB) + 20%
    assert "needs 17.6 GB (pi05: the paper's 14.7 GB peak + 20%)" in checks["gpu memory"].detail
    assert "still to download" in checks["hub cache"].detail and checks["hub token"].detail == "set (HF_TOKEN)"
    assert cli.main(["doctor", "--root", str(repo), "--store", str(tmp_path / "store")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 8 and out[0].startswith("ok    torch") and not any(line.startswith("FAIL") for line in out)


def test_json_holds_every_check_and_what_was_found(monkeypatch, repo, hub, tmp_path, capsys):
    fake_machine(monkeypatch)
    assert cli.main(["doctor", "--json", "--root", str(repo), "--store", str(tmp_path / "store")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["profile"] == "paper" and doc["ok"] is True and doc["cuda_usable"] is True
    assert doc["machine"]["driver"] == "580.65.06" and doc["machine"]["gpus"][0]["capability"] == [9, 0]
    assert {c["name"]: c["status"] for c in doc["checks"]}["hub cache"] == "skip"  # no lock yet


# ---- no CUDA -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "machine, expected",
    [
        ({"driver": None, "driver_cuda": None}, "no NVIDIA driver: libcuda.so.1"),
        ({"cuda_build": None}, "is a CPU-only build"),
        ({"gpus": ()}, "but torch sees no usable CUDA device"),
    ],
)
def test_without_cuda_doctor_exits_1_with_one_line(monkeypatch, repo, hub, tmp_path, capsys, machine, expected):
    fake_machine(monkeypatch, **machine)
    assert cli.main(["doctor", "--root", str(repo), "--store", str(tmp_path / "store")]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("graftbench: doctor: no usable CUDA: "), lines
    assert expected in lines[0] and "(fix: " in lines[0]


def test_a_real_cpu_machine_gives_the_one_line_in_a_subprocess(repo, tmp_path):
    """Not simulated: on a machine with no NVIDIA driver (this one), the real probe."""
    import subprocess

    try:
        from cuda.bindings import driver as cu

        cu.cuDriverGetVersion()
        pytest.skip("this machine has an NVIDIA driver")
    except Exception:
        pass
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", "doctor", "--root", str(repo), "--store", str(tmp_path / "s")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1 and proc.stdout == "" and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "graftbench: doctor: no usable CUDA: no NVIDIA driver" in proc.stderr


# ---- a driver too old for torch's CUDA build --------------------------------------------------
def test_a_driver_too_old_for_the_cuda_build_is_named_with_its_fix(monkeypatch, repo, hub, tmp_path, capsys):
    fake_machine(monkeypatch, driver="570.133.20", driver_cuda=12080)
    report = doctor.diagnose(workspace(repo, tmp_path))
    driver = by_name(report)["driver"]
    assert driver.failed and driver.detail == (
        f"NVIDIA driver 570.133.20 supports CUDA 12.8; torch {torch.__version__} is built for CUDA 13.0"
    )
    assert "R580 series or newer" in driver.fix and "cuda-compat-13-0" in driver.fix
    assert cli.main(["doctor", "--root", str(repo), "--store", str(tmp_path / "store")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "supports CUDA 12.8" in err[0] and "R580" in err[0]


def test_a_too_old_driver_is_named_even_when_libcuda_cannot_be_asked(monkeypatch, repo, hub, tmp_path):
    """If the CUDA 13 bindings do not load against an R570 libcuda, NVML's figure still tells."""
    fake_machine(monkeypatch, driver="570.133.20", driver_cuda=12080, libcuda=False)
    report = doctor.diagnose(workspace(repo, tmp_path))
    assert "supports CUDA 12.8" in report.unusable.detail and "R580" in report.unusable.fix
    assert "supports CUDA 12.8" in by_name(report)["driver"].detail


def test_a_driver_whose_libcuda_is_missing_is_told_apart_from_no_driver(monkeypatch, repo, hub, tmp_path):
    """The kernel driver answers (NVML) but libcuda.so.1 is not there: a container without it."""
    fake_machine(monkeypatch, libcuda=False)
    report = doctor.diagnose(workspace(repo, tmp_path))
    assert report.unusable.detail == (
        "NVIDIA driver 580.65.06 is installed, but libcuda.so.1 (the NVIDIA driver's CUDA library) cannot be loaded"
    )
    assert "nvidia.com/gpu=all" in report.unusable.fix
    assert by_name(report)["driver"].failed


def test_forward_compatibility_on_an_older_kernel_driver_passes_and_says_so(monkeypatch, repo, hub, tmp_path):
    """A data-centre GPU on R570 with cuda-compat-13-0 on the library path: libcuda reports 13.0."""
    fake_machine(monkeypatch, driver="570.133.20", driver_cuda=13000)
    report = doctor.diagnose(workspace(repo, tmp_path))
    driver = by_name(report)["driver"]
    assert driver.status == "ok" and "forward-compatibility package" in driver.detail and "below R580" in driver.detail


# ---- no bf16, too little GPU memory -------------------------------------------------------------
def test_a_gpu_without_native_bf16_fails_the_bf16_line(monkeypatch, repo, hub, tmp_path, capsys):
    fake_machine(monkeypatch, gpus=(H100, T4))
    report = doctor.diagnose(workspace(repo, tmp_path))
    assert "bf16" in failing(report)
    bf16 = by_name(report)["bf16"]
    assert "no native bf16 on 1: Tesla T4 (compute 7.5)" in bf16.detail and "compute capability 8.0" in bf16.fix
    assert cli.main(["doctor", "--root", str(repo), "--store", str(tmp_path / "store")]) == 1
    captured = capsys.readouterr()
    assert any(line.startswith("FAIL  bf16") and "(fix: " in line for line in captured.out.splitlines())
    assert captured.err.splitlines() == [
        "graftbench: doctor --profile paper: 2 check(s) failed (bf16, gpu memory); each FAIL line says how to fix it"
    ]


def test_bf16_is_not_asked_of_a_profile_that_trains_in_fp32(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch, gpus=(("Tesla T4", (7, 5), 60 * 10**9, 64 * 10**9),))
    ws = workspace(repo, tmp_path, overrides=[("train.precision.cuda", "fp32")])
    bf16 = by_name(doctor.diagnose(ws))["bf16"]
    assert bf16.status == "skip" and "fp32" in bf16.detail


def test_too_little_gpu_memory_fails_against_the_paper_s_peak(monkeypatch, repo, hub, tmp_path):
    small = ("NVIDIA L4", (8, 9), 16 * 10**9, 23 * 10**9)
    fake_machine(monkeypatch, gpus=(small,))
    memory = by_name(doctor.diagnose(workspace(repo, tmp_path)))["gpu memory"]
    assert memory.failed and memory.detail.startswith("0: 16.0 GB free of 23.0 GB; a worker needs 17.6 GB (pi05:")
    assert "nvidia-smi" in memory.fix
    # without pi0.5 in the matrix, SmolVLA's 1.85 GB (+20%) is the need, and 16 GB is plenty
    ws = workspace(
        repo,
        tmp_path,
        overrides=[
            ("matrix.bases", [{"backbone": "smolvla", "suite": ["spatial", "object"]}]),
            ("matrix.runs", [{"protocol": "P1", "backbone": "smolvla"}]),
        ],
    )
    memory = by_name(doctor.diagnose(ws))["gpu memory"]
    assert memory.status == "ok" and "needs 2.2 GB (smolvla:" in memory.detail


# ---- disk against the lock ----------------------------------------------------------------
def test_too_little_disk_for_the_lock_fails_the_hub_cache_line(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    doc = write_lock(repo, size=10**15)  # one petabyte per model repository
    report = doctor.diagnose(workspace(repo, tmp_path))
    cache = by_name(report)["hub cache"]
    total = sum(f["size"] for e in doc["inputs"].values() for f in e["files"].values())
    assert cache.failed and "still to download" in cache.detail and f"{total / 1e9:.1f} GB" in cache.detail
    assert "HF_HOME" in cache.fix
    # the store shares the filesystem: it also counts the download, and fails too
    assert by_name(report)["store"].failed and "(same filesystem)" in by_name(report)["store"].detail


def test_files_already_in_the_hub_cache_are_not_counted_again(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    doc = write_lock(repo, size=10**15)
    for repo_id, entry in doc["inputs"].items():
        for rel in entry["files"]:
            cache_file(hub, doc, repo_id, rel, "{}")
    report = doctor.diagnose(workspace(repo, tmp_path))
    assert by_name(report)["hub cache"].status == "ok" and "0.0 GB of the lock's" in by_name(report)["hub cache"].detail
    monkeypatch.delenv("HF_TOKEN")  # nothing to download: no token needed either
    assert by_name(doctor.diagnose(workspace(repo, tmp_path)))["hub token"].status == "ok"


def test_offline_with_files_missing_fails(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    write_lock(repo)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    cache = by_name(doctor.diagnose(workspace(repo, tmp_path)))["hub cache"]
    assert cache.failed and "HF_HUB_OFFLINE is set" in cache.detail


def test_the_store_needs_the_frame_cache_and_the_encoder_grids(monkeypatch, repo, hub, tmp_path):
    """With each dataset's info.json in the hub cache: uint8 frames at 224 px and float32 grids of
    every window-start frame; too many frames for the disk fail the store line."""
    fake_machine(monkeypatch)
    doc = write_lock(repo)
    info = {"total_frames": 52970, "total_episodes": 432}  # the public libero_spatial_image card
    for repo_id in ("lerobot/libero_spatial_image", "lerobot/libero_object_image"):
        cache_file(hub, doc, repo_id, "meta/info.json", json.dumps(info))
    ws = workspace(repo, tmp_path)
    need, parts, unknown = doctor.store_need(ws, doc, hub)
    frames = 2 * 52970 * 2 * 224 * 224 * 3  # two suites, two cameras
    assert doctor.grid_elements("siglip_base", 224, pinned_tag("siglip_base")) == 768 * 14 * 14
    per_frame = sum(
        doctor.grid_elements(e, 224, pinned_tag(e))
        for e in ("siglip_base", "dinov2_small", "fastvit_sa12", "repvit_m1")
    )
    grids = 2 * (52970 - 432 * 49) * 2 * per_frame * 4
    assert unknown == [] and need == frames + grids
    assert parts == [f"frame cache {frames / 1e9:.1f} GB", f"encoder grids {grids / 1e9:.1f} GB"]
    huge = {"total_frames": 10**9, "total_episodes": 1}
    cache_file(hub, doc, "lerobot/libero_object_image", "meta/info.json", json.dumps(huge))
    store = by_name(doctor.diagnose(ws))["store"]
    assert store.failed and "frame cache" in store.detail and "--store" in store.fix


def test_without_a_lock_the_downloads_are_not_guessed(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    report = doctor.diagnose(workspace(repo, tmp_path))
    checks = by_name(report)
    assert checks["hub cache"].status == "skip" and "graftbench lock --profile paper" in checks["hub cache"].detail
    assert checks["store"].status == "skip" and "not estimated" in checks["store"].detail


# ---- hub authentication ---------------------------------------------------------------------
def test_no_token_fails_when_a_gated_repository_is_to_download(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    write_lock(repo)
    monkeypatch.delenv("HF_TOKEN")
    token = by_name(doctor.diagnose(workspace(repo, tmp_path)))["hub token"]
    assert token.failed and "google/paligemma-3b-pt-224 is gated" in token.detail
    assert "https://huggingface.co/google/paligemma-3b-pt-224" in token.fix and "hf auth login" in token.fix
    # a token `hf auth login` saved counts, found by huggingface_hub's own helper
    Path(constants.HF_TOKEN_PATH).write_text("hf_saved_token")
    token = by_name(doctor.diagnose(workspace(repo, tmp_path)))["hub token"]
    assert token.status == "ok" and token.detail == f"set (saved in {constants.HF_TOKEN_PATH})"
    # ... unless huggingface_hub is told not to send it
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_IMPLICIT_TOKEN", True)
    assert by_name(doctor.diagnose(workspace(repo, tmp_path)))["hub token"].failed


def test_the_smoke_profile_needs_no_token_and_no_download(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch)
    monkeypatch.delenv("HF_TOKEN")
    report = doctor.diagnose(workspace(repo, tmp_path, "smoke"))
    assert failing(report) == []
    assert by_name(report)["hub cache"].status == "skip"


# ---- the preflight of `graftbench run` ------------------------------------------------------
def test_the_smoke_profile_s_preflight_touches_no_gpu(monkeypatch, repo, tmp_path):
    def no_probe():
        raise AssertionError("the smoke preflight probed the GPU")

    monkeypatch.setattr(doctor.report, "probe_machine", no_probe)
    ws = workspace(repo, tmp_path, "smoke")
    assert ws.profile.get("executor").get("require_cuda", False) is False
    doctor.preflight(ws, RunOptions())
    doctor.preflight(ws, RunOptions(dry_run=True))


def test_the_smoke_profile_s_preflight_imports_no_torch(repo, tmp_path):
    """A no-op smoke run stays configuration only: the preflight returns before importing torch."""
    import subprocess

    code = (
        "import sys; from pathlib import Path; from graftbench.engine.workspace import Workspace; "
        "from graftbench import doctor; from graftbench.engine.nodes import RunOptions; "
        f"ws = Workspace(Path({str(repo)!r}), 'smoke', store_root=Path({str(tmp_path / 's')!r})); "
        "doctor.preflight(ws, RunOptions()); "
        "print('torch' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_the_paper_run_is_refused_in_one_line_without_cuda(monkeypatch, repo, hub, tmp_path):
    fake_machine(monkeypatch, driver="570.133.20", driver_cuda=12080)
    write_lock(repo)
    ws = workspace(repo, tmp_path)
    with pytest.raises(GraftbenchError) as err:
        schedule.run(ws)
    line = str(err.value)
    assert err.value.exit_code == 1 and "\n" not in line
    assert f"{repo}/profiles/paper.yaml: executor.require_cuda: profile paper needs a CUDA GPU: NVIDIA driver" in line
    assert "supports CUDA 12.8" in line and "--set executor.require_cuda=false" in line
    assert not (tmp_path / "store" / "objects").exists() or not any((tmp_path / "store" / "objects").iterdir())
    # a dry run runs nothing, so the machine is not asked
    assert "fetch" in schedule.run(ws, dry_run=True).would_run[0]
    # on CPU anyway, by choice
    ws = workspace(repo, tmp_path, overrides=[("executor.require_cuda", False)])
    options = RunOptions(executor="local")
    doctor.preflight(ws, options)


def test_the_paper_preflight_names_every_failing_check(monkeypatch, repo, hub, tmp_path, capsys):
    fake_machine(monkeypatch, gpus=(T4,))
    write_lock(repo)
    monkeypatch.delenv("HF_TOKEN")
    ws = workspace(repo, tmp_path)
    options = RunOptions(executor="local")
    with pytest.raises(GraftbenchError) as err:
        doctor.preflight(ws, options)
    line = str(err.value)
    assert "this machine is not ready for profile paper: " in line
    for part in ("bf16: no native bf16", "gpu memory: 0: 15.0 GB free", "hub token: not set"):
        assert part in line
    assert line.count("(fix: ") == 3
    # healthy: the report goes to stderr, once, and the run goes on
    fake_machine(monkeypatch)
    monkeypatch.setenv("HF_TOKEN", "hf_x")
    doctor.preflight(ws, options)
    err_lines = capsys.readouterr().err.splitlines()
    assert len(err_lines) == 8 and all(line.startswith("doctor: ") for line in err_lines)


def test_a_slurm_submission_checks_disk_and_token_here_and_the_gpu_on_the_node(
    monkeypatch, repo, hub, tmp_path, capsys
):
    def no_probe():
        raise AssertionError("the submitting host's GPU was probed")

    monkeypatch.setattr(doctor.report, "probe_machine", no_probe)
    write_lock(repo)
    ws = workspace(repo, tmp_path)
    options = RunOptions(executor="slurm")
    doctor.preflight(ws, options)
    err = capsys.readouterr().err
    assert "srun -p gpu --gpus=1 .venv/bin/graftbench doctor --profile paper" in err
    monkeypatch.delenv("HF_TOKEN")
    with pytest.raises(GraftbenchError, match="hub token: not set"):
        doctor.preflight(ws, options)


def test_the_rehearsal_profile_does_not_require_cuda():
    for name, wanted in (("rehearsal", False), ("paper", True), ("smoke", False)):
        data = yaml.safe_load((ROOT / "profiles" / f"{name}.yaml").read_text())
        assert bool((data.get("executor") or {}).get("require_cuda")) is wanted, name


# ---- bench/gpu_check.py runs the doctor first ---------------------------------------------------
def test_gpu_check_stops_at_the_doctor_without_cuda(monkeypatch, tmp_path, capsys):
    fake_machine(monkeypatch, driver=None, driver_cuda=None)
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import gpu_check
    finally:
        sys.path.remove(str(ROOT / "bench"))
    assert gpu_check.doctor_first(tmp_path) is False
    out = capsys.readouterr().out.splitlines()
    assert (
        out[-1].startswith("RESULT gpu_check: doctor: no usable CUDA: no NVIDIA driver")
        and "nothing measured" in out[-1]
    )
    fake_machine(monkeypatch)
    from graftbench import doctor

    monkeypatch.setattr(doctor, "free_bytes", lambda path: 100 * 10**9)  # the real disk's room is not the test's
    assert gpu_check.doctor_first(tmp_path) is True
    out = capsys.readouterr().out
    assert "doctor: ok    gpu memory" in out and "pi05: the paper's 14.7 GB peak" in out
