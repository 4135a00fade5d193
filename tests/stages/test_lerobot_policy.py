"""An exported cell as lerobot's own tooling meets it: the factory loads it strictly (nothing
missing, nothing unexpected), the standard features are set, lerobot's processors load from the
folder, and `select_action` on a raw LeRobotDataset frame returns graftbench's evaluation action.
The frozen weights are referenced, not stored: a seed-drawn encoder is checked by its sha256, and a
released backbone and timm weights load at their locked commit from an offline hub cache (tiny
stand-ins, no pipeline run)."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil

import pytest
import torch
import yaml

from graftbench.records import Cell
from tests.conftest import ROOT, SMOKE_CELLS, out_dir, pinned_tag
from tests.stages.test_release import _ctx

REPVIT = pinned_tag("repvit_m1")

CAMERAS = ("observation.images.image", "observation.images.wrist_image")


@pytest.fixture(scope="module")
def exported(evaluated, tmp_path_factory):
    """policies/<cell>/ of one bundle per session cell (export: seconds on top of the session's run)."""
    from graftbench.engine.bundle import export

    out = {}
    for name, cell in SMOKE_CELLS.items():
        bundle = tmp_path_factory.mktemp("bundle") / name
        export(evaluated, bundle, only=cell)
        out[name] = bundle / "policies" / cell
    return out


def _lerobot():
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what lerobot-train / lerobot-eval do: finds lerobot_policy_graftbench
    return get_policy_class("graftbench"), make_pre_post_processors


def _load(folder, caplog):
    """The factory's policy and processors, and what lerobot logged about keys while loading."""
    policy_cls, make_processors = _lerobot()
    with caplog.at_level(logging.WARNING):
        policy = policy_cls.from_pretrained(folder)
        pre, post = make_processors(policy.config, pretrained_path=str(folder))
    return policy, pre, post, [r.getMessage() for r in caplog.records if "key(s)" in r.getMessage()]


@pytest.mark.parametrize("backbone", sorted(SMOKE_CELLS))
def test_lerobot_loads_an_exported_cell_strictly_with_standard_features(exported, backbone, caplog):
    from lerobot.configs import FeatureType
    from safetensors import safe_open

    folder = exported[backbone]
    policy, pre, _, logged = _load(folder, caplog)
    assert logged == []  # no "Missing key(s)" / "Unexpected key(s)" from lerobot's loader
    with safe_open(str(folder / "model.safetensors"), "pt") as f:
        stored = set(f.keys())
    everything = set(policy.state_dict())
    # the file and the references partition the model: the frozen encoder is referenced (its seed),
    # the tiny base trained here and the head are stored, the removed native modules are nowhere
    assert stored == set(policy.stored_keys) and not stored & policy.referenced_keys
    assert stored | policy.referenced_keys == everything
    assert policy.referenced_keys and all(".grafted_vision.encoder." in k for k in policy.referenced_keys)
    removed = ("vision_model.", "connector.", "vision_tower.", "multi_modal_projector.")
    assert not [k for k in stored if any(r in k for r in removed)]
    frozen = policy.config.frozen_weights
    assert frozen["encoder"]["source"] == "seed" and len(frozen["encoder"]["sha256"]) == 64
    assert frozen["backbone"] == {"source": "stored"}
    # lerobot's standard fields, as lerobot's PolicyFeature / FeatureType
    cfg = policy.config
    assert {k: (f.type, f.shape) for k, f in cfg.input_features.items()} == {
        **{cam: (FeatureType.VISUAL, (3, 224, 224)) for cam in CAMERAS},
        "observation.state": (FeatureType.STATE, (8,)),
    }
    assert {k: (f.type, f.shape) for k, f in cfg.output_features.items()} == {"action": (FeatureType.ACTION, (7,))}
    names = [type(s).__name__ for s in pre.steps]
    assert "GraftbenchFramesProcessorStep" in names and "GraftbenchTokenizerProcessorStep" in names
    # portable: nothing in the folder names a path of the machine that exported it
    for path in folder.glob("*.json"):
        assert "/tmp" not in path.read_text() and ".cache" not in path.read_text(), path.name


@pytest.mark.parametrize("backbone", sorted(SMOKE_CELLS))
def test_select_action_on_a_raw_frame_is_graftbenchs_evaluation_action(evaluated, exported, backbone, caplog):
    """A validation frame as LeRobotDataset serves it (128 px PNG frames) through lerobot's route:
    preprocessor -> select_action -> postprocessor. graftbench's route: its frame cache (224 px),
    its processors, its evaluation loop (recipe.evaluate) on that one window. Noise: both seed
    torch's global RNG with the evaluation's sampling seed right before the call (batch 0 of
    batch size 1), so flow matching draws the same noise. Equal to the bit against the evaluation
    run with the encoder online (what the exported policy does); within float tolerance of the
    evaluation as the study ran it, from the features stage's cached encoder grids."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from graftbench.recipe.evaluate import evaluate
    from graftbench.recipe.train import load_trained
    from stages.train import cell_setup

    cell = SMOKE_CELLS[backbone]
    node = next(n for n in evaluated.nodes["evaluate"] if n.cell_id == cell)
    setup = cell_setup(_ctx(evaluated, node))
    data, built, grids = setup.data, setup.built, setup.grids
    load_trained(built, out_dir(evaluated, "train", cell))
    cfg = evaluated.profile.get("evaluate")
    one = dataclasses.replace(data, val=data.val[:1])
    (online,) = evaluate(built, one, None, cfg["sampling_seed"], cfg["control_seed"], 1)[1]
    (cached,) = evaluate(built, one, grids, cfg["sampling_seed"], cfg["control_seed"], 1)[1]

    policy, pre, post, _ = _load(exported[backbone], caplog)
    fetch = out_dir(evaluated, "fetch")
    info = json.loads((fetch / "datasets.json").read_text())[node.cell.suite]
    raw = LeRobotDataset(info["repo_id"], root=fetch / info["folder"])[int(data.val[0])]
    assert raw[CAMERAS[0]].shape == (3, 128, 128)  # the dataset's own size, not the study's 224
    observation = {k: v for k, v in raw.items() if k.startswith("observation.") or k == "task"}
    policy.reset()
    torch.manual_seed(cfg["sampling_seed"])
    action = post(policy.select_action(pre(observation)))
    assert action.shape == (1, 7)
    assert torch.equal(action[0], torch.tensor(online["pred"][0]))
    torch.testing.assert_close(action[0], torch.tensor(cached["pred"][0]), rtol=0, atol=1e-5)
    # the next call plays the chunk's second step, as lerobot-eval expects of a chunking policy
    assert torch.equal(post(policy.select_action(pre(observation)))[0], torch.tensor(online["pred"][1]))


def test_a_changed_file_or_a_redrawn_encoder_is_refused_in_one_line(exported, tmp_path, caplog):
    from safetensors.torch import load_file, save_file

    from graftbench.engine.errors import ConfigError

    policy_cls, _ = _lerobot()
    folder = tmp_path / "cell"
    shutil.copytree(exported["smolvla"], folder)
    tensors = load_file(folder / "model.safetensors")
    key = next(k for k in sorted(tensors) if ".grafted_vision.head." in k)
    save_file({**tensors, "model.extra.weight": torch.zeros(1)}, folder / "model.safetensors")
    with pytest.raises(ConfigError, match=r"1 unexpected key\(s\) \['model.extra.weight'\]") as exc:
        policy_cls.from_pretrained(folder)
    assert "\n" not in str(exc.value)
    save_file({k: v for k, v in tensors.items() if k != key}, folder / "model.safetensors")
    with pytest.raises(ConfigError, match=r"1 missing key\(s\)"):
        policy_cls.from_pretrained(folder)
    save_file(tensors, folder / "model.safetensors")
    config = json.loads((folder / "config.json").read_text())
    config["frozen_weights"]["encoder"]["sha256"] = "0" * 64
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(
        ConfigError, match=r"frozen_weights.encoder.sha256: repvit_m1\.dist_in1k redrawn from seed 0"
    ) as exc:
        policy_cls.from_pretrained(folder)
    assert "\n" not in str(exc.value)


# ---- the paper's case: everything frozen referenced at a locked commit -------------------------
CHECKPOINT = "graftbench-test/smolvla_tiny"  # stands in for lerobot/smolvla_base
VLM = "graftbench-test/smolvlm_tiny"  # what it loads in turn (vlm_model_name)
NORM_STATS = {
    key: {
        s: [v] * dim for s, v in (("mean", 0.0), ("std", 1.0), ("min", -1.0), ("max", 1.0), ("q01", -1.0), ("q99", 1.0))
    }
    for key, dim in (("observation.state", 8), ("action", 7))
}


def _profile(variant=CHECKPOINT, **encoder):
    from graftbench.engine.config import Profile

    data = yaml.safe_load((ROOT / "profiles" / "smoke.yaml").read_text())
    data["backbones"]["smolvla"].update(variant=variant, pretrain=None)
    data["encoders"]["repvit_m1"].update(encoder)
    return Profile(ROOT / "profiles" / "released-test.yaml", "released-test", data)


@pytest.fixture
def released(tmp_path, monkeypatch):
    """An offline hub cache holding a tiny 'released' SmolVLA checkpoint, the VLM repository it
    names, and timm weights for RepViT-M1 under timm's repository id (random weights drawn from
    seeds other than graftbench's, so a load from the wrong place shows), and their lock."""
    import timm
    from huggingface_hub import constants
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy

    from graftbench import hub, lock, standins
    from graftbench.backbones.features import Features
    from graftbench.backbones.smolvla import vlm_dir

    home = tmp_path / "hf"
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(home / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    shutil.copytree(vlm_dir("tiny"), tmp_path / "vlm")
    standins.publish(home, "model", VLM, tmp_path / "vlm")
    features = Features(CAMERAS, 8, 7, 50, 224)
    config = SmolVLAConfig(
        vlm_model_name=str(vlm_dir("tiny")),
        load_vlm_weights=False,
        **features.policy_config("cpu", resize_imgs_with_padding=(256, 256)),
    )
    torch.manual_seed(7)
    checkpoint = SmolVLAPolicy(config)
    checkpoint.config.vlm_model_name = VLM
    checkpoint.save_pretrained(tmp_path / "checkpoint")
    standins.publish(home, "model", CHECKPOINT, tmp_path / "checkpoint")
    weights = timm.models.get_pretrained_cfg("repvit_m1").hf_hub_id
    torch.manual_seed(123)
    timm.models._hub.save_for_hf(timm.create_model("repvit_m1"), str(tmp_path / "timm"), safe_serialization=True)
    standins.publish(home, "model", weights, tmp_path / "timm")
    inputs = {}
    for repo, role, reads in (
        (CHECKPOINT, "backbones.smolvla", "checkpoint"),
        (VLM, "backbones.smolvla (vlm_model_name)", "vlm"),
        (weights, "encoders.repvit_m1", "timm"),
    ):
        commit, snapshot = lock.cached_snapshot(home, lock.RemoteInput(repo, "model", role))
        inputs[repo] = {
            "repo_type": "model",
            "revision": commit,
            "role": role,
            "reads": reads,
            "allow_patterns": list(hub.READS[reads]),
            "files": lock.file_digests(snapshot),
        }
    doc = {"format": lock.FORMAT, "profile": "released-test", "inputs": inputs}
    return {"home": home, "weights": weights, "lock": doc}


def test_a_released_backbone_and_timm_weights_are_referenced_at_their_locked_commit(released, tmp_path, caplog):
    from safetensors.torch import load_file

    from graftbench import standins
    from graftbench.backbones.base import GraftSpec
    from graftbench.engine.errors import ConfigError
    from graftbench.release import policy_config
    from lerobot_policy_graftbench import GraftbenchPolicy, exported_processors

    cell = Cell(**{"backbone": "smolvla", "suite": "spatial", "encoder": "repvit_m1", "seed": 42, "protocol": "P1"})
    graft = GraftSpec(
        protocol="P1", encoder="repvit_m1", grid=8, pretrained=True, seed=42, input_size=112, pretrained_tag=REPVIT
    )
    config, tokenizer = policy_config(_profile(pretrained=True), cell, graft.to_dict(), released["lock"], False)
    locked = released["lock"]["inputs"]
    weights = released["weights"]
    assert config.frozen_weights["encoder"] == {
        "source": "hub",
        "repo_id": weights,
        "revision": locked[weights]["revision"],
    }
    assert config.frozen_weights["backbone"] == {
        "source": "hub",
        "repo_id": CHECKPOINT,
        "revision": locked[CHECKPOINT]["revision"],
    }
    assert config.frozen_weights["hub"] == locked and tokenizer["repo_id"] == VLM

    policy = GraftbenchPolicy(config, norm_stats=NORM_STATS)
    folder = tmp_path / "cell"
    policy.save_pretrained(folder)
    for pipeline in exported_processors(policy, tokenizer):
        pipeline.save_pretrained(folder)
    # only what the cell trained is stored: the head
    trained = {k for k, p in policy.named_parameters() if p.requires_grad}
    assert set(load_file(folder / "model.safetensors")) == trained and all(".head." in k for k in trained)

    theirs, pre, post, logged = _load(folder, caplog)
    assert logged == []
    # the frozen weights are the cache's, at the locked commit: the stand-ins' own random draws
    snapshot = standins.repo_folder(released["home"], "model", weights) / "snapshots" / locked[weights]["revision"]
    timm_file = load_file(snapshot / "model.safetensors")
    encoder = theirs.model.model.vlm_with_expert.grafted_vision.encoder.model.state_dict()
    shared = sorted(set(timm_file) & set(encoder))
    assert len(shared) > 600 and all(torch.equal(timm_file[k], encoder[k]) for k in shared)
    snapshot = (
        standins.repo_folder(released["home"], "model", CHECKPOINT) / "snapshots" / locked[CHECKPOINT]["revision"]
    )
    base = load_file(snapshot / "model.safetensors")
    mine = theirs.state_dict()
    kept = [k for k in base if f"model.{k}" in mine]
    assert len(kept) > 50 and all(torch.equal(base[k], mine[f"model.{k}"]) for k in kept)
    tokenizer_step = next(s for s in pre.steps if type(s).__name__ == "GraftbenchTokenizerProcessorStep")
    assert tokenizer_step.tokenizer_name.startswith(
        str(released["home"] / "hub" / "models--graftbench-test--smolvlm_tiny")
    )
    frame = {cam: torch.rand(3, 256, 256, generator=torch.Generator().manual_seed(i)) for i, cam in enumerate(CAMERAS)}
    frame.update({"observation.state": torch.zeros(8), "task": "pick up the block"})
    actions = []
    for p in (policy, theirs):
        p.reset()
        torch.manual_seed(0)
        actions.append(post(p.select_action(pre(dict(frame)))))
    assert torch.equal(*actions)

    # a cache without the locked weights: one line naming the repository and the commit
    shutil.rmtree(standins.repo_folder(released["home"], "model", weights))
    with pytest.raises(ConfigError, match=rf"{weights}: the locked commit {locked[weights]['revision'][:12]}") as exc:
        _load(folder, caplog)
    assert "\n" not in str(exc.value)


def test_what_cannot_be_referenced_exactly_is_stored_or_refused(released):
    from graftbench.backbones.base import GraftSpec
    from graftbench.engine.errors import ConfigError
    from graftbench.release import policy_config

    cell = Cell(**{"backbone": "smolvla", "suite": "spatial", "encoder": "repvit_m1", "seed": 42, "protocol": "P1"})
    lock = released["lock"]
    local = GraftSpec(
        protocol="P1", encoder="repvit_m1", pretrained=True, weights_file="w.safetensors", pretrained_tag=REPVIT
    )
    config, _ = policy_config(_profile(pretrained=True), cell, local.to_dict(), lock, False)
    assert config.frozen_weights["encoder"] == {"source": "stored"}  # a local weights file: no public reference
    unlocked = {**lock, "inputs": {k: v for k, v in lock["inputs"].items() if k != released["weights"]}}
    hub = GraftSpec(protocol="P1", encoder="repvit_m1", pretrained=True, pretrained_tag=REPVIT)
    config, _ = policy_config(_profile(pretrained=True), cell, hub.to_dict(), unlocked, False)
    assert config.frozen_weights["encoder"] == {"source": "stored"}  # weights the lock does not pin
    native = GraftSpec(protocol="native")
    config, _ = policy_config(_profile(), cell.model_copy(update={"protocol": "native"}), native.to_dict(), lock, False)
    assert "encoder" not in config.frozen_weights and config.frozen_weights["backbone"]["source"] == "hub"
    with pytest.raises(ConfigError, match=r"backbones.smolvla.variant: graftbench-test/smolvla_tiny: a released"):
        policy_config(_profile(), cell, hub.to_dict(), None, False)


def test_an_encoder_from_a_local_weights_file_travels_in_the_cell(tmp_path, caplog):
    """No public reference exists for a local weights file: the exporting machine stores the
    encoder's tensors, and a load elsewhere (the file gone) gets exactly them."""
    import hashlib

    import timm
    from safetensors.torch import load_file

    from graftbench.backbones.base import GraftSpec
    from graftbench.release import policy_config
    from lerobot_policy_graftbench import GraftbenchPolicy, exported_processors

    src = timm.create_model("repvit_m1", pretrained=False, num_classes=0)
    torch.nn.init.constant_(next(src.parameters()), 0.125)
    path = tmp_path / "repvit_m1.pth"
    torch.save(src.state_dict(), path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    cell = Cell(**{"backbone": "smolvla", "suite": "spatial", "encoder": "repvit_m1", "seed": 42, "protocol": "P1"})
    graft = GraftSpec(
        protocol="P1",
        encoder="repvit_m1",
        pretrained=True,
        weights_file=str(path),
        weights_sha256=digest,
        seed=42,
        pretrained_tag=REPVIT,
    )
    profile = _profile("tiny", pretrained=True, weights_file=str(path), weights_sha256=digest)
    config, tokenizer = policy_config(profile, cell, graft.to_dict(), None, False)
    assert config.frozen_weights == {"encoder": {"source": "stored"}, "backbone": {"source": "stored"}}
    policy = GraftbenchPolicy(config, norm_stats=NORM_STATS, export=True)
    folder = tmp_path / "cell"
    policy.save_pretrained(folder)
    for pipeline in exported_processors(policy, tokenizer):
        pipeline.save_pretrained(folder)
    path.unlink()
    assert len(load_file(folder / "model.safetensors")) == len(policy.state_dict())  # everything is stored
    theirs, _, _, logged = _load(folder, caplog)
    assert logged == []
    encoder = theirs.model.model.vlm_with_expert.grafted_vision.encoder.model.state_dict()
    assert all(torch.equal(encoder[k], v) for k, v in src.state_dict().items())


@pytest.mark.parametrize(
    "backbone,protocol",
    [("smolvla", p) for p in ("P1", "P2", "native", "native_through_interface", "zero_image", "attnpool", "perceiver")]
    + [("pi05", "P2"), ("pi05", "native_through_interface")],
)
def test_every_protocol_round_trips_through_lerobots_save_and_load(backbone, protocol, tmp_path, caplog):
    """Whatever a protocol trains (a head, LoRA inside the encoder, the native connector) is
    stored and comes back: the tensors are moved off their seeded values before saving, and the
    reloaded policy (rebuilt from the seeds, then filled from the file) acts the same."""
    from graftbench.backbones.base import GraftSpec
    from graftbench.graft.protocols import protocol as get_protocol
    from graftbench.release import policy_config
    from lerobot_policy_graftbench import GraftbenchPolicy, exported_processors

    encoder = "repvit_m1" if get_protocol(protocol).vision == "encoder" else "native"
    cell = Cell(**{"backbone": backbone, "suite": "spatial", "encoder": encoder, "seed": 42, "protocol": protocol})
    graft = GraftSpec(
        protocol=protocol,
        encoder=encoder,
        grid=8,
        seed=42,
        input_size=112,
        pretrained_tag=pinned_tag(encoder) if encoder != "native" else None,
    )
    config, tokenizer = policy_config(_profile("tiny"), cell, graft.to_dict(), None, True)
    policy = GraftbenchPolicy(config, norm_stats=NORM_STATS, export=True)
    trained = {k for k, p in policy.named_parameters() if p.requires_grad}
    assert trained and trained <= policy.stored_keys
    with torch.no_grad():
        for name, p in policy.named_parameters():
            if name in trained:
                p.add_(0.01)
    policy.save_pretrained(tmp_path)
    for pipeline in exported_processors(policy, tokenizer):
        pipeline.save_pretrained(tmp_path)
    theirs, pre, post, logged = _load(tmp_path, caplog)
    assert logged == [] and theirs.referenced_keys == policy.referenced_keys
    frame = {cam: torch.rand(3, 128, 128, generator=torch.Generator().manual_seed(i)) for i, cam in enumerate(CAMERAS)}
    frame.update({"observation.state": torch.zeros(8), "task": "pick up the block"})
    actions = []
    for p in (policy, theirs):
        p.reset()
        torch.manual_seed(0)
        actions.append(post(p.select_action(pre(dict(frame)))))
    assert torch.equal(*actions)
