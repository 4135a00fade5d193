"""Stats from results rows, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graftbench.stats import bootstrap, latex, ranks, tables


def _row(b, s, e, seed, mse, p="P1"):
    return {"backbone": b, "suite": s, "encoder": e, "protocol": p, "seed": seed, "val_mse": mse}


ROWS = [
    _row("smolvla", "spatial", "siglip_base", 42, 0.10),
    _row("smolvla", "spatial", "siglip_base", 43, 0.12),
    _row("smolvla", "spatial", "dinov2_small", 42, 0.11),
    _row("smolvla", "spatial", "dinov2_small", 43, 0.14),
    _row("pi05", "spatial", "siglip_base", 42, 0.05),
    _row("pi05", "spatial", "siglip_base", 43, 0.03),
    _row("pi05", "spatial", "dinov2_small", 42, 0.04),
    _row("pi05", "spatial", "dinov2_small", 43, 0.035),
]


def test_cell_summary_by_hand():
    s = tables.cell_summary(ROWS)
    c = s[("smolvla", "spatial", "dinov2_small", "P1")]
    assert c["mean"] == pytest.approx(0.125) and c["n"] == 2
    assert c["std"] == pytest.approx(math.sqrt(((0.11 - 0.125) ** 2 + (0.14 - 0.125) ** 2) / 1))  # ddof 1
    assert c["delta_vs_best"] == pytest.approx(0.125 - 0.11)
    assert s[("smolvla", "spatial", "siglip_base", "P1")]["delta_vs_best"] == 0


def test_directional_counts():
    d = tables.directional(ROWS, "siglip_base", "dinov2_small")
    assert d[("smolvla", "spatial")] == {"seeds": [42, 43], "siglip_base_lower": 2, "dinov2_small_lower": 0}
    assert d[("pi05", "spatial")] == {"seeds": [42, 43], "siglip_base_lower": 1, "dinov2_small_lower": 1}


def test_exact_permutation_counts():
    p = ranks.permutation_p([1, 2, 3, 4], [2, 1, 3, 4])
    assert p["orderings"] == 24 and p["rho"] == pytest.approx(0.8)
    assert p["p_one_sided_greater"] == pytest.approx(4 / 24)  # identity + 3 adjacent swaps
    assert p["p_two_sided"] == pytest.approx(8 / 24)
    q = ranks.permutation_p([1, 2, 3], [1, 2, 3])
    assert q["p_one_sided_greater"] == pytest.approx(1 / 6) and q["p_two_sided"] == pytest.approx(2 / 6)


def test_rank_correlation_on_the_papers_spatial_means():
    means = {
        ("smolvla", "spatial", "siglip_base", "P1"): 0.0706,
        ("smolvla", "spatial", "dinov2_small", "P1"): 0.0734,
        ("smolvla", "spatial", "fastvit_sa12", "P1"): 0.0929,
        ("smolvla", "spatial", "repvit_m1", "P1"): 0.1557,
        ("pi05", "spatial", "siglip_base", "P1"): 0.0267,
        ("pi05", "spatial", "dinov2_small", "P1"): 0.0256,
        ("pi05", "spatial", "fastvit_sa12", "P1"): 0.0283,
        ("pi05", "spatial", "repvit_m1", "P1"): 0.0459,
    }
    r = tables.rank_correlation({k: {"mean": v} for k, v in means.items()}, "spatial")
    assert r["rho"] == pytest.approx(0.8) and r["kendall_tau"] == pytest.approx(4 / 6)
    assert r["p_one_sided_greater"] == pytest.approx(1 / 6) and r["p_two_sided"] == pytest.approx(1 / 3)


def test_top1_transfer_event():
    s = tables.cell_summary(ROWS)
    t = tables.top1_transfer(ROWS, s, "spatial")
    assert t["top1_small"] == "siglip_base" and t["top1_large"] == "dinov2_small"
    assert t["seed_top1_large"] == {42: "dinov2_small", 43: "siglip_base"} and not t["large_top1_seed_stable"]
    assert t["non_reliable_transfer"] is True


def test_effect_sizes_are_descriptive():
    s = tables.cell_summary(ROWS)
    e = tables.effect_sizes(
        s, ("smolvla", "spatial", "siglip_base", "P1"), ("smolvla", "spatial", "dinov2_small", "P1")
    )
    sd = math.sqrt((0.02**2 / 2 + 0.03**2 / 2) / 2)  # pooled: each std^2 = diff^2 / 2 with two seeds
    assert e["cohen_d"] == pytest.approx((0.11 - 0.125) / sd)
    assert e["paired_t"] == pytest.approx(
        -0.015 / (math.sqrt((-0.01 + 0.015) ** 2 + (-0.02 + 0.015) ** 2) / math.sqrt(2))
    )
    assert "descriptive" in e["label"]


def _runs(rng, runs=5, episodes=30):
    return [
        {
            "per_episode": {
                str(e): {"sse": float(rng.uniform(1, 3)), "n": float(rng.integers(300, 400))} for e in range(episodes)
            }
        }
        for _ in range(runs)
    ]


def test_paired_bootstrap_jax_equals_numpy():
    rng = np.random.default_rng(0)
    eps, sse, n = bootstrap.episode_arrays(_runs(rng))
    idx = bootstrap.indices_jax(7, 2000, len(eps))
    assert idx.min() >= 0 and idx.max() < len(eps) and idx.shape == (2000, len(eps))
    np.testing.assert_allclose(
        bootstrap.resampled_mse_jax(sse, n, idx), bootstrap.resampled_mse_numpy(sse, n, idx), rtol=2e-6
    )  # float32 in jax, float64 in numpy
    # the identity resample gives each run's own MSE
    ident = np.arange(len(eps))[None]
    np.testing.assert_allclose(bootstrap.resampled_mse_numpy(sse, n, ident)[:, 0], sse.sum(1) / n.sum(1))
    # fixed key: the same indices every time
    assert np.array_equal(idx, bootstrap.indices_jax(7, 2000, len(eps)))


def test_paired_differences_are_tighter_than_unpaired():
    """Sharing the resample across runs cancels the episode effect common to both runs."""
    rng = np.random.default_rng(1)
    base = rng.uniform(1, 5, 40)
    rows = [{"per_episode": {str(e): {"sse": float(base[e] * f), "n": 100.0} for e in range(40)}} for f in (1.0, 1.02)]
    _, sse, n = bootstrap.episode_arrays(rows)
    paired = bootstrap.resampled_mse_numpy(sse, n, bootstrap.indices_numpy(0, 4000, 40))
    unpaired = np.stack(
        [
            bootstrap.resampled_mse_numpy(sse[i : i + 1], n[i : i + 1], bootstrap.indices_numpy(i + 1, 4000, 40))[0]
            for i in range(2)
        ]
    )
    assert np.std(paired[1] - paired[0]) < 0.2 * np.std(unpaired[1] - unpaired[0])


def test_unpaired_validation_sets_are_refused():
    a = {"per_episode": {"1": {"sse": 1.0, "n": 1.0}}}
    b = {"per_episode": {"2": {"sse": 1.0, "n": 1.0}}}
    with pytest.raises(ValueError, match="cannot be paired"):
        bootstrap.episode_arrays([a, b])


FOUR = [
    _row("smolvla", "object", e, seed, m + 0.001 * (seed - 42))
    for e, m in (("siglip_base", 0.06), ("dinov2_small", 0.07), ("fastvit_sa12", 0.08), ("repvit_m1", 0.13))
    for seed in (42, 43)
]


def test_confounds_against_the_grafting_rank():
    meta = {
        "siglip_base": {"params_m": 92.9, "imagenet_top1": 76.0, "latency_ms": 30.0},
        "dinov2_small": {"params_m": 22.1, "imagenet_top1": 81.1, "latency_ms": 10.0},
        "fastvit_sa12": {"params_m": 10.6, "imagenet_top1": 80.9, "latency_ms": 12.0},
        "repvit_m1": {"params_m": 4.7, "imagenet_top1": 78.5, "latency_ms": 5.0},
    }
    c = tables.confounds(tables.cell_summary(FOUR), meta)["smolvla/object"]
    assert c["rank"] == [2, 3, 4, 1]  # dinov2, fastvit, repvit, siglip (sorted names)
    assert c["params_m"] == pytest.approx(-1.0)  # more parameters, better rank, in every position
    # latency ranks 2, 3, 1, 4 vs grafting ranks 2, 3, 4, 1: sum d^2 = 18, rho = 1 - 6*18/60
    assert c["latency_ms"] == pytest.approx(-0.8)
    # ImageNet ranks 4, 3, 2, 1 vs 2, 3, 4, 1: sum d^2 = 8, rho = 1 - 6*8/60
    assert c["imagenet_top1"] == pytest.approx(0.2)
    # one architecture behind four views (the calibration ladder): equal sizes, no ImageNet score
    same = {e: {"params_m": 22.1, "imagenet_top1": None, "latency_ms": m["latency_ms"]} for e, m in meta.items()}
    c = tables.confounds(tables.cell_summary(FOUR), same)["smolvla/object"]
    assert "params_m" not in c and "imagenet_top1" not in c and c["latency_ms"] == pytest.approx(-0.8)


def test_seed_sufficiency_by_hand():
    rows = [
        _row("pi05", "object", "siglip_base", 42, 0.020),
        _row("pi05", "object", "siglip_base", 43, 0.022),
        _row("pi05", "object", "dinov2_small", 42, 0.021),
        _row("pi05", "object", "dinov2_small", 43, 0.023),
    ]
    s = tables.seed_sufficiency(tables.cell_summary(rows))["pi05/object"]
    sd = math.sqrt(2 * 0.001**2)  # std of (x, x + 0.002), ddof 1
    assert s["top1"] == "siglip_base" and s["gap"] == pytest.approx(0.001)
    assert s["pooled_std"] == pytest.approx(sd)
    assert s["seeds_needed"] == math.ceil(2 * (2 * sd / 0.001) ** 2) == 16


def test_native_anchor_and_protocol_pairs():
    rows = FOUR + [
        _row("smolvla", "object", "native", 42, 0.05, "native"),
        _row("smolvla", "object", "native", 43, 0.07, "native"),
        {**_row("smolvla", "object", "siglip_base", 42, 0.05, "P2"), "trainable_params": 10, "steps": 25},
    ]
    summary = tables.cell_summary(rows)
    a = tables.native_anchor(summary)["smolvla/object"]
    assert a["native_mean"] == pytest.approx(0.06) and a["best_encoder"] == "siglip_base"
    assert a["grafted_minus_native"] == pytest.approx(0.0605 - 0.06)
    p = tables.protocol_pairs(rows, "P2", "P1", seed=42)
    assert p == {
        "smolvla/object/siglip_base": {
            "P2": 0.05,
            "P1": 0.06,
            "P2_trainable": 10,
            "P1_trainable": None,
            "P2_steps": 25,
            "P1_steps": None,
        }
    }


def test_a_pairs_table_says_when_the_two_protocols_trained_different_step_budgets():
    pair = {"P2": 0.05, "P1": 0.06, "P2_trainable": 10, "P1_trainable": 5}
    equal = latex.pairs_table({"a/b/c": {**pair, "P2_steps": 100, "P1_steps": 100}}, "P2", "P1", "Cap.", "t")
    unequal = latex.pairs_table({"a/b/c": {**pair, "P2_steps": 25, "P1_steps": 100}}, "P2", "P1", "Cap.", "t")
    assert "like for like" not in equal
    assert "Not like for like: 25 P2 steps against 100 P1 steps" in unequal


def test_one_permutation_test_serves_tables_and_released_claims():
    from graftbench.stats import released

    x, y = [0.0706, 0.0734, 0.0929, 0.1557], [0.0267, 0.0256, 0.0283, 0.0459]
    assert released.perm_p_greater(x, y) == ranks.permutation_p(x, y)["p_one_sided_greater"]
    assert tables.permutation_p is released.permutation_p is ranks.permutation_p


def test_tables_name_the_pair_they_are_given():
    """The headline pair and the controls' reference come in as arguments (freeze.yaml's study block)."""
    rows = [
        _row("smolvla", "spatial", e, seed, m)
        for e, m in (("repvit_m1", 0.2), ("fastvit_sa12", 0.1))
        for seed in (42, 43)
    ]
    d = tables.directional(rows, "fastvit_sa12", "repvit_m1")
    tex = latex.directional_table({f"{b}/{s}": v for (b, s), v in d.items()}, {}, ("fastvit_sa12", "repvit_m1"))
    assert "FastViT-SA12 lower" in tex and "RepViT-M1 lower" in tex and "SigLIP" not in tex
    boot = bootstrap.paired_cell_intervals(
        [
            {**r, "per_episode": {"0": {"sse": r["val_mse"], "n": 1.0}, "1": {"sse": r["val_mse"], "n": 1.0}}}
            for r in rows
        ],
        50,
        0,
        [("fastvit_sa12", "repvit_m1")],
    )
    assert list(boot["smolvla/spatial"]["differences"]) == ["fastvit_sa12-repvit_m1"]
    assert "FastViT-SA12 $-$ RepViT-M1" in latex.bootstrap_table(boot)
    gaps = {
        "smolvla/spatial": {
            "P1": 0.1,
            "zero_image": 0.2,
            "shuffled_image": 0.15,
            "native": 0.05,
            "native_through_interface": 0.06,
            "vision_gap": 1.0,
            "shuffle_gap": 0.5,
            "wrapper_gap": 0.2,
        }
    }
    tex = latex.sanity_table(gaps, "dinov2_small", 43)
    assert "DINOv2-S" in tex and "seed 43" in tex and "SigLIP" not in tex and "42" not in tex
