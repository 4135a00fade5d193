"""`graftbench doctor`: can this machine carry a GPU profile's long run? Checked in seconds,
before the run starts, without the network. It is also the preflight of every profile that sets
`executor.require_cuda: true` (the paper profile): `graftbench run` refuses in one line before
any download or stage when a check fails.

One line per check, `ok`, `FAIL` (with its fix) or `--` (not checked here, and why):

  torch       torch's version and the CUDA it was built for (`torch.version.cuda`)
  driver      the NVIDIA driver (NVML) and the CUDA version its libcuda supports (cuDriverGetVersion)
  gpu         the visible CUDA devices
  bf16        native bf16 on every visible device, when the profile trains in bf16 on CUDA
  gpu memory  free memory of each device against the largest peak the paper prints for a backbone
              the profile runs (paper/released.yaml), plus PEAK_HEADROOM
  hub cache   free disk where huggingface_hub downloads, against the locked files not there yet
  store       free disk for the artifact store, against the frame and encoder-grid caches still to write
  hub token   a token for gated repositories (huggingface_hub.get_token: HF_TOKEN or `hf auth login`)

Decisions (docs/container.md, docs/cli.md, docs/errors.md):
* The driver requirement follows torch's build, not a fixed number: CUDA 13.x runs on a driver of
  the R580 branch or newer (NVIDIA's minor-version compatibility table, MIN_DRIVER_BRANCH). The
  check reads the CUDA version of the libcuda actually loaded, so a data-centre GPU whose older
  driver is bridged by NVIDIA's forward-compatibility package (cuda-compat-13-0) passes, and is
  named as such.
* Without usable CUDA (a CPU-only torch, no driver, a driver too old for the build, no visible
  device) `doctor` prints one line, the cause and its fix, and exits 1 (a check did not pass):
  the other lines would only repeat it.
* A profile says that it needs CUDA with `executor.require_cuda` (profile_schema.Executor): the
  precision setting cannot say it (paper and rehearsal share `{cuda: bf16, cpu: fp32}`, and the
  rehearsal runs on CPU). `--set executor.require_cuda=false` runs such a profile on CPU anyway.
* The preflight skips the machine on `--dry-run` (nothing runs) and under `--executor slurm`
  (the submitting host is not where the jobs run: `srun ... graftbench doctor` checks a node).
* Disk: the hub cache needs the locked files that huggingface_hub's cache does not hold yet
  (`try_to_load_from_cache` at the locked commit); the store needs the frame cache and the encoder
  grids of the nodes that are not fresh, estimated from each dataset's meta/info.json (frames,
  episodes) where it can be read without the network; the datasets' bytes too when the store
  is on another filesystem than the hub cache (fetch then copies instead of hard-linking). Two
  needs on one filesystem are added up.
* The probe uses torch.cuda.mem_get_info, which opens a CUDA context (some hundred MB) on each
  visible GPU in the process that runs it.

Kept free of heavy imports at module level: the preflight of a CPU profile (smoke) returns before
anything imports torch.

One module per job: `machine` (the probe and the torch, driver, gpu, bf16 and gpu memory
checks), `disk` (hub cache and store), `hub_token` (the token check), `report` (the whole report,
`graftbench doctor` and the preflight); `check` holds the line they all print.
"""

from __future__ import annotations

from .check import GB, Check, fmt_gb
from .disk import KNOWN_GATED, Downloads, downloads, free_bytes, grid_elements, iter_files, store_need
from .hub_token import token_check
from .machine import (
    MIN_DRIVER_BRANCH,
    NATIVE_BF16,
    PEAK_HEADROOM,
    Gpu,
    Machine,
    cuda_unusable,
    driver_versions,
    gpu_need,
    machine_checks,
    probe_machine,
    released_peaks,
)
from .report import Report, command, diagnose, preflight

__all__ = [
    "GB",
    "KNOWN_GATED",
    "MIN_DRIVER_BRANCH",
    "NATIVE_BF16",
    "PEAK_HEADROOM",
    "Check",
    "Downloads",
    "Gpu",
    "Machine",
    "Report",
    "command",
    "cuda_unusable",
    "diagnose",
    "downloads",
    "driver_versions",
    "fmt_gb",
    "free_bytes",
    "gpu_need",
    "grid_elements",
    "iter_files",
    "machine_checks",
    "preflight",
    "probe_machine",
    "released_peaks",
    "store_need",
    "token_check",
]
