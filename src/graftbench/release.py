"""What a release bundle (`graftbench export`) adds to the engine's nodes, through pipeline.yaml
`release.card` and `release.extra`: the model card (README.md with YAML metadata and the main
table computed from the bundle's results log), and every trained cell in lerobot's own policy
format under policies/<cell id>/ (`lerobot_policies`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from .backbones import is_local_variant
from .engine.errors import ConfigError
from .graft.encoders import display_name
from .stats.compare import random_weights
from .stats.tables import cell_summary

if TYPE_CHECKING:
    from .profile_schema import Profile


def model_card(rows: list[dict], profile: Profile, freeze: dict, index: dict) -> str:
    suites = profile.data.suites
    backbones = profile.backbones
    meta = {
        "library_name": "graftbench",
        "license": "apache-2.0",
        "tags": ["robotics", "lerobot", "vision-language-action", "frozen-backbone-grafting"],
        "datasets": sorted(s.repo_id for s in suites.values() if s.kind == "hub"),
        "base_model": sorted(c.variant for n, c in backbones.items() if not is_local_variant(n, c.variant)),
    }
    meta = {k: v for k, v in meta.items() if v}
    random = random_weights(profile.encoders, backbones)
    metric = freeze["study"]["metric"]["primary"]
    lines = [
        "---",
        yaml.safe_dump(meta, sort_keys=False).strip(),
        "---",
        "",
        f"# graftbench release: profile `{index['profile']}`",
        "",
        f"{len(index['nodes'])} artifacts of the stages {', '.join(index['stages'])} (trained heads, and the "
        f"bases trained here, if any), each with its manifest; the results log of {len(rows)} cells; the "
        f"input manifests. Freeze-list digest `{index['freeze_digest'][:12]}`.",
        "",
    ]
    if random:
        lines += [
            "**Random-weight encoders or locally generated backbones: the numbers below test the pipeline; "
            "the ranking they show means nothing about the encoders.**",
            "",
        ]
    lines += [
        "Re-derive every results row from these heads (evaluate, controls, stats, report; no training):",
        "",
        "```sh",
        f"graftbench run --profile {index['profile']} --heads <this folder>",
        "```",
        "",
        f"## Main table: {metric} (mean over seeds, P1)",
        "",
        "| backbone | suite | encoder | mean | seeds |",
        "|---|---|---|---|---|",
    ]
    summary = cell_summary([r for r in rows if r.get("protocol") == "P1"], metric)
    for (b, s, e, _), c in sorted(summary.items()):
        lines.append(f"| {b} | {s} | {display_name(e)} | {c['mean']:.4f} | {', '.join(map(str, c['seeds']))} |")
    return "\n".join(lines) + "\n"


def lerobot_policies(ws, out, index: dict) -> None:
    """policies/<cell id>/ for every trained cell of the bundle, written by lerobot's own
    `save_pretrained` (the policy's and its two processor pipelines'), loadable by lerobot's
    factory once the `lerobot_policy_graftbench` plugin is installed (it is, with graftbench):

        policy = get_policy_class("graftbench").from_pretrained("<bundle>/policies/<cell id>")
        pre, post = make_pre_post_processors(policy.config, pretrained_path="<bundle>/policies/<cell id>")

    Each cell is rebuilt as a user's load rebuilds it (`GraftbenchPolicy`), given the tensors of
    its bundle nodes (the base trained here, if any, with graftbench's base-loading rule, then
    the trained ones, exactly), and saved: model.safetensors holds what has no public reference,
    config.json where the frozen rest comes from (`frozen_weights`, chosen by `policy_config`)."""
    import json

    from safetensors.torch import load_file

    from lerobot_policy_graftbench import GraftbenchPolicy, exported_processors

    from . import lock
    from .backbones.base import Built, GraftSpec
    from .backbones.loading import load_base_weights
    from .recipe.train import load_trained

    out = Path(out)
    profile = ws.profile
    nodes = index["nodes"]
    locked = lock.load(ws.root, profile.name)
    split = ws.store.out_dir(ws.store.read_ref(profile.name, "split", None)["key"])  # norm_stats/<suite>.json
    for label, item in nodes.items():
        if item["stage"] != "train":
            continue
        folder = out / item["folder"]
        cell = next(n.cell for n in ws.nodes["train"] if n.label == label)
        base_label = f"backbone[backbone={cell.backbone},suite={cell.suite}]"
        base = out / nodes[base_label]["folder"] / "base.safetensors" if base_label in nodes else None
        trained_here = base is not None and base.is_file()
        graft = json.loads((folder / "graft.json").read_text())
        config, tokenizer = policy_config(profile, cell, graft, locked, trained_here)
        norm_stats = json.loads((split / "norm_stats" / f"{cell.suite}.json").read_text())
        policy = GraftbenchPolicy(config, norm_stats=norm_stats, export=True)
        if trained_here:
            load_base_weights(policy.model, load_file(base))
        load_trained(Built(policy.model, None, None, GraftSpec.from_dict(graft)), folder)
        target = out / "policies" / item["cell_id"]
        policy.save_pretrained(target)
        for pipeline in exported_processors(policy, tokenizer):
            pipeline.save_pretrained(target)


def policy_config(profile, cell: dict, graft: dict, locked: dict | None, base_trained_here: bool):
    """(GraftbenchConfig, tokenizer reference) of one cell: the standard lerobot features, the
    graft, and `frozen_weights` -- where each frozen part comes from, decided by what can be
    referenced exactly:

      encoder   pretrained=False: its seed (rebuilt; sha256 recorded at export, checked at load);
                pretrained timm weights the lock pins: the hub at that commit; anything else
                (a local weights file, unlocked weights): stored in model.safetensors
      backbone  trained or generated here (a local variant): stored; a released checkpoint: the
                hub at its locked commit (an unlocked one is refused); a local folder: its path

    `profile` is the engine's Profile (name, path, get(dotted key)); `locked` its lock document
    (None: no lock)."""
    from lerobot_policy_graftbench import GraftbenchConfig

    from .backbones.base import GraftSpec

    spec = GraftSpec.from_dict(graft)
    name = cell.backbone
    bcfg = profile.get(f"backbones.{name}")
    variant = bcfg["variant"]
    inputs = (locked or {}).get("inputs", {})
    hub: dict = {}
    frozen: dict = {}
    if spec.uses_candidate_encoder:
        frozen["encoder"], encoder_hub = _frozen_encoder(spec, inputs)
        hub.update(encoder_hub)
    backbone_frozen, backbone_hub, tokenizer = _frozen_backbone(profile, name, variant, inputs, base_trained_here)
    frozen.update(backbone_frozen)
    hub.update(backbone_hub)
    if hub:
        frozen["hub"] = hub
    chunk = profile.get("split.chunk")
    inputs_features, output_features = _policy_features(profile, chunk)
    config = GraftbenchConfig(
        backbone=name,
        variant=variant,
        layers=bcfg.get("layers"),
        cell=dict(cell),
        graft=spec.to_dict(),
        frozen_weights=frozen,
        chunk_size=chunk,
        n_action_steps=chunk,
        input_features=inputs_features,
        output_features=output_features,
        lr=float(profile.get("train.optimizer")["lr"]),
        device="cpu",
    )
    return config, tokenizer


def _frozen_encoder(spec, inputs: dict) -> tuple[dict, dict]:
    """Where the cell's candidate encoder comes from (`frozen_weights.encoder`), and the lock entry
    of the hub repository it names ({} where none) -> (source, {repo id: lock entry})."""
    import timm

    from .backbones.base import ENCODER_INIT_SEED

    tag = spec.pretrained_tag  # timm's pinned <architecture>.<tag> (graft.json)
    hub_id = timm.models.get_pretrained_cfg(tag).hf_hub_id if spec.pretrained else None
    if spec.weights_file:  # build_encoder reads it whatever `pretrained` says
        return {"source": "stored"}, {}
    if not spec.pretrained:
        return {"source": "seed", "pretrained_tag": tag, "init_seed": ENCODER_INIT_SEED}, {}
    if hub_id in inputs:
        return {"source": "hub", "repo_id": hub_id, "revision": inputs[hub_id]["revision"]}, {hub_id: inputs[hub_id]}
    return {"source": "stored"}, {}


def _frozen_backbone(profile, name: str, variant: str, inputs: dict, base_trained_here: bool):
    """Where the frozen backbone (and, from the hub, the tokenizer it loads in turn) comes from ->
    ({"backbone": source[, "tokenizer": source]}, {repo id: lock entry}, tokenizer reference or None).
    A released checkpoint the lock does not pin is refused."""
    if base_trained_here or is_local_variant(name, variant):
        return {"backbone": {"source": "stored"}}, {}, None
    if Path(variant).is_dir():
        return {"backbone": {"source": "folder", "path": str(variant)}}, {}, None
    if variant not in inputs:
        raise ConfigError(
            profile.path,
            f"backbones.{name}.variant",
            f"{variant}: a released checkpoint the profile's lock does not pin cannot be referenced by an exported cell",
            f"lock it (`graftbench lock --profile {profile.name}`), run, then export",
        )
    frozen = {"backbone": {"source": "hub", "repo_id": variant, "revision": inputs[variant]["revision"]}}
    # the checkpoint and what it loads in turn (lock.loaded_in_turn): SmolVLA's VLM repository,
    # pi0.5's tokenizer; that second one is also where the processor's tokenizer comes from
    role = f"backbones.{name}"
    mine = {r: e for r, e in inputs.items() if e.get("role") == role or str(e.get("role")).startswith(role + " (")}
    turn = sorted(r for r in mine if r != variant)
    tokenizer = None
    if len(turn) == 1:
        tokenizer = {"repo_id": turn[0], **mine[turn[0]]}
        frozen["tokenizer"] = {"source": "hub", "repo_id": turn[0], "revision": mine[turn[0]]["revision"]}
    return frozen, mine, tokenizer


def _policy_features(profile, chunk: int):
    """lerobot's (input features, output features) of the profile's cameras, state and action."""
    from .backbones.features import Features

    feats = profile.get("data.features")
    features = Features(
        tuple(feats["cameras"]), feats["state_dim"], feats["action_dim"], chunk, profile.get("frames.size")
    )
    return features.policy_features()
