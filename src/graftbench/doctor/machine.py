"""The doctor's machine checks: torch's CUDA build, the NVIDIA driver and the CUDA its libcuda
supports, the visible devices, native bf16, and free GPU memory against the paper's printed peaks.

The probe (`probe_machine`) imports torch and asks cuda-bindings (NVML, cuDriverGetVersion); the
checks only read what it found, so a test can hand them any `Machine`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from .check import GB, Check, fmt_gb

if TYPE_CHECKING:
    from ..profile_schema import Backbone

# the oldest driver branch of each CUDA major version (NVIDIA's CUDA Compatibility guide, minor
# version compatibility: "CUDA 13.x >= 580, CUDA 12.x >= 525, CUDA 11.x >= 450")
MIN_DRIVER_BRANCH = {11: 450, 12: 525, 13: 580}
# torch's peak counter misses the CUDA context and the caching allocator's reserve: 20% over the
# paper's printed peak before a GPU is called too small
PEAK_HEADROOM = 1.2
NATIVE_BF16 = (8, 0)  # torch.cuda.is_bf16_supported(including_emulation=False): compute capability 8.0+
PROC_DRIVER_VERSION = Path("/proc/driver/nvidia/version")  # the kernel module's version, without NVML
GPU_HINT = "in a container, pass the GPU in (podman run --device nvidia.com/gpu=all, docker run --gpus all)"


@dataclasses.dataclass
class Gpu:
    index: int
    name: str
    capability: tuple[int, int]
    free_bytes: int
    total_bytes: int


@dataclasses.dataclass
class Machine:
    """What the probe found: torch's build, the driver, the visible devices."""

    torch: str
    cuda_build: str | None  # torch.version.cuda, e.g. "13.0"; None for a CPU-only build
    driver: str | None  # the NVIDIA driver's version, e.g. "580.65.06"
    driver_cuda: str | None  # the CUDA version the loaded libcuda supports, e.g. "13.0"
    driver_error: str  # why driver_cuda is unknown
    cuda_usable: bool
    cuda_error: str  # what torch said when CUDA did not initialise
    gpus: list[Gpu]


def probe_machine() -> Machine:
    import torch

    driver, driver_cuda, driver_error = driver_versions()
    with warnings.catch_warnings(record=True) as caught:  # torch warns instead of raising
        warnings.simplefilter("always")
        try:
            available = torch.cuda.is_available()
            gpus = [
                Gpu(
                    i,
                    torch.cuda.get_device_name(i),
                    tuple(torch.cuda.get_device_capability(i)),
                    *(int(b) for b in torch.cuda.mem_get_info(i)),
                )
                for i in range(torch.cuda.device_count() if available else 0)
            ]
            error = ""
        except RuntimeError as exc:  # a device that is visible but cannot be initialised
            available, gpus, error = False, [], str(exc).strip().splitlines()[0]
    said = [str(w.message).strip().splitlines()[0] for w in caught if "CUDA" in str(w.message)]
    return Machine(
        torch=torch.__version__,
        cuda_build=torch.version.cuda,
        driver=driver,
        driver_cuda=driver_cuda,
        driver_error=driver_error,
        cuda_usable=bool(available and gpus),
        cuda_error="; ".join([error] * bool(error) + said),
        gpus=gpus,
    )


def driver_versions() -> tuple[str | None, str | None, str]:
    """(the NVIDIA driver's version, the CUDA version its libcuda supports, why libcuda could not
    be asked), through cuda-bindings (a dependency of torch's Linux wheels).

    The CUDA version is cuDriverGetVersion's, of the libcuda that is loaded: with forward
    compatibility that is the compat one, newer than the kernel driver. When libcuda cannot be
    asked (not loadable, or a binding that does not load against an old driver), NVML's own
    figure for the kernel driver stands in, so that a driver too old for the build is still named
    as such. The driver's version is NVML's, else the kernel module's (/proc/driver/nvidia/version)."""
    driver, nvml_cuda = _nvml()
    driver = driver or _proc_driver()
    driver_cuda, why = None, ""
    try:
        from cuda.bindings import driver as cu

        err, version = cu.cuDriverGetVersion()
        if err == cu.CUresult.CUDA_SUCCESS and version:
            driver_cuda = _cuda_version(version)
        else:
            why = f"libcuda's cuDriverGetVersion returned {getattr(err, 'name', err)}"
    except ImportError:
        why = "cuda-bindings is not installed, so libcuda cannot be asked"
    except Exception:  # cuda.pathfinder's DynamicLibNotFoundError: no libcuda.so.1 on this system
        why = "libcuda.so.1 (the NVIDIA driver's CUDA library) cannot be loaded"
    return driver, driver_cuda or nvml_cuda, why


def _cuda_version(number: int) -> str:
    """The CUDA driver API's 1000 x major + 10 x minor (13000) as "13.0"."""
    return f"{number // 1000}.{number % 1000 // 10}"


def _nvml() -> tuple[str | None, str | None]:
    """(driver version, the CUDA version the kernel driver supports) from NVML, or Nones."""
    try:
        from cuda.bindings import nvml

        nvml.init_v2()
    except Exception:  # no NVML: no driver, or a container the runtime gave no driver libraries
        return None, None
    try:
        driver = str(nvml.system_get_driver_version())
        try:
            cuda = _cuda_version(int(nvml.system_get_cuda_driver_version()))
        except Exception:
            cuda = None
        return driver, cuda
    except Exception:
        return None, None
    finally:
        nvml.shutdown()


def _proc_driver() -> str | None:
    try:
        words = PROC_DRIVER_VERSION.read_text().split()
    except OSError:
        return None
    return next((w for w in words if w[:1].isdigit() and w.count(".") >= 1), None)


def _major(version: str | None) -> int:
    return int(str(version).split(".")[0])


def _driver_needed(build: str) -> str:
    branch = MIN_DRIVER_BRANCH.get(_major(build))
    return f"an NVIDIA driver of the R{branch} series or newer" if branch else f"a driver for CUDA {build}"


def cuda_unusable(m: Machine) -> Check | None:
    """The one line when CUDA cannot be used at all, naming the first cause found, or None."""
    if m.cuda_usable:
        return None
    if m.cuda_build is None:
        return Check(
            "cuda",
            "fail",
            f"torch {m.torch} is a CPU-only build",
            "install the locked environment, whose torch is a CUDA build: `uv sync --frozen` (scripts/setup.sh)",
        )
    need, build = _driver_needed(m.cuda_build), m.cuda_build
    if m.driver_cuda is None and m.driver is None:
        return Check(
            "cuda",
            "fail",
            f"no NVIDIA driver: {m.driver_error}; torch {m.torch} is built for CUDA {build}",
            f"install {need}; {GPU_HINT}",
        )
    if m.driver_cuda and _major(m.driver_cuda) < _major(build):
        return Check("cuda", "fail", _too_old(m), _upgrade(m))
    if m.driver_error:
        return _libcuda_missing(m, "cuda")
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    where = f" (CUDA_VISIBLE_DEVICES={visible!r})" if visible is not None else ""
    said = f": {m.cuda_error}" if m.cuda_error else ""
    return Check(
        "cuda",
        "fail",
        f"NVIDIA driver {m.driver or '(version unknown)'} supports CUDA {m.driver_cuda}, "
        f"but torch sees no usable CUDA device{where}{said}",
        f"check `nvidia-smi` and CUDA_VISIBLE_DEVICES; {GPU_HINT}",
    )


def _libcuda_missing(m: Machine, name: str) -> Check:
    need = _driver_needed(m.cuda_build) if m.cuda_build else "an NVIDIA driver"
    return Check(
        name,
        "fail",
        f"NVIDIA driver {m.driver or '(version unknown)'} is installed, but {m.driver_error}",
        f"{GPU_HINT}; outside a container, reinstall the driver's user-space libraries ({need})",
    )


def _too_old(m: Machine) -> str:
    return (
        f"NVIDIA driver {m.driver or '(version unknown)'} supports CUDA {m.driver_cuda}; "
        f"torch {m.torch} is built for CUDA {m.cuda_build}"
    )


def _upgrade(m: Machine) -> str:
    major, minor = m.cuda_build.split(".")[:2]
    return (
        f"upgrade to {_driver_needed(m.cuda_build)}; on a data-centre GPU the forward-compatibility "
        f"package cuda-compat-{major}-{minor} also works (docs/container.md)"
    )


def machine_checks(m: Machine, precision_cuda: str | None, need: tuple[float, str] | None) -> list[Check]:
    """torch, driver, gpu, bf16, gpu memory. `precision_cuda`: the profile's train precision on
    CUDA; `need`: (bytes, why) of GPU memory per worker, or None where no figure applies."""
    return [_torch_check(m), _driver_check(m), _gpu_check(m), _bf16_check(m, precision_cuda), _memory_check(m, need)]


def _torch_check(m: Machine) -> Check:
    if m.cuda_build is None:
        return Check("torch", "fail", f"{m.torch} is a CPU-only build", cuda_unusable(m).fix)
    return Check("torch", "ok", f"{m.torch}, built for CUDA {m.cuda_build} (needs {_driver_needed(m.cuda_build)})")


def _driver_check(m: Machine) -> Check:
    if m.driver_cuda is None and m.driver is None:
        need = _driver_needed(m.cuda_build) if m.cuda_build else "an NVIDIA driver"
        return Check("driver", "fail", f"none found: {m.driver_error}", f"install {need}; {GPU_HINT}")
    if m.cuda_build and m.driver_cuda and _major(m.driver_cuda) < _major(m.cuda_build):
        return Check("driver", "fail", _too_old(m), _upgrade(m))
    if m.driver_error and not m.cuda_usable:
        return _libcuda_missing(m, "driver")
    detail = f"{m.driver or '(version unknown)'}, whose libcuda supports CUDA {m.driver_cuda}"
    if m.driver_error:  # torch runs, but the bindings could not ask libcuda: NVML's figure
        detail = f"{m.driver or '(version unknown)'}, which supports CUDA {m.driver_cuda} (NVML; {m.driver_error})"
    branch = MIN_DRIVER_BRANCH.get(_major(m.cuda_build)) if m.cuda_build else None
    if branch and m.driver and m.driver[:3].isdigit() and int(m.driver.split(".")[0]) < branch:
        detail += f" through NVIDIA's forward-compatibility package (the kernel driver is below R{branch})"
    return Check("driver", "ok", detail)


def _gpu_check(m: Machine) -> Check:
    if m.gpus:
        names = "; ".join(f"{g.index}: {g.name} (compute {g.capability[0]}.{g.capability[1]})" for g in m.gpus)
        return Check("gpu", "ok", f"{len(m.gpus)} visible: {names}")
    why = cuda_unusable(m)
    return Check("gpu", "fail", why.detail, why.fix)


def _bf16_check(m: Machine, precision_cuda: str | None) -> Check:
    if precision_cuda != "bf16":
        return Check("bf16", "skip", f"not needed: the profile trains in {precision_cuda} on CUDA")
    if not m.gpus:
        return Check("bf16", "skip", "no CUDA device to ask")
    slow = [g for g in m.gpus if tuple(g.capability) < NATIVE_BF16]
    if not slow:
        return Check("bf16", "ok", "native on every visible GPU (compute capability 8.0 or newer)")
    names = ", ".join(f"{g.index}: {g.name} (compute {g.capability[0]}.{g.capability[1]})" for g in slow)
    return Check(
        "bf16",
        "fail",
        f"no native bf16 on {names}; the profile trains in bf16 on CUDA (train.precision)",
        "use GPUs of compute capability 8.0 or newer (A100, L4, L40S, H100, RTX 30xx and later); "
        "--set train.precision.cuda=fp32 runs in fp32, which is not the paper's setting",
    )


def _memory_check(m: Machine, need: tuple[float, str] | None) -> Check:
    if not m.gpus:
        return Check("gpu memory", "skip", "no CUDA device to ask")
    free = "; ".join(f"{g.index}: {fmt_gb(g.free_bytes)} free of {fmt_gb(g.total_bytes)}" for g in m.gpus)
    if need is None:
        return Check("gpu memory", "ok", f"{free} (no released figure applies to this profile's backbones)")
    need_bytes, why = need
    detail = f"{free}; a worker needs {fmt_gb(need_bytes)} ({why})"
    if any(g.free_bytes < need_bytes for g in m.gpus):
        return Check(
            "gpu memory", "fail", detail, "free the GPU (`nvidia-smi` lists what holds it) or use one with more memory"
        )
    return Check("gpu memory", "ok", detail)


@functools.lru_cache(maxsize=4)
def released_peaks(root: Path) -> dict[str, float]:
    """{backbone: peak GPU memory in GB} as the paper prints them (paper/released.yaml)."""
    from ..stats import released

    path = Path(root) / "paper" / "released.yaml"
    if not path.is_file():
        return {}
    values = released.load(path)["values"]
    prefix, suffix = "text.hw.", ".peak_gb"
    return {
        k[len(prefix) : -len(suffix)]: float(v)
        for k, v in values.items()
        if k.startswith(prefix) and k.endswith(suffix)
    }


def gpu_need(peaks: dict[str, float], backbones: dict[str, Backbone]) -> tuple[float, str] | None:
    """GPU memory one worker needs: the largest printed peak of the backbones given ({name: its
    profile settings}), plus PEAK_HEADROOM. A tiny variant or a cut depth (`layers`) has no figure."""
    known = {
        name: peaks[name]
        for name, cfg in backbones.items()
        if name in peaks and cfg.variant != "tiny" and not cfg.layers
    }
    if not known:
        return None
    name = max(known, key=known.get)
    return known[name] * GB * PEAK_HEADROOM, (
        f"{name}: the paper's {known[name]:g} GB peak + {round((PEAK_HEADROOM - 1) * 100)}%"
    )
