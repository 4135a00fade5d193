"""verify --profile: a results log against the released cells, top-1s and stamps."""

from __future__ import annotations

from graftbench.stats import compare
from tests.conftest import ROOT

RELEASED = ROOT / "paper" / "released.yaml"


def _rows(values, bump=None):
    """Seed values whose mean is the released mean (+0.02 for the cells in `bump`)."""
    offsets = {2: (-1, 1), 3: (-1, 0, 1)}
    rows = []
    for (b, s, e), c in compare.released_cells(values).items():
        mean = c["mean"] + (0.02 if bump and (b, s, e) in bump else 0.0)
        for seed, k in zip((42, 43, 44), offsets[int(c["n"])], strict=False):
            rows.append(
                {
                    "backbone": b,
                    "suite": s,
                    "encoder": e,
                    "protocol": "P1",
                    "seed": seed,
                    "val_mse": mean + k * c["std"] / 2,
                }
            )
    return rows


def test_released_numbers_reproduce_themselves():
    values = compare.released_values(RELEASED)
    out = compare.compare(_rows(values), values, "paper")
    assert all(r["status"] == "pass" for r in out), [r for r in out if r["status"] != "pass"]
    assert sum(r["id"].startswith("top1:") for r in out) == 4


def test_a_shifted_cell_leaves_the_band_and_a_new_top1_is_named():
    values = compare.released_values(RELEASED)
    out = {
        r["id"]: r for r in compare.compare(_rows(values, bump={("pi05", "spatial", "dinov2_small")}), values, "paper")
    }
    assert out["result:pi05.spatial.dinov2_small"]["status"] == "fail"  # +0.02 >> 2 x 0.0016
    assert out["top1:pi05.spatial"]["recomputed"] == "siglip_base"
    assert out["top1:pi05.spatial"]["status"] == "fail" and "not reproduced" in out["top1:pi05.spatial"]["note"]
    assert out["top1:smolvla.spatial"]["status"] == "pass"


def test_stamp_checks_count_rows_from_other_freezes():
    rows = [
        {"freeze_digest": "a", "commit": "c1", "describe": "v1"},
        {"freeze_digest": "b", "commit": "c1", "describe": "v1"},
    ]
    s = compare.stamp_checks(rows, "a")
    assert (s["rows"], s["freeze_ok"], s["commits"]) == (2, 1, 1)
    assert [r["status"] for r in compare.stamp_rows(rows, "a", "paper")] == ["fail", "pass"]


def test_the_caller_says_where_the_rows_are_and_why_they_may_not_match():
    values = compare.released_values(RELEASED)
    out = compare.compare(_rows(values), values, "mine", source="results/mine/runs.jsonl", caveat="random weights")
    assert all(
        r["note"].startswith("random weights, not expected to match") for r in out if r["id"].startswith("result:")
    )
    assert all(r["where"].startswith("results/mine/runs.jsonl") for r in out if r["id"].startswith("result:"))
    assert all(
        r["note"] == ""
        for r in compare.compare(_rows(values), values, "mine", caveat="")
        if r["id"].startswith("result:")
    )


def test_random_weights_from_the_profile_values():
    from types import SimpleNamespace as values  # what random_weights reads of the schema's models

    pretrained = {"native": values(pretrained=True), "siglip_base": values(pretrained=True)}
    released = {"smolvla": values(variant="lerobot/smolvla_base"), "pi05": values(variant="lerobot/pi05_base")}
    assert not compare.random_weights(pretrained, released)
    assert compare.random_weights({**pretrained, "repvit_m1": values(pretrained=False)}, released)
    assert compare.random_weights(pretrained, {**released, "pi05": values(variant="tiny")})
