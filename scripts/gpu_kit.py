#!/usr/bin/env python3
"""Build dist/gpu-kit/: a wheelhouse for an offline GPU node whose Python already has torch.

    scripts/gpu_kit.py [--out DIR] [--python-version 3.12] [--platform TAG ...] [--max-mb N]
    (make gpu-kit; environment: GPU_KIT_OUT, GPU_KIT_PYTHON_VERSION, GPU_KIT_PLATFORM=a,b, GPU_KIT_MAX_MB)

What goes in: uv.lock's resolution of graftbench (`uv export --frozen --no-dev`), pruned of
EXCLUDE below (each with what only it pulls in: pruning torch drops triton, nvidia-*, cuda-*,
sympy, networkx, jinja2, which the node's torch brings), its markers evaluated for the target,
every wheel the exact locked file (pip checks the lock's hashes); plus graftbench and the
workspace plugin plugins/lerobot_policy_graftbench built as wheels. Alongside: requirements.txt
(pinned, with the sha256 of each file in the kit), install.sh (docs/gpu-node.md) and kit.json.

The default target is this machine's platform with CPython 3.12 (the lock is resolved for 3.12
only). --platform (e.g. manylinux_2_28_aarch64, repeatable) downloads another platform's wheels;
an sdist-only package is built here and kept only if the result is pure Python (py3-none-any):
a compiled one cannot be cross-built, and the script names it and stops.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK_PYTHON = "3.12"  # pyproject.toml: requires-python = ">=3.12,<3.13"

# Pruned from the lock's tree with `uv export --prune`: the package and whatever only it needs.
EXCLUDE = {
    # The node's own: built for its CUDA and driver. Pruning it drops triton, nvidia-*, cuda-* and
    # torch's own pure-Python requirements (sympy, mpmath, networkx, jinja2, markupsafe), which
    # any torch install brings with it.
    "torch": "the node's own (its CUDA build); with it triton, nvidia-*, cuda-*, sympy, networkx, jinja2",
    # Compiled against one torch release (torchvision 0.26.0 requires torch==2.11.0), and imported at
    # module level by timm and by lerobot.policies: the node must have the torchvision of its torch.
    "torchvision": "compiled against one torch release: the node's, matching its torch",
    # Compiled against one torch release too. lerobot imports it only to decode video, and only when
    # importable (lerobot.utils.import_utils.get_safe_default_video_backend: else PyAV, which the kit has).
    "torchcodec": "compiled against one torch release; lerobot falls back to PyAV without it",
    # The GPU check never imports these (verified: tests/test_gpu_kit.py installs the kit without them
    # and runs the stages' code); each is heavy.
    "rerun-sdk": "graftbench inspect only (graftbench.inspect_run)",
    "jax": "the stats stage's bootstrap only (graftbench.stats.bootstrap); with it jaxlib, ml-dtypes, opt-einsum",
    "matplotlib": "the report's figures only (graftbench.stats.figures); with it fonttools, kiwisolver, pyparsing",
    # lerobot lists cmake (a build tool for its hardware extras' sdists); nothing imports it.
    "cmake": "a build tool lerobot lists; never imported",
}
# What pip check may report missing on the node by design (install.sh filters it out).
EXCLUDED_DISTS = set(EXCLUDE) | {"jaxlib"}
# A wheel of one of these in the kit is a bug, whatever the lock does next.
FORBIDDEN = re.compile(r"^(torch|torchvision|torchcodec|triton|nvidia-.*|cuda-.*|pytorch-triton.*)$")
# Size: the target is 50 MB, but what lerobot imports at module level on the check's path
# (`import lerobot.policies` loads OpenCV, pyarrow, PyAV, pandas through its datasets and envs;
# scipy, numpy, transformers) measured 275 MB for linux x86_64. Past CEILING_MB the build fails: a
# new heavy requirement must be looked at (excluded above, or the ceiling raised here, saying why).
TARGET_MB = 50
CEILING_MB = 300
WORKSPACE = {"graftbench": ".", "lerobot-policy-graftbench": "plugins/lerobot_policy_graftbench"}


def norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def find_uv() -> str:
    for cand in (shutil.which("uv"), ROOT / ".tools/uv/bin/uv"):
        if cand and Path(cand).is_file():
            return str(cand)
    print("gpu-kit: installing uv into .tools/uv (as scripts/setup.sh does)", file=sys.stderr)
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
        + ["--target", str(ROOT / ".tools/uv"), "uv>=0.13,<0.14"],
        check=True,
    )
    return str(ROOT / ".tools/uv/bin/uv")


def marker_env(python_version: str, platforms: list[str]) -> dict[str, str]:
    """PEP 508 marker values for the target (the host's unless --platform names another)."""
    machine = platform.machine()
    system = sys.platform
    if platforms:
        tag = platforms[0]
        system = "linux" if tag.startswith(("manylinux", "musllinux", "linux")) else system
        for m in ("x86_64", "aarch64", "ppc64le", "s390x", "armv7l", "i686"):
            if tag.endswith(m):
                machine = m
    return {
        "python_version": python_version,
        "python_full_version": python_version + ".0",
        "sys_platform": system,
        "platform_system": {"linux": "Linux", "darwin": "Darwin", "win32": "Windows"}.get(system, system),
        "platform_machine": machine,
        "os_name": "nt" if system == "win32" else "posix",
        "implementation_name": "cpython",
        "platform_python_implementation": "CPython",
        "extra": "",
    }


def _marker_class():
    try:
        from packaging.markers import Marker
    except ImportError:  # pip vendors it: the bare interpreter scripts/find-python finds has pip
        from pip._vendor.packaging.markers import Marker
    return Marker


def locked_requirements(uv: str, env: dict[str, str]) -> list[dict]:
    """[{name, version, hashes}] of what the kit downloads: the lock's export minus EXCLUDE's trees,
    for the target's markers."""
    cmd = [uv, "export", "--frozen", "--no-dev", "--no-emit-workspace", "--no-header", "--no-annotate"]
    for name in EXCLUDE:
        cmd += ["--prune", name]
    out = subprocess.run(
        cmd, cwd=ROOT, check=True, capture_output=True, text=True, env=dict(os.environ, UV_PYTHON_DOWNLOADS="never")
    ).stdout
    Marker = _marker_class()
    reqs = []
    for entry in out.replace("\\\n", " ").splitlines():
        entry = entry.strip()
        if not entry or entry.startswith("#"):
            continue
        spec, _, marker = entry.partition(";")
        hashes = re.findall(r"--hash=(sha256:[0-9a-f]+)", marker or spec)
        marker = re.sub(r"--hash=\S+", "", marker).strip()
        spec = re.sub(r"--hash=\S+", "", spec).strip()
        if marker and not Marker(marker).evaluate(env):
            continue
        name, _, version = spec.partition("==")
        reqs.append({"name": norm(name), "version": version, "hashes": hashes})
    bad = [r["name"] for r in reqs if FORBIDDEN.match(r["name"])]
    if bad:
        raise SystemExit(f"gpu-kit: the lock reaches {bad} by another path than torch: add them to EXCLUDE")
    return reqs


def sdist_only() -> set[str]:
    """Packages whose locked version has no wheel at all (uv.lock lists each file it may install)."""
    import tomllib

    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    return {norm(p["name"]) for p in lock["package"] if not p.get("wheels") and "sdist" in p}


def expand_platforms(platforms: list[str]) -> list[str]:
    """pip takes --platform literally for perennial manylinux tags (manylinux_2_28_x86_64 does not
    admit a manylinux_2_17 wheel), so a glibc 2.Y tag is expanded to every older one it runs."""
    out: list[str] = []
    for tag in platforms:
        m = re.fullmatch(r"manylinux_2_(\d+)_(\w+)", tag)
        if not m:
            out.append(tag)
            continue
        minor, arch = int(m.group(1)), m.group(2)
        out += [f"manylinux_2_{y}_{arch}" for y in range(minor, 4, -1)]
        out += [
            f"{legacy}_{arch}"
            for legacy, y in (("manylinux2014", 17), ("manylinux2010", 12), ("manylinux1", 5))
            if minor >= y
        ]
    return list(dict.fromkeys(out))


def pip_target_args(python_version: str, platforms: list[str]) -> list[str]:
    args = ["--only-binary=:all:", "--python-version", python_version, "--implementation", "cp"]
    args += ["--abi", "cp" + python_version.replace(".", ""), "--abi", "abi3", "--abi", "none"]
    for tag in expand_platforms(platforms):
        args += ["--platform", tag]
    return args


def pip(*args: str, quiet: bool = True) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "pip", *args, "--disable-pip-version-check", "--no-input"]
    return subprocess.run(cmd + (["--quiet"] if quiet else []), capture_output=True, text=True)


def write_reqfile(path: Path, reqs: list[dict]) -> None:
    path.write_text(
        "".join(f"{r['name']}=={r['version']} " + " ".join(f"--hash={h}" for h in r["hashes"]) + "\n" for r in reqs)
    )


def build(args: argparse.Namespace) -> int:
    t0 = time.time()
    out = Path(args.out).resolve()
    cross = bool(args.platform)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    uv = find_uv()
    env = marker_env(args.python_version, args.platform)
    reqs = locked_requirements(uv, env)
    print(
        f"gpu-kit: {len(reqs)} locked packages for CPython {args.python_version} "
        f"{env['sys_platform']}/{env['platform_machine']} (pruned: {', '.join(EXCLUDE)})",
        flush=True,
    )

    no_wheel = sdist_only()
    wheels = [r for r in reqs if r["name"] not in no_wheel]
    built_here = [r for r in reqs if r["name"] in no_wheel]
    with tempfile.TemporaryDirectory() as tmp:
        reqfile = Path(tmp) / "locked.txt"
        write_reqfile(reqfile, wheels)
        t = time.time()
        proc = pip(
            "download",
            "--no-deps",
            "--require-hashes",
            "--dest",
            str(out),
            "-r",
            str(reqfile),
            *pip_target_args(args.python_version, args.platform),
        )
        if proc.returncode != 0:
            missing = re.findall(r"satisfies the requirement (\S+)", proc.stderr)
            raise SystemExit(
                f"gpu-kit: pip download failed{' (no wheel for the target: ' + ', '.join(missing) + ')' if missing else ''}:\n"
                + proc.stderr[-3000:]
            )
        print(f"gpu-kit: {len(wheels)} wheels downloaded in {time.time() - t:.0f} s", flush=True)
        for r in built_here:  # sdist only: a wheel built here, kept for another platform only if pure Python
            write_reqfile(reqfile, [r])
            wdir = Path(tmp) / r["name"]
            proc = pip(
                "wheel", "--no-deps", "--require-hashes", "--no-binary", r["name"], "-w", str(wdir), "-r", str(reqfile)
            )
            made = list(wdir.glob("*.whl")) if proc.returncode == 0 else []
            if not made:
                raise SystemExit(
                    f"gpu-kit: {r['name']}=={r['version']} (sdist only) did not build:\n{proc.stderr[-2000:]}"
                )
            if cross and not made[0].name.endswith("-none-any.whl"):
                raise SystemExit(
                    f"gpu-kit: {r['name']}=={r['version']} has no wheel and compiles: it cannot be built here for "
                    f"{args.platform}; build the kit on a machine of the node's platform"
                )
            shutil.move(str(made[0]), out / made[0].name)
            print(f"gpu-kit: {r['name']}=={r['version']} has no wheel on the index: built here ({made[0].name})")

    # graftbench and the plugin, from this checkout
    t = time.time()
    for path in WORKSPACE.values():
        subprocess.run(
            [uv, "build", "--wheel", "--quiet", "--python", sys.executable, "--out-dir", str(out), str(ROOT / path)],
            check=True,
            env=dict(os.environ, UV_PYTHON_DOWNLOADS="never"),
        )
    print(f"gpu-kit: graftbench and lerobot_policy_graftbench wheels built in {time.time() - t:.0f} s", flush=True)

    files = sorted(out.glob("*.whl"))
    by_name = {norm(f.name.split("-")[0]): f for f in files}
    expected = {r["name"] for r in reqs} | set(WORKSPACE)
    if set(by_name) != expected or len(files) != len(expected):
        raise SystemExit(
            f"gpu-kit: the kit's wheels do not match the list: extra {set(by_name) - expected}, "
            f"missing {expected - set(by_name)}"
        )
    forbidden = [f.name for n, f in by_name.items() if FORBIDDEN.match(n)]
    if forbidden:
        raise SystemExit(f"gpu-kit: forbidden wheels in the kit: {forbidden}")
    versions = {r["name"]: r["version"] for r in reqs}
    for name, f in by_name.items():
        versions.setdefault(name, f.name.split("-")[1])
    lines = [
        "# graftbench GPU kit: install with install.sh (pip --no-index --find-links . --no-deps --require-hashes)\n",
        "# the node provides torch, torchvision and their own requirements (docs/gpu-node.md)\n",
    ]
    for name, f in sorted(by_name.items()):
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        lines.append(f"{name}=={versions[name]} --hash=sha256:{digest}\n")
    (out / "requirements.txt").write_text("".join(lines))

    sizes = sorted(((f.stat().st_size, f.name) for f in files), reverse=True)
    total = sum(s for s, _ in sizes)
    torch_range = lerobot_requirement(by_name["lerobot"], "torch")
    tv_range = lerobot_requirement(by_name["lerobot"], "torchvision")
    (out / "kit.json").write_text(
        json.dumps(
            {
                "python": args.python_version,
                "platform": args.platform or [f"host: {env['sys_platform']}/{env['platform_machine']}"],
                "torch": torch_range,
                "torchvision": tv_range,
                "excluded": EXCLUDE,
                "built_from_sdist": [r["name"] for r in built_here],
                "bytes": total,
                "wheels": {name: f.name for name, f in sorted(by_name.items())},
            },
            indent=1,
        )
        + "\n"
    )
    install = INSTALL_SH.replace("@PYTHON@", args.python_version).replace("@TORCH@", torch_range)
    install = install.replace("@TORCHVISION@", tv_range).replace("@EXCLUDED@", " ".join(sorted(EXCLUDED_DISTS)))
    (out / "install.sh").write_text(install)
    (out / "install.sh").chmod(0o755)

    mb = total / 1e6
    print(f"gpu-kit: {out}: {len(files)} wheels, {mb:.1f} MB in all (target {args.max_mb:.0f} MB); largest:")
    for size, name in sizes[:8]:
        print(f"  {size / 1e6:7.1f} MB  {name}")
    print(
        f"gpu-kit: the node must have CPython {args.python_version}, torch {torch_range} and torchvision "
        f"{tv_range} built for that torch; done in {time.time() - t0:.0f} s"
    )
    if mb > CEILING_MB:
        print(f"gpu-kit: FAILED: over the {CEILING_MB} MB ceiling (scripts/gpu_kit.py, CEILING_MB): what is new above?")
        return 1
    if mb > args.max_mb:
        print(
            f"gpu-kit: over the {args.max_mb:.0f} MB target: the largest above are imported at module level on "
            "the check's path (docs/gpu-node.md, 'What the kit holds')"
        )
        return 1 if args.strict else 0
    return 0


def lerobot_requirement(wheel: Path, dist: str) -> str:
    """lerobot's requirement on `dist` (torch, torchvision), read from the kit's lerobot wheel."""
    import zipfile

    with zipfile.ZipFile(wheel) as z:
        meta = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        for line in z.read(meta).decode().splitlines():
            m = re.match(rf"Requires-Dist: {dist}\s*\(?([^;)]*)\)?\s*$", line)
            if m:
                return m.group(1).strip()
    return ""


# install.sh, written into the kit with the @...@ fields filled in.
INSTALL_SH = r"""#!/usr/bin/env bash
# Install the graftbench GPU kit (this folder) into a new venv on an offline node whose Python
# already has torch and torchvision (docs/gpu-node.md):
#   install.sh VENV [PYTHON]      PYTHON: the node's interpreter with torch (default $PYTHON, else python3)
# 1. VENV is made with --system-site-packages, so the node's torch and torchvision (and torch's own
#    requirements: sympy, networkx, jinja2, ...) are visible in it; where PYTHON is itself a venv
#    (whose packages a venv made from it would not see) its site-packages are added by a .pth file;
# 2. pip installs requirements.txt from this folder only: --no-index --find-links, --no-deps (the
#    list is the whole closure), hashes checked, --ignore-installed: a package the node has too (a
#    newer transformers, an older numpy) is installed into VENV all the same, and VENV's own
#    site-packages come first on sys.path, so the kit's pinned copy shadows the node's;
# 3. imports torch, torchvision, lerobot (and lerobot.policies, which loads the compiled wheels:
#    OpenCV, PyAV, pyarrow), transformers, timm, graftbench, and prints each one's version and
#    whether it is the kit's or the node's; warns where the node's torch is outside lerobot's range.
set -euo pipefail
KIT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
VENV=${1:?usage: install.sh VENV [PYTHON]}
PY=${2:-${PYTHON:-python3}}
export GPU_KIT_PYTHON=@PYTHON@ GPU_KIT_TORCH='@TORCH@' GPU_KIT_TORCHVISION='@TORCHVISION@' GPU_KIT_EXCLUDED='@EXCLUDED@'
# this folder only: no index, and none of the node's pip configuration (an index, extra find-links)
unset PIP_INDEX_URL PIP_EXTRA_INDEX_URL PIP_FIND_LINKS PIP_REQUIRE_VIRTUALENV
export PIP_NO_INDEX=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1 PIP_CONFIG_FILE=/dev/null
t0=$SECONDS

"$PY" - <<'EOF' || exit 2
import os, sys
want, have = os.environ["GPU_KIT_PYTHON"], "%d.%d" % sys.version_info[:2]
if have != want:
    sys.exit(f"install.sh: {sys.executable} is Python {have}; the kit's wheels are for CPython {want}")
missing = []
for mod in ("torch", "torchvision"):
    try:
        __import__(mod)
    except Exception as e:
        missing.append(f"{mod} ({type(e).__name__}: {e})")
if missing:
    sys.exit("install.sh: the node's Python lacks " + "; ".join(missing) + ": the kit brings neither (docs/gpu-node.md)")
EOF

if [ -e "$VENV" ]; then echo "install.sh: $VENV exists: give a new folder" >&2; exit 2; fi
err=$(mktemp)
if ! "$PY" -m venv --system-site-packages "$VENV" 2>"$err"; then
  # no ensurepip (Debian's python3 without python3-venv): a venv without pip, run with the node's pip
  echo "install.sh: a venv with pip failed ($(tail -1 "$err")); making one --without-pip" >&2
  rm -rf "$VENV"
  "$PY" -m venv --system-site-packages --without-pip "$VENV"
fi
rm -f "$err"
VPY="$VENV/bin/python"
node_sites=$("$PY" -c 'import site, sys; print("\n".join(site.getsitepackages()) if sys.prefix != sys.base_prefix else "")')
if [ -n "$node_sites" ]; then
  purelib=$("$VPY" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')
  printf '%s\n' "$node_sites" >"$purelib/_gpu_kit_node_site.pth"
  echo "install.sh: $PY is a venv: its site-packages follow the kit's ($purelib/_gpu_kit_node_site.pth)"
fi

t1=$SECONDS
"$VPY" -m pip install --quiet --no-index --find-links "$KIT" --no-deps --require-hashes --ignore-installed \
  --no-warn-script-location -r "$KIT/requirements.txt"
echo "install.sh: $(grep -c '^[a-z0-9]' "$KIT/requirements.txt") packages installed into $VENV in $((SECONDS - t1)) s"

# pip check: what the kit leaves out by design is filtered out; anything else is printed as a
# warning (the node's own packages are checked too)
"$VPY" -m pip check 2>&1 | "$VPY" -c '
import os, re, sys
excluded = set(os.environ["GPU_KIT_EXCLUDED"].split())
for line in sys.stdin:
    m = re.search(r"requires (\S+), which is not installed", line)
    if m and re.sub(r"[-_.]+", "-", m.group(1)).lower() in excluded or not line.strip() or "No broken" in line:
        continue
    print("install.sh: warning: pip check: " + line.strip())
' || true

"$VPY" - <<'EOF'
import importlib, importlib.metadata as md, os, sys, time
from packaging.specifiers import SpecifierSet
from packaging.version import Version

t = time.time()
problems = []
for name in ("torch", "torchvision", "lerobot", "lerobot.policies", "transformers", "timm", "graftbench"):
    try:
        mod = importlib.import_module(name)
    except Exception as e:
        problems.append(f"import {name}: {type(e).__name__}: {e}")
        continue
    if "." in name:
        continue
    where = "kit " if os.path.realpath(mod.__file__).startswith(os.path.realpath(sys.prefix) + os.sep) else "node"
    print(f"  {name:13s} {md.version(name):22s} {where}  {os.path.dirname(mod.__file__)}")
import torch

print(f"  torch's CUDA build {torch.version.cuda}; CUDA available here: {torch.cuda.is_available()}")
for dist, var in (("torch", "GPU_KIT_TORCH"), ("torchvision", "GPU_KIT_TORCHVISION")):
    have = Version(md.version(dist).split("+")[0])
    if have not in SpecifierSet(os.environ[var]):
        print(f"install.sh: warning: the node's {dist} {have} is outside lerobot 0.6.1's range {os.environ[var]}")
print(f"install.sh: imports checked in {time.time() - t:.0f} s")
if problems:
    sys.exit("install.sh: " + "; ".join(problems))
EOF
echo "install.sh: ready in $((SECONDS - t0)) s; from the repository checkout: $VPY bench/gpu_check.py"
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.environ.get("GPU_KIT_OUT", str(ROOT / "dist" / "gpu-kit")))
    ap.add_argument(
        "--python-version",
        default=os.environ.get("GPU_KIT_PYTHON_VERSION", LOCK_PYTHON),
        help=f"the node's Python (default {LOCK_PYTHON}: the only one the lock resolves for)",
    )
    ap.add_argument(
        "--platform",
        action="append",
        default=[p for p in os.environ.get("GPU_KIT_PLATFORM", "").split(",") if p],
        help="the node's wheel platform tag, e.g. manylinux_2_28_x86_64 (repeatable; default: this machine's)",
    )
    ap.add_argument(
        "--max-mb",
        type=float,
        default=float(os.environ.get("GPU_KIT_MAX_MB", TARGET_MB)),
        help=f"size target in MB (default {TARGET_MB}): the build says what dominates when over it",
    )
    ap.add_argument("--strict", action="store_true", help=f"exit 1 when over --max-mb (always over {CEILING_MB} MB)")
    args = ap.parse_args()
    if args.python_version != LOCK_PYTHON:
        print(
            f"gpu-kit: warning: uv.lock is resolved for Python {LOCK_PYTHON} only; a {args.python_version} kit "
            "has the same versions, which may lack wheels, and graftbench itself requires 3.12",
            file=sys.stderr,
        )
    return build(args)


if __name__ == "__main__":
    sys.exit(main())
