"""The results tables of the report: the main table, the directional and rank tables, the encoder
properties and confounds, the native anchor, the sanity controls, the protocol pairs, the bootstrap,
the seed sufficiency and the verification summary.
"""

from __future__ import annotations

from .format import backbone_name, cell_names, enc, esc, fmt, pct, tabular


def main_table(cells: list[dict]) -> str:
    rows = [
        [
            backbone_name(c["backbone"]),
            c["suite"],
            enc(c["encoder"]),
            fmt(c["mean"]),
            fmt(c["std"]),
            str(c["n"]),
            fmt(c["delta_vs_best"], signed=True),
        ]
        for c in cells
        if c["protocol"] == "P1"
    ]
    return tabular(
        "lllrrrr",
        ["Backbone", "Suite", "Encoder", "MSE mean", "std", "$n$", r"$\Delta$ best"],
        rows,
        "Offline validation action MSE per grafted encoder (protocol P1): mean and sample std over seeds.",
        "tab:gen_main",
    )


def directional_table(directional: dict, effects: dict, pair: tuple[str, str]) -> str:
    a, b = pair
    rows = []
    for k, v in directional.items():
        e = effects.get(k) or {}
        rows.append(
            [
                *cell_names(k),
                str(len(v["seeds"])),
                str(v[f"{a}_lower"]),
                str(v[f"{b}_lower"]),
                fmt(e.get("cohen_d"), 2, True),
                fmt(e.get("paired_t"), 2, True),
            ]
        )
    return tabular(
        "llrrrrr",
        ["Backbone", "Suite", "seeds", f"{enc(a)} lower", f"{enc(b)} lower", "Cohen's $d$", "paired $t$"],
        rows,
        f"Seed-level direction of the {enc(a)} vs {enc(b)} comparison, with Cohen's $d$ (pooled sd) and "
        "the paired $t$ over shared seeds: descriptive only, not significance tests at these seed counts.",
        "tab:gen_directional",
    )


def rank_table(ranks: dict, transfer: dict) -> str:
    rows = []
    for suite, r in ranks.items():
        t = transfer.get(suite) or {}
        if r is None:
            rows.append([suite, "--", "--", "--", "--", "--", "--"])
            continue
        rows.append(
            [
                suite,
                fmt(r["rho"], 2, True),
                fmt(r["kendall_tau"], 2, True),
                fmt(r["p_one_sided_greater"], 3),
                fmt(r["p_two_sided"], 3),
                str(r["orderings"]),
                "yes" if t.get("non_reliable_transfer") else ("no" if t else "--"),
            ]
        )
    return tabular(
        "lrrrrrl",
        [
            "Suite",
            r"Spearman $\rho$",
            r"Kendall $\tau$",
            "$p$ one-sided",
            "$p$ two-sided",
            "orderings",
            "non-reliable top-1",
        ],
        rows,
        "Cross-backbone rank agreement over the common encoders; exact permutation $p$-values over "
        "all orderings (one-sided: $\\rho$ at least the observed; two-sided: $|\\rho|$ at least the "
        "observed).",
        "tab:gen_rank",
    )


def confound_table(confounds: dict, latency_device: str) -> str:
    rows = [
        [
            *cell_names(k),
            fmt(v.get("params_m"), 2, True),
            fmt(v.get("imagenet_top1"), 2, True),
            fmt(v.get("latency_ms"), 2, True),
        ]
        for k, v in confounds.items()
    ]
    return tabular(
        "llrrr",
        ["Backbone", "Suite", "params", "ImageNet top-1", "latency"],
        rows,
        "Spearman $\\rho$ between each encoder property and its grafting rank (rank 1 = lowest MSE). "
        f"Latency measured on {esc(latency_device)}.",
        "tab:gen_confound",
    )


def latency_table(latency: dict, imagenet: dict) -> str:
    rows = [
        [
            enc(e),
            r"\texttt{" + esc(v.get("pretrained_tag") or "--") + "}",
            fmt(v["params_m"], 2),
            fmt(imagenet.get(e), 2),
            fmt(v["latency_ms"], 2),
        ]
        for e, v in latency["encoders"].items()
    ]
    return tabular(
        "llrrr",
        ["Encoder", "timm weights", "params (M)", "ImageNet top-1", "latency (ms)"],
        rows,
        f"Encoder properties (timm's pretrained tag names the weights the ImageNet figure is of); latency is "
        f"the median of {latency['iterations']} batch-1 "
        f"{latency['size']}$\\times${latency['size']} forwards on {esc(latency['device'])}.",
        "tab:gen_latency",
    )


def native_table(anchor: dict) -> str:
    rows = [
        [
            *cell_names(k),
            fmt(v["native_mean"]),
            enc(v["best_encoder"]),
            fmt(v["best_grafted_mean"]),
            fmt(v["grafted_minus_native"], signed=True),
        ]
        for k, v in anchor.items()
    ]
    return tabular(
        "llrlrr",
        ["Backbone", "Suite", "native", "best grafted", "MSE", "grafted $-$ native"],
        rows,
        "The unmodified policy (native tower and connector, same recipe) next to the best grafted encoder.",
        "tab:gen_native",
    )


def sanity_table(gaps: dict, encoder: str, seed: int) -> str:
    """`gaps` from the controls stage; `encoder` and `seed` name its reference cell (study.controls)."""
    rows = [
        [
            *cell_names(k),
            fmt(v["P1"]),
            fmt(v["zero_image"]),
            fmt(v["shuffled_image"]),
            fmt(v["native_through_interface"]),
            pct(v["vision_gap"]),
            pct(v["shuffle_gap"]),
            pct(v["wrapper_gap"]),
        ]
        for k, v in gaps.items()
    ]
    return tabular(
        "llrrrrrrr",
        [
            "Backbone",
            "Suite",
            enc(encoder),
            "zero",
            "shuffled",
            "native-thr.",
            "vision gap",
            "shuffle gap",
            "wrapper gap",
        ],
        rows,
        f"Sanity controls at seed {seed}: zero-image and shuffled-image {enc(encoder)}, and the native "
        f"tower through the interface; gaps relative to {enc(encoder)} P1 (vision, shuffle) and to the "
        f"seed-{seed} native policy (wrapper).",
        "tab:gen_sanity",
    )


def pairs_table(pairs: dict, protocol: str, partner: str, caption: str, label: str) -> str:
    """`protocol` cells next to their `partner` cells; the caption says so when the two trained for
    different step budgets (`train.steps_by_protocol`), since the comparison is then not like for like."""
    steps = {
        (v.get(f"{protocol}_steps"), v.get(f"{partner}_steps"))
        for v in pairs.values()
        if v.get(f"{partner}_steps") is not None
    }
    unequal = sorted((a, b) for a, b in steps if a != b)
    if unequal:
        shown = "; ".join(f"{a:,} {esc(protocol)} steps against {b:,} {esc(partner)} steps" for a, b in unequal)
        caption += f" Not like for like: {shown} (a declared deviation, {esc('train.steps_by_protocol')})."
    rows = []
    for k, v in pairs.items():
        backbone, suite, encoder = k.split("/")
        a, b = v[protocol], v[partner]
        rel = None if a is None or b is None else (a - b) / b
        rows.append(
            [
                backbone_name(backbone),
                suite,
                enc(encoder),
                fmt(b),
                fmt(a),
                pct(rel),
                fmt(None if v[f"{protocol}_trainable"] is None else v[f"{protocol}_trainable"] / 1e6, 2),
            ]
        )
    return tabular(
        "lllrrrr",
        ["Backbone", "Suite", "Encoder", esc(partner), esc(protocol), "change", "trainable (M)"],
        rows,
        caption,
        label,
    )


def bootstrap_table(boot: dict) -> str:
    rows = []
    for k, v in boot.items():
        for d in v["differences"].values():
            rows.append(
                [
                    *cell_names(k),
                    f"{enc(d['a'])} $-$ {enc(d['b'])}",
                    f"[{d['lo']:+.4f}, {d['hi']:+.4f}]",
                    f"{d['share_a_lower']:.2f}",
                    str(v["episodes"]),
                ]
            )
    return tabular(
        "lllrrr",
        ["Backbone", "Suite", "difference", "95\\% interval", "share $<0$", "episodes"],
        rows,
        "Paired bootstrap over validation episodes (one shared resample per validation set): interval of "
        "the seed-mean MSE difference. It measures validation-set noise for fixed models, not seed "
        "noise.",
        "tab:gen_bootstrap",
    )


def seeds_table(suff: dict) -> str:
    rows = [
        [
            *cell_names(k),
            enc(v["top1"]),
            enc(v["runner_up"]),
            fmt(v["gap"]),
            fmt(v.get("pooled_std")),
            str(v.get("seeds_now", "--")),
            str(v["seeds_needed"] or "--"),
        ]
        for k, v in suff.items()
    ]
    return tabular(
        "llllrrrr",
        ["Backbone", "Suite", "top-1", "runner-up", "gap", "seed std", "seeds", "needed"],
        rows,
        "Seeds per encoder for the top-1 gap to exceed two standard errors of the difference of means "
        "($n \\ge 2(2s/\\Delta)^2$, $s$ the pooled cross-seed std).",
        "tab:gen_seeds",
    )


def verification_table(claims: dict, comparison: dict | None, results: dict) -> str:
    """`results`: {rows, exploratory, data_ok} of the results used (their provenance -- commit, freeze
    digest -- is in the published results log and checked by `graftbench verify --profile`)."""
    rows = [["released claims recomputed", f"{claims['pass']} pass, {claims['fail']} fail"]]
    for cid in claims["failed"]:
        rows.append([r"\quad finding: " + esc(cid), "fails"])
    rows.append(["results rows used", str(results["rows"])])
    rows.append(["exploratory cells among them", "yes" if results["exploratory"] else "none"])
    rows.append(["data digests match data\\_hashes/", "yes" if results["data_ok"] else "no"])
    if comparison is not None:
        rows.append(["cells within released seed-noise band", f"{comparison['within']}/{comparison['compared']}"])
        rows.append(["top-1 encoder reproduced", f"{comparison['top1_reproduced']}/{comparison['top1_compared']}"])
    return tabular(
        "lr",
        ["check", "result"],
        rows,
        "Verification: the released numbers recomputed from their inputs, and the stamps of the results " "used here.",
        "tab:gen_verification",
    )
