"""paper/released.yaml: every printed number, every derived claim recomputed."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from graftbench.stats import released
from tests.conftest import ROOT

RELEASED = ROOT / "paper" / "released.yaml"

# What the paper's own numbers do not support (reported by `graftbench verify`, not hidden):
FINDINGS = {
    "rank.spatial.perm_p_one_sided",  # 0.33 is the two-sided p; one-sided is 4/24 = 0.167
    "text.object.fastvit_dinov2_swap",  # no FastViT/DINOv2 swap on object in the table
    "text.gap.pi05.object.siglip_vs_dinov2",  # 1.7% printed, 0.93% from the table
    "text.gap.smolvla.object.siglip_vs_dinov2",  # 7.0% printed, 7.48% vs the better encoder
}


def test_cli_prints_the_full_claims_table_as_json():
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", "verify", "--only", "claims", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    rows = json.loads(proc.stdout)
    doc = yaml.safe_load((ROOT / "paper" / "released.yaml").read_text())
    assert len(rows) == len(doc["claims"]) >= 100
    assert all({"id", "where", "released", "recomputed", "tolerance", "status"} <= set(r) for r in rows)
    assert {r["status"] for r in rows} <= {"pass", "fail"}
    assert {r["id"] for r in rows if r["status"] == "fail"} == FINDINGS
    assert proc.returncode == 1, "any failing claim makes verify exit non-zero"


def test_claims_read_only_transcribed_values():
    doc = released.load(RELEASED)
    used = {a for c in doc["claims"] for a in c["args"]}
    assert used <= set(doc["values"])
    # text numbers nothing is derived from here: compared with a paper-profile run instead
    quoted_only = {"text.hw.pi05.peak_gb", "text.hw.smolvla.peak_gb", "text.windows.train", "text.windows.val"}
    unused_text = {v for v in doc["values"] if v.startswith("text.") and v not in used}
    assert unused_text == quoted_only


def _with(tmp_path, value_id, new):
    doc = yaml.safe_load((ROOT / "paper" / "released.yaml").read_text())
    for group in doc["values"].values():
        if value_id in group:
            group[value_id] = new
    path = tmp_path / "released.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.parametrize(
    "value_id,new",
    [
        ("sanity.pi05.spatial.shuffled_image", "0.03854"),
        ("native.smolvla.object.native_mse", "0.0495"),
        ("main.smolvla.spatial.fastvit_sa12.mean", "0.0999"),
    ],
)
def test_altering_one_released_cell_fails_only_its_dependent_claims(tmp_path, value_id, new):
    base = {r.id: r.status for r in released.verify(RELEASED)}
    path = _with(tmp_path, value_id, new)
    after = {r.id: r.status for r in released.verify(path)}
    changed = {k for k in base if base[k] != after[k]}
    deps = released.dependents(path, value_id)
    assert changed and changed <= deps
    assert all(after[k] == "fail" for k in changed)
    if value_id.startswith(("sanity.", "native.")):
        assert changed == deps - FINDINGS, "every claim computed from this cell fails"


def test_rank_statistics_by_hand():
    assert released.spearman([1, 2, 3, 4], [2, 1, 3, 4]) == pytest.approx(0.8)
    assert released.kendall([1, 2, 3, 4], [2, 1, 3, 4]) == pytest.approx(4 / 6)
    assert released.perm_p_greater([1, 2, 3, 4], [1, 2, 3, 4]) == pytest.approx(1 / 24)
    assert released.perm_p_greater([1, 2, 3, 4], [2, 1, 3, 4]) == pytest.approx(
        4 / 24
    )  # rho >= 0.8: identity + 3 adjacent swaps
    assert released.binom_two_sided(11, 12) == pytest.approx(26 / 4096)
    assert released.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1)


def test_tolerance_follows_the_printed_digits():
    values = {"a": "0.0628", "b": "0.0475"}
    claim = {"id": "x", "where": "w", "released": "+32.1", "fn": "rel_pct", "args": ["a", "b"], "how": ""}
    assert released.evaluate_claim(claim, values).status == "pass"  # 32.2 from the rounded inputs, 32.1 allowed
    claim["released"] = "+33.1"
    assert released.evaluate_claim(claim, values).status == "fail"


def test_claim_expressions_are_arithmetic_not_code():
    import pytest

    from graftbench.stats.released import arithmetic

    assert arithmetic("(2*3 + 2*2) * 2 * 2") == 40 and arithmetic("math.factorial(4)") == 24
    for bad in ("__import__('os').system('true')", "open('x')", "math.__dict__", "[1][0]", "lambda: 1", "2 ** 1000"):
        with pytest.raises(ValueError):
            arithmetic(bad)
