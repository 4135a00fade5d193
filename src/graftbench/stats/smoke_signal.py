"""The smoke signal: whether the sanity controls respond to the image as the study relies on, on the
synthetic suites (docs/smoke-signal.md). On each backbone the spatial suite's zero-image and
shuffled-image cells must be clearly worse than the reference P1 cell, and the object suite's
shuffle gap (colour decides that suite, and a pixel shuffle keeps colour) much smaller than the
spatial one. `bench/smoke_matrix.py` prints it after a run; the report page (stats.html_report)
shows it beside the controls.
"""

from __future__ import annotations

# "clearly worse" and "much smaller", as numbers: the smoke profile's settings gave zero-image gaps
# of +27-29% and shuffled-image gaps of +7-38% on spatial, object shuffle gaps of -0.2 to -1.5%
# (docs/smoke-signal.md); a run whose spatial zero gap fell to +7% passed a looser test unnoticed
MIN_ZERO_GAP, MIN_SHUFFLE_GAP, OBJECT_SHUFFLE_SHARE = 0.10, 0.05, 0.5


def checks(controls: dict, ran: set[tuple[str, str, str]] | None = None) -> list[dict]:
    """Per backbone: {backbone, gaps: (spatial zero, spatial shuffled, object shuffled), checks:
    [{what, ok, value}], holds} (`value`: the gap the check reads, None if its cell did not run). `ran`: the (backbone, suite, protocol) the profile runs; a control it does
    not run is not asked for (the zero-image one on spatial always is), one it runs must be there.
    None: every control is asked for (smoke)."""
    gaps, out = controls["gaps"], []

    def wanted(backbone, suite, protocol):
        return ran is None or (backbone, suite, protocol) in ran

    for backbone in sorted({key.split("/")[0] for key in gaps}):
        spatial, obj = gaps.get(f"{backbone}/spatial", {}), gaps.get(f"{backbone}/object", {})
        zs, ss, so = spatial.get("vision_gap"), spatial.get("shuffle_gap"), obj.get("shuffle_gap")
        asked = [(f"spatial zero-image gap at least {MIN_ZERO_GAP:.0%}", zs is not None and zs >= MIN_ZERO_GAP, zs)]
        if wanted(backbone, "spatial", "shuffled_image"):
            asked.append(
                (
                    f"spatial shuffled-image gap at least {MIN_SHUFFLE_GAP:.0%}",
                    ss is not None and ss >= MIN_SHUFFLE_GAP,
                    ss,
                )
            )
        if wanted(backbone, "object", "shuffled_image"):
            asked.append(
                (
                    f"object shuffled-image gap below {OBJECT_SHUFFLE_SHARE:.0%} of the spatial one",
                    so is not None and ss is not None and so < OBJECT_SHUFFLE_SHARE * ss,
                    so if ss is not None else None,
                )
            )
        out.append(
            {
                "backbone": backbone,
                "gaps": (zs, ss, so),
                "checks": [{"what": what, "ok": ok, "value": value} for what, ok, value in asked],
                "holds": all(ok for _, ok, _ in asked),
            }
        )
    return out


def signal(controls: dict, ran: set[tuple[str, str, str]] | None = None) -> tuple[bool, list[str]]:
    """(criterion holds, one line per backbone) from controls.json's gaps (see `checks`)."""
    found = checks(controls, ran)
    lines = []
    for b in found:
        shown = [f"{g:+.1%}" if g is not None else "not run" for g in b["gaps"]]
        lines.append(
            f"{b['backbone']}: spatial zero {shown[0]}, shuffled {shown[1]}; object shuffled {shown[2]}"
            f" -> {'holds' if b['holds'] else 'LOST'}"
        )
    return all(b["holds"] for b in found), lines
