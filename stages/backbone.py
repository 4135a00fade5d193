"""backbone: the frozen base policy every cell of a (backbone, suite) grafts onto.

Paper profile: the released checkpoint (`lerobot/smolvla_base`, `lerobot/pi05_base`); nothing is
trained here, the stage records which one, and the cells load it. Smoke profile: the tiny
random-weight variants know nothing, and a frozen random backbone cannot use any image (measured:
zero-image, shuffled-image and SigLIP cells scored alike), so this stage first trains the tiny
policy natively -- its own tower, connector, language model and expert, all trainable -- on the
suite's training windows (`backbones.<name>.pretrain`), as the released policies were trained
before the study froze them, through the cells' training loop (recipe.train.fit). Output: base.json,
and base.safetensors when trained here; wall time and memory go to the manifest (`ctx.note`).

Shipped bases (`pretrain.shipped: bases/manifest.json`, the smoke and tour profiles): the tiny bases
that recipe trains are committed, like a released checkpoint, with a manifest of their sha256, the
recipe that made them and a digest of the training data they saw. The stage then trains nothing:
it checks that the manifest's recipe is the profile's and its training data this run's, checks the
file's sha256, and copies it. `python -m graftbench.make_bases` (`make bases`) re-creates them bit
for bit by running this stage with `shipped: null`; docs/tour.md says why and what it costs.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch

from graftbench import lock, remote, safetensors_stream
from graftbench.atomic import write_json_atomic
from graftbench.backbones.base import GraftSpec
from graftbench.backbones.loading import RECIPE_SETTINGS, RECORDED_SETTINGS
from graftbench.engine.context import StageContext
from graftbench.engine.errors import ConfigError
from graftbench.engine.hashing import canonical_json, sha256_file
from graftbench.profile_schema import Backbone, DataFeatures
from graftbench.recipe.cell import build_cell, device, features_of, load_data
from graftbench.recipe.train import Recipe, fit_node

PROTOCOL = "native"  # the unmodified tower and connector (graft.protocols)
SHIPPED_FORMAT = 1  # bases/manifest.json's format number
REMAKE = "re-create the bases with `make bases` (python -m graftbench.make_bases)"


def base_recipe(backbone: Backbone, data_features: DataFeatures, frames_size: int) -> dict:
    """Every profile value a tiny base's training reads: a shipped base must have been made with
    exactly these (`pretrain.shipped` itself aside). The pretrain block without its defaults, so a
    profile that writes `weight_decay: 0.0` out and one that leaves it to the default ask for the
    same recipe."""
    pretrain = backbone.pretrain
    return {
        "variant": backbone.variant,
        "pool_grid": backbone.pool_grid,
        "pretrain": pretrain.model_dump(mode="json", exclude_defaults=True, exclude={"shipped"}) if pretrain else {},
        "data.features": data_features.model_dump(mode="json"),
        "frames.size": frames_size,
    }


def training_data_digest(split_dir: Path, frames_dir: Path, suite: str) -> str:
    """sha256 of everything a base's training reads of one suite (recipe.cell.load_data): its split
    entry, window starts, normalisation statistics and frame cache (about 1 GB on smoke: 0.7 s)."""
    import hashlib

    h = hashlib.sha256(canonical_json(json.loads((split_dir / "split.json").read_text())[suite]).encode())
    files = [split_dir / "windows" / f"{suite}_{part}.npy" for part in ("train", "val")]
    files.append(split_dir / "norm_stats" / f"{suite}.json")
    files += sorted(p for p in (frames_dir / suite).rglob("*") if p.is_file())
    for path in files:
        h.update(f"\0{path.relative_to(path.parents[1]).as_posix()}\0".encode())
        h.update(sha256_file(path).encode())
    return h.hexdigest()


def _first_difference(made: dict, asked: dict, prefix: str = "") -> tuple[str, object, object]:
    for key in sorted(set(made) | set(asked)):
        a, b = made.get(key), asked.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            if a != b:
                return _first_difference(a, b, f"{prefix}{key}.")
        elif a != b:
            return f"{prefix}{key}", a, b
    return prefix.rstrip("."), made, asked


def take_shipped(ctx: StageContext, name: str, suite: str, bcfg: Backbone) -> None:
    """Copy the committed base of (name, suite) into ctx.out after checking recipe, data and sha256."""
    field = f"backbones.{name}.pretrain.shipped"
    relative = bcfg.pretrain.shipped
    manifest_path = ctx.root / relative
    train_here = f"set {field}: null to train the base here"
    if not manifest_path.is_file():
        raise ConfigError(ctx.profile_path, field, f"{relative}: no such file", f"{REMAKE}, or {train_here}")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("format") != SHIPPED_FORMAT:
        raise ConfigError(
            relative, "format", f"is {manifest.get('format')!r}, this code reads {SHIPPED_FORMAT}", REMAKE
        )
    entry = manifest.get("bases", {}).get(f"{name}/{suite}")
    if entry is None:
        raise ConfigError(
            relative, f"bases.{name}/{suite}", "no such base in the manifest", f"{REMAKE}, or {train_here}"
        )
    asked = base_recipe(bcfg, ctx.cfg.data.features, ctx.cfg.frames.size)
    if entry["recipe"] != asked:
        key, made, want = _first_difference(entry["recipe"], asked)
        raise ConfigError(
            relative,
            f"bases.{name}/{suite}.recipe.{key}",
            f"the shipped base was made with {made!r}, the profile asks {want!r}",
            f"{train_here}, or {REMAKE}",
        )
    seen = training_data_digest(ctx.input("split"), ctx.input("frames"), suite)
    if entry["training_data"] != seen:
        raise ConfigError(
            relative,
            f"bases.{name}/{suite}.training_data",
            f"the shipped base was trained on other data (digest {entry['training_data'][:12]}, this run's {seen[:12]})",
            f"{REMAKE}, or {train_here}",
        )
    weights = manifest_path.parent / entry["file"]
    digest = sha256_file(weights) if weights.is_file() else "missing"
    if digest != entry["sha256"]:
        raise ConfigError(
            weights.relative_to(ctx.root).as_posix(),
            "",
            f"sha256 {digest[:12]} is not the manifest's {entry['sha256'][:12]}",
            f"restore it (git checkout {weights.parent.relative_to(ctx.root).as_posix()}), or {REMAKE}",
        )
    shutil.copyfile(weights, ctx.out / "base.safetensors")
    write_json_atomic(
        ctx.out / "base.json",
        {
            "backbone": name,
            "suite": suite,
            "base": f"{bcfg.variant} trained by `make bases`, shipped in {relative}",
            "trained_here": False,
            "cuda_dtype": bcfg.cuda_dtype,
            "recipe_settings": RECIPE_SETTINGS,
            "shipped": {"manifest": relative, "file": entry["file"], "sha256": entry["sha256"]},
            "pretrain": asked["pretrain"],
            "loss": entry["loss"],
        },
    )
    ctx.log(f"shipped base {entry['file']} (sha256 {entry['sha256'][:12]}, recipe and training data checked)")


def _locked(ctx: StageContext, bcfg: Backbone) -> dict:
    """A released checkpoint under the profile's lock: its commit and those of what it loads in turn
    (the SmolVLA VLM, the pi0.5 tokenizer), every file checked now, before any cell loads it; the
    dtypes its weights are stored in (from the safetensors header); and a declared depth reduction
    (`layers`)."""
    out = {"layers": bcfg.layers} if bcfg.layers else {}
    with remote.pinned(ctx.root, ctx.profile) as pin:
        if Path(bcfg.variant).is_dir():
            folder = Path(bcfg.variant)
            return {**out, "stored_dtypes": _stored_dtypes(folder), "released_settings": _released_settings(folder)}
        if pin is None:
            return out
        variant = bcfg.variant
        folder = remote.folder(variant)
        loads = {}
        for more in lock.loaded_in_turn(lock.RemoteInput(variant, "model", "backbone"), folder):
            remote.folder(more.repo_id)
            loads[more.repo_id] = remote.revision(more.repo_id)
        return {
            **out,
            "revision": remote.revision(variant),
            "loads": loads,
            "stored_dtypes": _stored_dtypes(folder),
            "released_settings": _released_settings(folder),
        }


def _released_settings(folder: Path) -> dict:
    """What the released config.json says of the settings the recipe fixes or records (absent
    ones are left out): beside `recipe_settings`, the record of what a cell overrides."""
    config = json.loads((folder / "config.json").read_text())
    return {k: config[k] for k in (*RECIPE_SETTINGS, *RECORDED_SETTINGS) if k in config}


def _stored_dtypes(folder: Path) -> dict[str, int]:
    """{dtype: values} of a checkpoint's model.safetensors, e.g. {"F32": 3616757520} (the cells cast
    them to the compute dtype when they load it)."""
    return safetensors_stream.dtype_counts(folder / "model.safetensors")


def run(ctx: StageContext) -> None:
    torch.set_num_threads(ctx.cfg.train.threads)
    name, suite = ctx.cell.backbone, ctx.cell.suite
    bcfg = ctx.cfg.backbones[name]
    pretrain = bcfg.pretrain
    if pretrain and pretrain.shipped:
        take_shipped(ctx, name, suite, bcfg)
        return
    if not pretrain:
        # cuda_dtype: the frozen weights' dtype on CUDA (elsewhere: train.precision's, recipe.precision)
        doc = {
            "backbone": name,
            "suite": suite,
            "base": bcfg.variant,
            "trained_here": False,
            "cuda_dtype": bcfg.cuda_dtype,
            "recipe_settings": RECIPE_SETTINGS,  # set on the released config by every cell (backbones.loading)
        }
        doc.update(_locked(ctx, bcfg))
        write_json_atomic(ctx.out / "base.json", doc)
        ctx.log(f"base: {bcfg.variant} as released" + (f" at {doc['revision'][:12]}" if "revision" in doc else ""))
        return
    data = load_data(ctx.input("split"), ctx.input("frames"), suite)
    features = features_of(ctx.cfg.data.features, data.chunk, ctx.cfg.frames.size)
    recipe = Recipe.for_base(pretrain)
    dev = device()
    built = build_cell(name, GraftSpec(protocol=PROTOCOL, grid=bcfg.pool_grid), bcfg, features, data.norm_stats, dev)
    built.policy.requires_grad_(True)
    fitted = fit_node(ctx, built, data, recipe, dev)
    from safetensors.torch import save_file

    # the whole state (buffers too); clones: safetensors refuses tensors that share storage (tied weights)
    save_file(
        {k: v.detach().cpu().clone().contiguous() for k, v in built.policy.state_dict().items()},
        ctx.out / "base.safetensors",
    )
    losses = fitted.losses
    write_json_atomic(
        ctx.out / "base.json",
        {
            "backbone": name,
            "suite": suite,
            "base": f"{bcfg.variant} trained here",
            "trained_here": True,
            "cuda_dtype": bcfg.cuda_dtype,  # the cells' frozen weights on CUDA; trained here in fp32
            "recipe_settings": RECIPE_SETTINGS,
            "pretrain": pretrain.model_dump(mode="json", exclude={"shipped"}),
            "losses": losses,
        },
    )
    ctx.log(f"pretrained {recipe.steps} steps: loss {losses[0]:.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}")
