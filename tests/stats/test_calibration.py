"""The planted-order check (graftbench.stats.calibration) on hand-made results rows."""

from __future__ import annotations

import numpy as np
import pytest

from graftbench.profile_schema import Bootstrap, Calibration
from graftbench.stats import calibration, latex

PLANTED = {
    "spatial": [["calib_full"], ["calib_lowpass"], ["calib_colour", "calib_blind"]],
    "object": [["calib_full", "calib_lowpass", "calib_colour"], ["calib_blind"]],
}
CONFIG = Calibration(planted=PLANTED, close_fraction=0.25)
BOOT = Bootstrap(resamples=400, seed=0)


def _rows(levels: dict, seeds=(42, 43), noise=0.002, episodes=12, jitter=None) -> list[dict]:
    """One P1 row per (backbone, suite, encoder, seed); `levels[(suite, encoder)]` is its true MSE,
    spread over episodes with a shared episode effect (as a validation set has)."""
    rng = np.random.default_rng(0)
    effect = rng.uniform(0.8, 1.2, episodes)
    rows = []
    for backbone in ("smolvla", "pi05"):
        for (suite, encoder), level in levels.items():
            for seed in seeds:
                shift = (jitter or {}).get((backbone, suite, encoder, seed), 0.0)
                per = level + shift + rng.normal(0, noise, episodes)
                sse = per * effect * 100
                rows.append(
                    {
                        "backbone": backbone,
                        "suite": suite,
                        "encoder": encoder,
                        "seed": seed,
                        "protocol": "P1",
                        "val_mse": float(sse.sum() / (100 * episodes)),
                        "per_episode": {str(e): {"sse": float(sse[e]), "n": 100.0} for e in range(episodes)},
                    }
                )
    return rows


LEVELS = {
    ("spatial", "calib_full"): 0.10,
    ("spatial", "calib_lowpass"): 0.15,
    ("spatial", "calib_colour"): 0.20,
    ("spatial", "calib_blind"): 0.201,
    ("object", "calib_full"): 0.030,
    ("object", "calib_lowpass"): 0.031,
    ("object", "calib_colour"): 0.032,
    ("object", "calib_blind"): 0.100,
}


def test_planted_pairs_and_ranks():
    assert calibration.pairs(PLANTED["spatial"]) == [
        ("calib_colour", "calib_blind", "close"),
        ("calib_full", "calib_lowpass", "apart"),
        ("calib_lowpass", "calib_colour", "apart"),
        ("calib_lowpass", "calib_blind", "apart"),
    ]
    assert calibration.planted_ranks(PLANTED["object"]) == {
        "calib_full": 2.0,
        "calib_lowpass": 2.0,
        "calib_colour": 2.0,
        "calib_blind": 4.0,
    }


def test_a_planted_order_is_recovered_everywhere():
    cal = calibration.check(_rows(LEVELS), CONFIG, BOOT)
    assert (cal["checked"], cal["recovered"]) == (4, 4)
    spatial = cal["cells"]["smolvla/spatial"]
    assert spatial["recovered_order"][:2] == ["calib_full", "calib_lowpass"]
    assert spatial["spearman"]["value"] > 0.9 and spatial["spearman"]["orderings"] == 24
    # 2 of the 24 orderings reach the observed rho (blind and colour swapped): p = 2/24
    assert spatial["spearman"]["p_one_sided"] == pytest.approx(2 / 24) == spatial["p_floor"]
    assert cal["cells"]["smolvla/object"]["p_floor"] == pytest.approx(6 / 24)  # a tier of three
    assert all(p["holds"] for p in spatial["pairs"])
    assert cal["transfer"]["spatial"]["transfers"] and cal["transfer"]["spatial"]["planted_rho"] == 1.0
    assert cal["transfer"]["object"]["planted_rho"] is None  # a tied first tier
    text = latex.calibration_section(cal)
    assert "recovered on 4 of 4" in text and "fails" not in text


def test_an_unseparated_pair_is_named_with_why():
    levels = dict(LEVELS)
    levels[("spatial", "calib_lowpass")] = 0.1005  # within noise of full
    # seed 43 of pi0.5 reverses the pair
    jitter = {("pi05", "spatial", "calib_full", 43): 0.01}
    cal = calibration.check(_rows(levels, jitter=jitter), CONFIG, BOOT)
    cell = cal["cells"]["pi05/spatial"]
    assert not cell["recovered"]
    pair = next(p for p in cell["pairs"] if (p["a"], p["b"]) == ("calib_full", "calib_lowpass"))
    assert not pair["holds"] and pair["a_lower_seeds"] < pair["seeds"]
    assert any("calib_full < calib_lowpass not recovered" in w for w in cell["why"])
    assert cal["cells"]["smolvla/object"]["recovered"]
    text = latex.calibration_section(cal)
    assert r"\textbf{not recovered}" in text and "fails" in text


def test_a_tier_that_is_not_close_fails():
    levels = dict(LEVELS)
    levels[("object", "calib_colour")] = 0.07  # colour alone falls far behind full and lowpass
    cal = calibration.check(_rows(levels), CONFIG, BOOT)
    cell = cal["cells"]["smolvla/object"]
    assert not cell["recovered"]
    assert any("not close" in w for w in cell["why"])


def test_a_missing_encoder_is_not_recovered():
    rows = [r for r in _rows(LEVELS) if r["encoder"] != "calib_blind"]
    cal = calibration.check(rows, CONFIG, BOOT)
    assert not cal["cells"]["smolvla/spatial"]["recovered"]
    assert "not run: calib_blind" in cal["cells"]["smolvla/spatial"]["why"][0]


LADDER = {
    "spatial": [["calib_pos0"], ["calib_pos1"], ["calib_pos2"], ["calib_blind"]],
    "object": [["calib_cls0"], ["calib_cls1"], ["calib_cls2"], ["calib_blind"]],
}
LADDER_LEVELS = {
    ("spatial", "calib_pos0"): 0.10,
    ("spatial", "calib_pos1"): 0.13,
    ("spatial", "calib_pos2"): 0.16,
    ("spatial", "calib_blind"): 0.20,
    ("object", "calib_cls0"): 0.03,
    ("object", "calib_cls1"): 0.05,
    ("object", "calib_cls2"): 0.07,
    ("object", "calib_blind"): 0.10,
}


def test_a_strict_ladder_is_recovered_at_every_seed_and_verify_says_so_in_numbers():
    config = Calibration(planted=LADDER, close_fraction=0.25)
    rows = _rows(LADDER_LEVELS, seeds=(42, 43, 44))
    cal = calibration.check(rows, config, BOOT)
    assert (cal["checked"], cal["recovered"]) == (4, 4)
    cell = cal["cells"]["pi05/object"]
    assert cell["p_floor"] == pytest.approx(1 / 24) == cell["spearman"]["p_one_sided"] == cell["kendall"]["p_one_sided"]
    assert sorted(cell["per_seed"]) == ["42", "43", "44"]
    assert all(
        s["agrees"] and s["spearman"] == 1 and s["kendall_p"] == pytest.approx(1 / 24)
        for s in cell["per_seed"].values()
    )
    assert set(cell["intervals"]) == {"calib_cls0", "calib_cls1", "calib_cls2", "calib_blind"}
    assert all(cal["transfer"][s]["planted_rho"] == 1.0 and cal["transfer"][s]["transfers"] for s in LADDER)
    rows_out = {r["id"]: r for r in calibration.verify_rows(rows, config, BOOT, "results/c/runs.jsonl")}
    row = rows_out["calibration:smolvla/spatial"]
    assert row["status"] == "pass" and row["released"] == "calib_pos0 < calib_pos1 < calib_pos2 < calib_blind"
    assert row["recomputed"] == row["released"] and "3 of 3 seeds in the planted order" in row["note"]
    assert "rho +1.00 (p 0.042)" in row["note"]


def test_a_rung_pair_lost_in_seed_noise_names_its_power():
    """Adjacent rungs 1% apart with 5% seed noise: the pair fails, and why says how much power the
    pair test had at this gap and spread and how many seeds would give it 0.8."""
    levels = dict(LADDER_LEVELS)
    levels[("spatial", "calib_pos1")] = 0.101
    seeds = (42, 43, 44)
    jitter = {
        (b, "spatial", e, s): 0.005 * k
        for b in ("smolvla", "pi05")
        for e, sign in (("calib_pos0", 1), ("calib_pos1", -1))
        for s, k in zip(seeds, (sign, -sign, 0), strict=True)
    }
    cal = calibration.check(_rows(levels, seeds=seeds, jitter=jitter), Calibration(planted=LADDER), BOOT)
    cell = cal["cells"]["smolvla/spatial"]
    pair = next(p for p in cell["pairs"] if (p["a"], p["b"]) == ("calib_pos0", "calib_pos1"))
    assert not pair["holds"] and 0 < pair["power"] < 0.8 and pair["seeds_for_80"] > 3
    why = next(w for w in cell["why"] if w.startswith("calib_pos0 < calib_pos1"))
    assert f"power {pair['power']:.2f} with 3 seeds" in why and f"{pair['seeds_for_80']} would give 0.8" in why
    rows = {
        r["id"]: r
        for r in calibration.verify_rows(
            _rows(levels, seeds=seeds, jitter=jitter), Calibration(planted=LADDER), BOOT, "x"
        )
    }
    assert (
        rows["calibration:smolvla/spatial"]["status"] == "fail" and why in rows["calibration:smolvla/spatial"]["note"]
    )
    assert rows["calibration:smolvla/object"]["status"] == "pass"


def test_a_pair_whose_seeds_agree_but_whose_episodes_do_not_names_the_episodes():
    """Every seed puts the better rung lower, but it is lower on 7 of the 12 validation episodes and
    higher on 5 (the same episodes for every seed): the pair fails on its bootstrap interval, and
    why says the episodes limit it, not a seed-test power that more seeds would raise."""
    rows = _rows(LADDER_LEVELS, seeds=(42, 43, 44), noise=0.0)
    exact = {(r["backbone"], r["seed"]): r for r in rows if r["encoder"] == "calib_pos0"}
    for r in rows:
        if r["encoder"] == "calib_pos1":
            a = exact[(r["backbone"], r["seed"])]["per_episode"]
            for e, entry in r["per_episode"].items():  # 0.004 worse, then +-0.05 by episode
                entry["sse"] = a[e]["sse"] + 100 * (0.004 + (0.05 if int(e) < 7 else -0.05))
            r["val_mse"] = sum(x["sse"] for x in r["per_episode"].values()) / (100 * len(r["per_episode"]))
    cell = calibration.check(rows, Calibration(planted=LADDER), BOOT)["cells"]["smolvla/spatial"]
    pair = next(p for p in cell["pairs"] if (p["a"], p["b"]) == ("calib_pos0", "calib_pos1"))
    assert not pair["holds"] and pair["a_lower_seeds"] == 3 and pair["interval"][1] > 0
    why = next(w for w in cell["why"] if w.startswith("calib_pos0 < calib_pos1"))
    assert "over the 12 validation episodes" in why and "not the seeds, limit this pair" in why
    assert "would give 0.8" not in why
