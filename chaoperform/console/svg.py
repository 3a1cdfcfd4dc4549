"""Inline SVG plots for a self-contained page: lines and markers against a shared x axis, no scripts.

`plot(title, series, ...)` returns one <svg> element; each `Series` is a label, x and y arrays, a colour and
whether to draw it as a line or as markers. Long series are thinned to MAX_POINTS per series keeping each
bucket's extremes, so a peak (a late tick) is never thinned away.
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape

import numpy as np

MAX_POINTS = 1500
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")
WIDTH, HEIGHT, LEFT, RIGHT, TOP, BOTTOM = 960, 240, 64, 150, 26, 34


@dataclass(frozen=True)
class Series:
    label: str
    x: np.ndarray
    y: np.ndarray
    colour: str = PALETTE[0]
    markers: bool = False


def thin(x: np.ndarray, y: np.ndarray, limit: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ~limit points: per bucket, the points of its minimum and maximum (in x order)."""
    if len(x) <= limit:
        return x, y
    keep = set()
    for bucket in np.array_split(np.arange(len(x)), limit // 2):
        keep.update((int(bucket[np.argmin(y[bucket])]), int(bucket[np.argmax(y[bucket])])))
    index = np.array(sorted(keep))
    return x[index], y[index]


def _ticks(lo: float, hi: float, count: int = 5) -> np.ndarray:
    step = (hi - lo) / count
    magnitude = 10 ** np.floor(np.log10(step))
    step = min((m * magnitude for m in (1, 2, 5, 10) if m * magnitude >= step), default=step)
    return np.arange(np.ceil(lo / step) * step, hi + step * 1e-9, step)


def plot(title: str, series: list[Series], *, y_label: str, x_range: tuple[float, float],
         y_labels: list[str] | None = None) -> str:
    """One plot; `y_labels` names integer rows 0..n-1 (a category axis) instead of numbers."""
    ys = [s.y for s in series if len(s.y)]
    lo_y, hi_y = (float(min(y.min() for y in ys)), float(max(y.max() for y in ys))) if ys else (0.0, 1.0)
    if y_labels is not None:
        lo_y, hi_y = -0.5, len(y_labels) - 0.5
    if hi_y - lo_y < 1e-9:
        lo_y, hi_y = lo_y - 1.0, hi_y + 1.0
    lo_x, hi_x = x_range
    hi_x = hi_x if hi_x > lo_x else lo_x + 1.0
    height = max(HEIGHT, TOP + 12 * len(series) + BOTTOM)         # room for every legend entry
    w, h = WIDTH - LEFT - RIGHT, height - TOP - BOTTOM

    def sx(x): return LEFT + (np.asarray(x) - lo_x) / (hi_x - lo_x) * w
    def sy(y): return TOP + h - (np.asarray(y) - lo_y) / (hi_y - lo_y) * h

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" role="img" '
           f'aria-label="{escape(title)}" font-family="sans-serif" font-size="11">',
           f'<text x="{LEFT}" y="16" font-size="13" font-weight="bold">{escape(title)}</text>',
           f'<rect x="{LEFT}" y="{TOP}" width="{w}" height="{h}" fill="#fafafa" stroke="#999"/>']
    for t in _ticks(lo_x, hi_x, 8):
        out.append(f'<line x1="{sx(t):.1f}" x2="{sx(t):.1f}" y1="{TOP}" y2="{TOP + h}" stroke="#e4e4e4"/>'
                   f'<text x="{sx(t):.1f}" y="{TOP + h + 14}" text-anchor="middle">{t:g}</text>')
    rows = [(float(i), name) for i, name in enumerate(y_labels)] if y_labels is not None else \
        [(float(t), f"{t:g}") for t in _ticks(lo_y, hi_y)]
    for value, name in rows:
        out.append(f'<line x1="{LEFT}" x2="{LEFT + w}" y1="{sy(value):.1f}" y2="{sy(value):.1f}" stroke="#e4e4e4"/>'
                   f'<text x="{LEFT - 4}" y="{sy(value) + 4:.1f}" text-anchor="end">{escape(name)}</text>')
    out.append(f'<text x="{LEFT + w / 2}" y="{height - 4}" text-anchor="middle">show time (s)</text>'
               f'<text transform="translate(12 {TOP + h / 2}) rotate(-90)" text-anchor="middle">{escape(y_label)}</text>')
    for n, s in enumerate(series):
        x, y = thin(np.asarray(s.x, float), np.asarray(s.y, float))
        px, py = sx(x), sy(y)
        if s.markers:
            out.extend(f'<circle cx="{a:.1f}" cy="{b:.1f}" r="3" fill="{s.colour}"/>' for a, b in zip(px, py))
        elif len(px):
            points = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(px, py))
            out.append(f'<polyline fill="none" stroke="{s.colour}" stroke-width="1.2" points="{points}"/>')
        out.append(f'<rect x="{LEFT + w + 10}" y="{TOP + 12 * n}" width="10" height="8" fill="{s.colour}"/>'
                   f'<text x="{LEFT + w + 24}" y="{TOP + 12 * n + 8}">{escape(s.label)}</text>')
    out.append("</svg>")
    return "".join(out)
