"""Checkpoint files and loading: the streaming safetensors writer (its bytes are save_file's), the
stand-ins' tensor-by-tensor random weights, and the released-checkpoint loader on tiny checkpoints
stored all-F32, all-BF16 and mixed, held in each compute dtype (built on the meta device, cast at
load, nothing left on meta, what a protocol trains in fp32)."""

from __future__ import annotations

import gc
import json
import weakref

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from graftbench import safetensors_stream, standins
from graftbench.backbones import build
from graftbench.recipe import precision
from tests.backbones.test_graft import FEATURES, NORM_STATS, _batch
from tests.conftest import pinned_tag

torch.set_num_threads(1)

REPVIT = pinned_tag("repvit_m1")


def _mixed_tensors() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    out = {}
    for i, dtype in enumerate(
        [torch.float32, torch.bfloat16, torch.float16, torch.float64, torch.int64, torch.int32, torch.int8]
    ):
        out[f"{'ba'[i % 2]}.layer{i}.weight"] = (torch.randn(3, 5, generator=g) * 10).to(dtype)
    out["flags"] = torch.tensor([True, False, True])
    out["bytes"] = torch.arange(7, dtype=torch.uint8)
    out["scalar"] = torch.tensor(2.5)
    out["empty"] = torch.zeros(0, 4)
    return out


# ---- the writer -----------------------------------------------------------------------------
@pytest.mark.parametrize("metadata", [None, {"format": "pt"}])
def test_streamed_file_has_save_files_bytes_and_loads_with_safe_open(tmp_path, metadata):
    tensors = _mixed_tensors()
    save_file(tensors, tmp_path / "reference.safetensors", metadata=metadata)
    size = safetensors_stream.save(tmp_path / "streamed.safetensors", tensors, metadata)
    streamed = (tmp_path / "streamed.safetensors").read_bytes()
    assert streamed == (tmp_path / "reference.safetensors").read_bytes() and size == len(streamed)
    with safe_open(str(tmp_path / "streamed.safetensors"), framework="pt") as f:
        assert set(f.keys()) == set(tensors) and f.metadata() == metadata
        for name, tensor in tensors.items():
            assert f.get_tensor(name).dtype == tensor.dtype and torch.equal(f.get_tensor(name), tensor)
    assert safetensors_stream.dtype_counts(tmp_path / "streamed.safetensors")["F32"] == 15 + 1 + 0


def test_metadata_keys_are_written_sorted(tmp_path):
    """save_file writes several metadata keys in a hash map's order (it changes between processes);
    the streamed header is the same JSON, its keys sorted, so the bytes are reproducible."""
    tensors, metadata = _mixed_tensors(), {"z": "1", "a": "2", "m": "3"}
    save_file(tensors, tmp_path / "reference.safetensors", metadata=metadata)
    safetensors_stream.save(tmp_path / "streamed.safetensors", tensors, metadata)
    streamed = safetensors_stream.read_header(tmp_path / "streamed.safetensors")
    assert streamed == safetensors_stream.read_header(tmp_path / "reference.safetensors")
    assert list(streamed["__metadata__"]) == ["a", "m", "z"]


def test_the_writer_asks_for_one_tensor_at_a_time_and_keeps_none(tmp_path):
    entries = [(f"t{i}", torch.float32, (256, 256)) for i in range(5)]
    asked, alive = [], []

    def tensor_of(name):
        gc.collect()
        assert all(ref() is None for ref in alive), "an earlier tensor is still held"
        asked.append(name)
        tensor = torch.full((256, 256), float(len(asked)))
        alive.append(weakref.ref(tensor))
        return tensor

    safetensors_stream.write(tmp_path / "m.safetensors", entries, tensor_of)
    gc.collect()
    assert asked == [e[0] for e in entries] and all(ref() is None for ref in alive)
    with safe_open(str(tmp_path / "m.safetensors"), framework="pt") as f:
        assert float(f.get_tensor("t3")[0, 0]) == 4.0


def test_a_tensor_unlike_its_entry_is_refused_and_leaves_no_file(tmp_path):
    with pytest.raises(ValueError, match="tensor a is torch.bfloat16 .* header entry torch.float32"):
        safetensors_stream.write(
            tmp_path / "m.safetensors", [("a", torch.float32, (2,))], lambda n: torch.zeros(2).bfloat16()
        )
    assert not (tmp_path / "m.safetensors").exists()


# ---- the stand-ins' weights -----------------------------------------------------------------
def _meta_smolvla():
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy

    from graftbench.backbones.smolvla.configuration import vlm_dir

    config = SmolVLAConfig(
        vlm_model_name=str(vlm_dir("tiny")), load_vlm_weights=False, **standins._released_features(6, 6, 3, 256)
    )
    return standins._empty(SmolVLAPolicy, config)


def test_stand_in_checkpoint_is_streamed_deterministic_and_drawn_in_any_order(tmp_path):
    """The policy on the meta device, each tensor drawn when written: the file is save_file's for
    the same tensors, the same bytes twice, and a tensor's values do not depend on the order."""
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        standins._save_policy(_meta_smolvla(), tmp_path / folder, [], standins.smolvla_dtype)
    written = (tmp_path / "a" / "model.safetensors").read_bytes()
    assert written == (tmp_path / "b" / "model.safetensors").read_bytes()
    assert json.loads((tmp_path / "a" / "config.json").read_text())["type"] == "smolvla"

    policy = _meta_smolvla()
    entries, _ = standins.checkpoint_layout(policy, standins.smolvla_dtype)
    draw = standins._Draw(policy, standins.WEIGHT_SEED)
    backwards = {name: draw(name).to(dtype) for name, dtype, _ in reversed(entries)}
    save_file(backwards, tmp_path / "reference.safetensors")
    assert (tmp_path / "reference.safetensors").read_bytes() == written
    assert all(p.is_meta for p in policy.parameters())  # drawing left the model empty
    counts = safetensors_stream.dtype_counts(tmp_path / "a" / "model.safetensors")
    assert set(counts) == {"BF16", "F32"} and counts["BF16"] > 10 * counts["F32"]
    for name, tensor in backwards.items():
        assert torch.isfinite(tensor.float()).all(), name
        if tensor.dim() >= 2:
            assert tensor.float().std() > 0, name


# ---- the loader -----------------------------------------------------------------------------
def _tiny_checkpoint(tmp_path, name: str, layout: str):
    """A tiny random policy saved as a released checkpoint (config.json, model.safetensors) with
    its tensors stored all F32, all BF16, or mixed (lerobot's own bf16 layout of the policy)."""
    source = build(name, "tiny", {"protocol": "native", "grid": 8}, FEATURES, NORM_STATS).policy
    if layout == "mixed":
        held = build(name, "tiny", {"protocol": "native", "grid": 8}, FEATURES, NORM_STATS, compute_dtype="bf16")
        dtype_of = {k: v.dtype for k, v in held.policy.state_dict().items()}
        dtype_of.update({k: torch.bfloat16 for k in dtype_of if "connector" in k})  # trained in fp32 when held
    else:
        dtype_of = {k: {"F32": torch.float32, "BF16": torch.bfloat16}[layout] for k in source.state_dict()}
    folder = tmp_path / f"{name}-{layout}"
    folder.mkdir()
    source.config._save_pretrained(folder)
    stored = {k: v.to(dtype_of[k]) for k, v in source.state_dict().items()}
    safetensors_stream.save(folder / "model.safetensors", stored)
    return folder, stored


LAYOUTS = [(b, layout) for b in ("smolvla", "pi05") for layout in ("F32", "BF16", "mixed")]


@pytest.mark.parametrize("name,layout", LAYOUTS, ids=[f"{b}-{x}" for b, x in LAYOUTS])
def test_released_checkpoint_loads_in_each_compute_dtype_whatever_it_stores(tmp_path, name, layout):
    folder, stored = _tiny_checkpoint(tmp_path, name, layout)
    assert len({t.dtype for t in stored.values()}) == (2 if layout == "mixed" else 1)
    for compute in ("fp32", "bf16"):
        for protocol in ("native", "P1"):
            graft = {
                "protocol": protocol,
                "encoder": "repvit_m1",
                "pretrained_tag": REPVIT,
                "grid": 8,
                "input_size": 112,
            }
            built = build(name, str(folder), graft, FEATURES, NORM_STATS, compute_dtype=compute)
            local = build(name, "tiny", graft, FEATURES, NORM_STATS, compute_dtype=compute).policy
            policy = built.policy
            assert built.compute_dtype == compute and built.load["file"] == safetensors_stream.dtype_counts(
                folder / "model.safetensors"
            )
            assert not [n for n, t in policy.state_dict(keep_vars=True).items() if t.is_meta]
            # the layout a meta-device build gets is the one a normal build of the same dtype gets
            assert {n: p.dtype for n, p in policy.named_parameters()} == {
                n: p.dtype for n, p in local.named_parameters()
            }
            held = {p.dtype for n, p in policy.named_parameters() if ".grafted_vision." not in n}
            assert held == ({torch.float32} if compute == "fp32" else {torch.float32, torch.bfloat16})
            trained = [p for p in policy.parameters() if p.requires_grad]
            assert trained and all(p.dtype == torch.float32 for p in trained)
            for key, value in policy.state_dict().items():  # each base tensor is the file's, cast once
                if key in stored:
                    assert torch.equal(value, stored[key].to(value.dtype)), key


def test_a_bf16_held_policy_trains_under_bf16_autocast(tmp_path):
    """bf16 weights beside fp32 trainable tensors, as on CUDA (here CPU autocast): a step changes
    only what the protocol trains, with finite gradients."""
    folder, _ = _tiny_checkpoint(tmp_path, "smolvla", "F32")
    for protocol in ("native", "P1"):
        built = build("smolvla", str(folder), {"protocol": protocol, "encoder": "repvit_m1", "pretrained_tag": REPVIT, "grid": 8, "input_size": 112},
                      FEATURES, NORM_STATS, compute_dtype="bf16")  # fmt: skip
        policy, batch = built.policy, built.preprocessor(_batch())
        before = {k: v.clone() for k, v in policy.state_dict().items()}
        opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
        policy.train()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss, _ = policy.forward(batch)
        loss.backward()
        assert torch.isfinite(loss) and all(
            torch.isfinite(p.grad).all() for p in policy.parameters() if p.requires_grad
        )
        opt.step()
        trainable = {n for n, p in policy.named_parameters() if p.requires_grad}
        changed = {k for k, v in policy.state_dict().items() if not torch.equal(v, before[k])}
        assert changed and changed <= trainable


@pytest.mark.parametrize("stores", ["head", "embedding", "both"])
def test_pi05_tied_embedding_loads_under_either_name(tmp_path, stores):
    """Gemma ties its input embedding and output head; the release stores the matrix as lm_head only
    (its parameter count says so; lerobot fills the embedding from it). Every layout loads strictly."""
    from graftbench.backbones.pi05.modeling import EMBEDDING, HEAD

    folder, stored = _tiny_checkpoint(tmp_path, "pi05", "F32")
    drop = {"head": EMBEDDING, "embedding": HEAD, "both": None}[stores]
    kept = {k: v for k, v in stored.items() if k != drop}
    safetensors_stream.save(folder / "model.safetensors", kept)
    policy = build("pi05", str(folder), {"protocol": "native", "grid": 8}, FEATURES, NORM_STATS).policy
    sd = policy.state_dict()
    source = kept.get(HEAD, kept.get(EMBEDDING)) if stores != "both" else None
    if source is not None:
        assert torch.equal(sd[EMBEDDING], source) and torch.equal(sd[HEAD], source)
    else:
        assert torch.equal(sd[EMBEDDING], stored[EMBEDDING]) and torch.equal(sd[HEAD], stored[HEAD])


def test_a_checkpoint_missing_a_weight_is_refused(tmp_path):
    folder, stored = _tiny_checkpoint(tmp_path, "smolvla", "F32")
    gone = next(k for k in stored if ".lm_expert." in k)
    safetensors_stream.save(folder / "model.safetensors", {k: v for k, v in stored.items() if k != gone})
    with pytest.raises(RuntimeError, match="does not fit: missing"):
        build(
            "smolvla",
            str(folder),
            {"protocol": "P1", "encoder": "repvit_m1", "pretrained_tag": REPVIT, "grid": 8},
            FEATURES,
            NORM_STATS,
        )


# ---- which compute dtype ----------------------------------------------------------------------
def test_compute_dtype_rule():
    from graftbench.profile_schema import Precision

    both = Precision(cuda="bf16", cpu="fp32")
    assert precision.compute_dtype("bf16", both, "cuda") == "bf16"
    assert precision.compute_dtype("bf16", both, "cpu") == "fp32"  # CPU: what train.precision says
    assert precision.compute_dtype("fp32", both, "cuda") == "fp32"
    assert precision.compute_dtype("bf16", Precision(cuda="bf16", cpu="bf16"), "cpu") == "bf16"
    assert precision.compute_dtype("fp32", Precision(cuda="fp32", cpu="fp16"), "cpu") == "fp32"
    with pytest.raises(ValueError, match="bf16 weights need bf16 autocast on CUDA"):
        precision.compute_dtype("bf16", Precision(cuda="fp32", cpu="fp32"), "cpu")
    with pytest.raises(ValueError, match="not one of"):
        precision.compute_dtype("fp16", both, "cuda")


@pytest.mark.parametrize("name", ["smolvla", "pi05"])
def test_settings_a_released_config_sets_are_fixed_and_recorded(tmp_path, name):
    """A released config.json that turns on torch.compile (and, for pi0.5, gradient checkpointing)
    does not reach the cell: the recipe sets both off (backbones.loading.RECIPE_SETTINGS) and the
    built cell records what it ran with (base.json and the results rows carry it)."""
    import json

    folder, _ = _tiny_checkpoint(tmp_path, name, "F32")
    config = json.loads((folder / "config.json").read_text())
    config["compile_model"] = True
    if "gradient_checkpointing" in config:
        config["gradient_checkpointing"] = True
    (folder / "config.json").write_text(json.dumps(config))
    built = build(
        name,
        str(folder),
        {"protocol": "P1", "encoder": "repvit_m1", "pretrained_tag": REPVIT, "grid": 8},
        FEATURES,
        NORM_STATS,
    )
    assert built.policy.config.compile_model is False and built.settings["compile_model"] is False
    assert not hasattr(built.policy.model.forward, "_torchdynamo_orig_callable")  # not wrapped by torch.compile
    if name == "pi05":
        assert built.settings["gradient_checkpointing"] is False
        assert built.policy.model.gradient_checkpointing_enabled is False
    assert built.settings["attn_implementation"]
