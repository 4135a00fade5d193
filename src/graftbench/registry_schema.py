"""Typed entries of the study's registries (registry/*.yaml), checked when a workspace loads.

pipeline.yaml names a schema per registry (`registries: {encoders: {file, schema}}`); the engine
validates every entry against it and reports a bad one in one line (file, entry.field, fix). An
entry is data in sections, and a stage's `uses:` names the sections it reads, so a node's cache
key holds exactly those (docs/design.md, "Registries"):

  encoders   model    what defines the encoder's output: the timm architecture, where its grid is
                      tapped, its create kwargs, where LoRA goes; or, for a planted-information rung (graft.rungs), its extractor and noise
             facts    what the confound table prints (ImageNet accuracy and its protocol, pretraining)
             display  the name tables print and the colour figures draw
  backbones  code     the module that builds the policy (its closure joins the key of every node
                      that uses the entry); display
  protocols  model    which vision path, pool, image control, and whether LoRA trains

Kept free of heavy imports (pydantic only): every command loads it, the no-op run included.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_serializer, model_validator

# The encoder entry of the backbone's own tower (protocols native / native_through_interface): a
# registry entry built by the backbone, whose weights come with (and are locked as) the backbone.
NATIVE = "native"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Display(_Strict):
    name: str
    colour: str | None = None  # a matplotlib colour; null: the cycle's next


# ---- encoders ----------------------------------------------------------------------------------
LoraTargets = Literal["none", "vit_attention", "pointwise"]  # graftbench.graft.encoders.LORA_TARGETS
Tap = Literal["tokens", "last_stage", "features", "native"]


Extractor = Literal["centroid", "colour_class", "blind"]  # graftbench.graft.rungs
_TIMM_FIELDS = ("timm", "tap", "create_kwargs", "lora")
_RUNG_FIELDS = ("extractor", "noise")


class EncoderModel(_Strict):
    """What the encoder computes: a timm model, or a fixed planted-information rung.

    timm: `timm` is the architecture; the weights are a profile's `encoders.<name>.pretrained_tag`
    (timm's full `<architecture>.<tag>`, a frozen constant for the study's candidates), never
    timm's default tag. The backbone's own tower (`native`) has `tap: native` and no architecture.

    rung (`extractor` set): a non-learned encoder that reads the quantity a synthetic suite's action
    depends on and degrades it by `noise` (graftbench.graft.rungs): `centroid` (the red target's
    position; `noise` is the standard deviation of positional noise in normalised image coordinates,
    the image spanning [-1, 1]), `colour_class` (the square's colour; `noise` is the label-flip rate)
    or `blind` (a constant grid; no noise). A rung names none of the timm fields.

    Each kind's data holds only its own fields (the dump drops the other kind's): a timm entry's
    data has no rung fields, a rung's no timm fields."""

    timm: str = ""  # timm architecture name; "" for the backbone's own tower (built by the backbone)
    tap: Tap | None = None  # required unless `extractor` is set
    create_kwargs: dict[str, Any] = Field(default_factory=dict)
    lora: LoraTargets = "none"
    extractor: Extractor | None = None  # a planted-information rung instead of a timm model
    noise: float = Field(default=0.0, ge=0)

    @model_validator(mode="after")
    def _one_kind(self) -> EncoderModel:
        if self.extractor is None:
            if self.tap is None:
                raise ValueError(
                    "give `tap` (tokens, last_stage, features, native) for a timm or native entry, "
                    "or `extractor` (centroid, colour_class, blind) for a planted-information rung"
                )
            if self.noise:
                raise ValueError("`noise` is a planted-information rung's (give `extractor` too)")
            return self
        timm_fields = [f for f in _TIMM_FIELDS if f in self.model_fields_set]
        if timm_fields:
            raise ValueError(
                f"a planted-information rung (`extractor`) takes only extractor and noise, not {timm_fields}"
            )
        if self.extractor == "blind" and self.noise:
            raise ValueError("the blind rung reads nothing: its noise must be 0")
        if self.extractor == "colour_class" and self.noise >= 0.75:
            raise ValueError(f"a label-flip rate of {self.noise} is at or past chance (0.75 for 4 classes): use < 0.75")
        return self

    @model_serializer(mode="wrap")
    def _own_fields(self, handler) -> dict[str, Any]:
        data = handler(self)
        drop = _RUNG_FIELDS if self.extractor is None else _TIMM_FIELDS
        return {k: v for k, v in data.items() if k not in drop}

    @property
    def is_rung(self) -> bool:
        return self.extractor is not None


class EncoderFacts(_Strict):
    imagenet_top1: float | None = None
    imagenet_protocol: str = ""
    pretrain: str = ""


class EncoderEntry(_Strict):
    model: EncoderModel
    facts: EncoderFacts = Field(default_factory=EncoderFacts)
    display: Display
    # why the entry is outside freeze.yaml's pool ("": a study candidate); its cells run exploratory
    exploratory: str = ""
    # the module that builds a planted-information rung (graftbench.graft.rungs), as a backbone's
    # `code`: its import closure joins the keys of the cells that use this entry, and only theirs
    # (graft.encoders imports it by this name, so it is not in every encoder node's closure); none
    # for a timm or native entry, which timm or the backbone builds
    code: str | None = None

    @model_validator(mode="after")
    def _code_builds_rungs(self) -> EncoderEntry:
        if self.model.is_rung and not self.code:
            raise ValueError("a planted-information rung names the module that builds it: code: graftbench.graft.rungs")
        if self.code and not self.model.is_rung:
            raise ValueError("only a planted-information rung has `code` (timm or the backbone builds this entry)")
        return self


# ---- backbones ---------------------------------------------------------------------------------
class BackboneEntry(_Strict):
    code: str  # the module with build(), ADAPTER and LOCAL_VARIANTS (graftbench.backbones.<name>)
    display: Display


# ---- protocols ---------------------------------------------------------------------------------
class ProtocolModel(_Strict):
    # "native": own tower + connector; "native_tower": own tower, the fixed interface; "encoder": a candidate
    vision: Literal["native", "native_tower", "encoder"]
    pool: Literal["avg", "attn", "perceiver"] = "avg"
    image_control: Literal["none", "zero", "shuffle"] = "none"
    lora: bool = False


class ProtocolEntry(_Strict):
    model: ProtocolModel
