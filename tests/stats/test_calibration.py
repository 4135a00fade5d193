"""The planted-order check (graftbench.stats.calibration) on hand-made results rows."""

from __future__ import annotations

import numpy as np
import pytest

from graftbench.stats import calibration, latex

PLANTED = {
    "spatial": [["calib_full"], ["calib_lowpass"], ["calib_colour", "calib_blind"]],
    "object": [["calib_full", "calib_lowpass", "calib_colour"], ["calib_blind"]],
}
CONFIG = {"planted": PLANTED, "close_fraction": 0.25}
BOOT = {"resamples": 400, "seed": 0}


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
