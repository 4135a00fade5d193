"""The report's tables as LaTeX fragments (booktabs), written by the stats stage.

Each function takes what `stats.json` holds and returns one `table` environment; the report
`\\input`s them from `generated/`. Missing cells (not run, e.g. under --only) print as a dash.
Encoders are printed by their registry names (graft.encoders: `display`); which encoders and seed a
table is about comes in as arguments (freeze.yaml's `study` block, passed by the stats stage).
"""

from __future__ import annotations

from ..graft.encoders import display_name

BACKBONE_NAMES = {"smolvla": "SmolVLA", "pi05": r"$\pi_{0.5}$"}


def fmt(x, digits: int = 4, signed: bool = False) -> str:
    if x is None:
        return "--"
    if isinstance(x, str):
        return x
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def pct(x) -> str:
    return "--" if x is None else f"{100 * x:+.1f}\\%"


def _esc(text: str) -> str:
    return text.replace("_", r"\_").replace("%", r"\%")


def tabular(columns: str, header: list[str], rows: list[list[str]], caption: str, label: str) -> str:
    body = "\n".join(" & ".join(r) + r" \\" for r in rows) or r"\multicolumn{%d}{c}{(no rows)} \\" % len(header)
    return (
        f"\\begin{{table}}[ht]\n\\centering\\small\n\\caption{{{caption}}}\\label{{{label}}}\n"
        f"\\begin{{tabular}}{{{columns}}}\n\\toprule\n{' & '.join(header)} \\\\\n\\midrule\n{body}\n"
        f"\\bottomrule\n\\end{{tabular}}\n\\end{{table}}\n"
    )


def _enc(name: str | None) -> str:
    return _esc(display_name(name))


def _cell(key: str) -> tuple[str, str]:
    backbone, suite = key.split("/")[:2]
    return BACKBONE_NAMES.get(backbone, backbone), suite


def main_table(cells: list[dict]) -> str:
    rows = [
        [
            BACKBONE_NAMES.get(c["backbone"], c["backbone"]),
            c["suite"],
            _enc(c["encoder"]),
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
                *_cell(k),
                str(len(v["seeds"])),
                str(v[f"{a}_lower"]),
                str(v[f"{b}_lower"]),
                fmt(e.get("cohen_d"), 2, True),
                fmt(e.get("paired_t"), 2, True),
            ]
        )
    return tabular(
        "llrrrrr",
        ["Backbone", "Suite", "seeds", f"{_enc(a)} lower", f"{_enc(b)} lower", "Cohen's $d$", "paired $t$"],
        rows,
        f"Seed-level direction of the {_enc(a)} vs {_enc(b)} comparison, with Cohen's $d$ (pooled sd) and "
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
            *_cell(k),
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
        f"Latency measured on {_esc(latency_device)}.",
        "tab:gen_confound",
    )


def latency_table(latency: dict, imagenet: dict) -> str:
    rows = [
        [_enc(e), fmt(v["params_m"], 2), fmt(imagenet.get(e), 2), fmt(v["latency_ms"], 2)]
        for e, v in latency["encoders"].items()
    ]
    return tabular(
        "lrrr",
        ["Encoder", "params (M)", "ImageNet top-1", "latency (ms)"],
        rows,
        f"Encoder properties; latency is the median of {latency['iterations']} batch-1 "
        f"{latency['size']}$\\times${latency['size']} forwards on {_esc(latency['device'])}.",
        "tab:gen_latency",
    )


def native_table(anchor: dict) -> str:
    rows = [
        [
            *_cell(k),
            fmt(v["native_mean"]),
            _enc(v["best_encoder"]),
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
            *_cell(k),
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
            _enc(encoder),
            "zero",
            "shuffled",
            "native-thr.",
            "vision gap",
            "shuffle gap",
            "wrapper gap",
        ],
        rows,
        f"Sanity controls at seed {seed}: zero-image and shuffled-image {_enc(encoder)}, and the native "
        f"tower through the interface; gaps relative to {_enc(encoder)} P1 (vision, shuffle) and to the "
        f"seed-{seed} native policy (wrapper).",
        "tab:gen_sanity",
    )


def pairs_table(pairs: dict, protocol: str, partner: str, caption: str, label: str) -> str:
    rows = []
    for k, v in pairs.items():
        backbone, suite, encoder = k.split("/")
        a, b = v[protocol], v[partner]
        rel = None if a is None or b is None else (a - b) / b
        rows.append(
            [
                BACKBONE_NAMES.get(backbone, backbone),
                suite,
                _enc(encoder),
                fmt(b),
                fmt(a),
                pct(rel),
                fmt(None if v[f"{protocol}_trainable"] is None else v[f"{protocol}_trainable"] / 1e6, 2),
            ]
        )
    return tabular(
        "lllrrrr",
        ["Backbone", "Suite", "Encoder", _esc(partner), _esc(protocol), "change", "trainable (M)"],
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
                    *_cell(k),
                    f"{_enc(d['a'])} $-$ {_enc(d['b'])}",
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
            *_cell(k),
            _enc(v["top1"]),
            _enc(v["runner_up"]),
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
        rows.append([r"\quad finding: " + _esc(cid), "fails"])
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
