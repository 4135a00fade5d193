"""Small inline SVG line plots for the report page (stats.html_report): no library, no script.

Every number is written with a fixed precision, so the same data always gives the same text.
"""

from __future__ import annotations

import dataclasses
import math
from html import escape

# dimension colours of the action plots (matplotlib's tab10, which the PDF's figures use)
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
MARGIN = (44, 10, 12, 28)  # left, right, top, bottom (pixels)


def nice_ticks(lo: float, hi: float, count: int = 4) -> list[float]:
    """About `count` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return [0.0]
    if hi <= lo:
        hi = lo + (abs(lo) or 1.0)
    raw = (hi - lo) / max(1, count)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks, t = [], first
    while t <= hi + step * 1e-9:
        ticks.append(round(t, 12))
        t += step
    return ticks


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1000 or a < 0.001:
        return f"{v:.0e}"
    return f"{v:.4g}"


@dataclasses.dataclass(frozen=True)
class _Frame:
    """Where the data lands: the plot's pixel size, the plotting area inside MARGIN, and the data
    ranges it spans (y padded by 5%, a flat series given some height)."""

    width: int
    height: int
    x0: float
    x1: float
    y0: float
    y1: float

    @classmethod
    def fit(cls, xs: list[float], ys: list[float], width: int, height: int) -> _Frame:
        x0, x1 = min(xs), max(xs)
        y0, y1 = min(ys), max(ys)
        if y1 == y0:
            y0, y1 = y0 - (abs(y0) or 1.0) * 0.05, y1 + (abs(y1) or 1.0) * 0.05
        pad = (y1 - y0) * 0.05
        y0, y1 = y0 - pad, y1 + pad
        x1 = x1 if x1 > x0 else x0 + 1
        return cls(width, height, x0, x1, y0, y1)

    @property
    def left(self) -> int:
        return MARGIN[0]

    @property
    def top(self) -> int:
        return MARGIN[2]

    @property
    def pw(self) -> int:
        return self.width - MARGIN[0] - MARGIN[1]

    @property
    def ph(self) -> int:
        return self.height - MARGIN[2] - MARGIN[3]

    def px(self, x: float) -> float:
        return self.left + (x - self.x0) / (self.x1 - self.x0) * self.pw

    def py(self, y: float) -> float:
        return self.top + (1 - (y - self.y0) / (self.y1 - self.y0)) * self.ph


def line_plot(
    series: list[dict],
    width: int = 360,
    height: int = 180,
    xlabel: str = "",
    ylabel: str = "",
    title: str = "",
    css_class: str = "plot",
) -> str:
    """An <svg> with one polyline per series: {"y": [...], "x": [...] (default 0..n-1), "colour",
    "dash" (bool), "label", "width" (stroke)}; non-finite values break a line."""
    xs_all = [x for s in series for x in s.get("x") or range(len(s["y"]))]
    ys_all = [y for s in series for y in s["y"] if y is not None and math.isfinite(y)]
    if not xs_all or not ys_all:
        return f'<svg class="{css_class}" width="{width}" height="{height}" role="img"><text x="8" y="20">no data</text></svg>'
    f = _Frame.fit(xs_all, ys_all, width, height)
    parts = [
        f'<svg class="{css_class}" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title or ylabel)}">'
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect x="{f.left}" y="{f.top}" width="{f.pw}" height="{f.ph}" class="frame"/>')
    parts += _ticks(f)
    parts += _axis_labels(f, xlabel, ylabel)
    for s in series:
        parts += _polylines(f, s)
    parts.append("</svg>")
    return "".join(parts)


def _ticks(f: _Frame) -> list[str]:
    """Grid lines and labels of the y ticks, labels of the x ticks."""
    parts = []
    for t in nice_ticks(f.y0, f.y1):
        if f.y0 <= t <= f.y1:
            y = f.py(t)
            parts.append(f'<line x1="{f.left}" x2="{f.left + f.pw}" y1="{y:.1f}" y2="{y:.1f}" class="grid"/>')
            parts.append(f'<text x="{f.left - 4}" y="{y + 3:.1f}" class="tick" text-anchor="end">{_fmt(t)}</text>')
    for t in nice_ticks(f.x0, f.x1):
        if f.x0 <= t <= f.x1:
            x = f.px(t)
            parts.append(
                f'<text x="{x:.1f}" y="{f.top + f.ph + 12}" class="tick" text-anchor="middle">{_fmt(t)}</text>'
            )
    return parts


def _axis_labels(f: _Frame, xlabel: str, ylabel: str) -> list[str]:
    parts = []
    if xlabel:
        parts.append(
            f'<text x="{f.left + f.pw / 2:.1f}" y="{f.height - 3}" class="axis" text-anchor="middle">'
            f"{escape(xlabel)}</text>"
        )
    if ylabel:
        parts.append(
            f'<text x="10" y="{f.top + f.ph / 2:.1f}" class="axis" text-anchor="middle" '
            f'transform="rotate(-90 10 {f.top + f.ph / 2:.1f})">{escape(ylabel)}</text>'
        )
    return parts


def _polylines(f: _Frame, s: dict) -> list[str]:
    """One series as polylines: one per run of finite values."""
    xs = list(s.get("x") or range(len(s["y"])))
    runs, run = [], []
    for x, y in zip(xs, s["y"], strict=True):
        if y is None or not math.isfinite(y):
            if run:
                runs.append(run)
            run = []
            continue
        run.append(f"{f.px(x):.1f},{f.py(y):.1f}")
    if run:
        runs.append(run)
    dash = ' stroke-dasharray="4 3"' if s.get("dash") else ""
    label = f"<title>{escape(s['label'])}</title>" if s.get("label") else ""
    return [
        f'<polyline points="{" ".join(pts)}" fill="none" stroke="{s.get("colour", PALETTE[0])}" '
        f'stroke-width="{s.get("width", 1.2)}"{dash}>{label}</polyline>'
        for pts in runs
    ]


def thin(values: list[float], most: int) -> tuple[list[int], list[float]]:
    """At most `most` (index, value) pairs, evenly spaced, the last one kept: a long loss curve in
    a few kilobytes."""
    n = len(values)
    if n <= most:
        return list(range(n)), list(values)
    idx = sorted({round(i * (n - 1) / (most - 1)) for i in range(most)})
    return idx, [values[i] for i in idx]
