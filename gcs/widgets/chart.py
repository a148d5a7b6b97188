"""A scrolling braille line chart that costs one text segment per row to draw.

Textual's Sparkline styles every cell separately, which at 200 columns and several
charts refreshed 10 times a second costs more than reading 1000 messages a second. Here
the samples of the last ``window_s`` seconds are binned by time into two dot columns per
cell (braille is 2x4 dots), each bin drawn from its min to its max and joined to the
previous bin, so spikes survive the downsampling and the line stays continuous.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

#: Braille dot bits by (dot column, dot row from the top) within one cell (Unicode 2800).
_DOTS = ((0x01, 0x02, 0x04, 0x40), (0x08, 0x10, 0x20, 0x80))
#: Width of the y-axis labels on the left.
AXIS_W = 8


def braille_rows(
    t_s: Sequence[float],
    values: Sequence[float],
    start_s: float,
    window_s: float,
    width: int,
    height: int,
    lo: float,
    hi: float,
) -> list[str]:
    """The chart as ``height`` strings of ``width`` braille characters."""
    n_cols, n_dots = width * 2, height * 4
    bits = [[0] * width for _ in range(height)]
    span = hi - lo or 1.0
    prev_y: int | None = None
    prev_col = -2
    first = bisect.bisect_left(t_s, start_s)
    col_lo: dict[int, int] = {}
    col_hi: dict[int, int] = {}
    for i in range(first, len(t_s)):
        v = values[i]
        if math.isnan(v):
            continue
        col = min(n_cols - 1, int((t_s[i] - start_s) / window_s * n_cols))
        y = min(n_dots - 1, max(0, int((v - lo) / span * (n_dots - 1) + 0.5)))
        if col in col_lo:
            col_lo[col] = min(col_lo[col], y)
            col_hi[col] = max(col_hi[col], y)
        else:
            col_lo[col] = col_hi[col] = y
    for col in sorted(col_lo):
        a, b = col_lo[col], col_hi[col]
        if prev_y is not None and col - prev_col <= 2:  # join neighbours, not across gaps
            a, b = min(a, prev_y), max(b, prev_y)
        for y in range(a, b + 1):
            row_from_top = n_dots - 1 - y
            bits[row_from_top // 4][col // 2] |= _DOTS[col % 2][row_from_top % 4]
        prev_y, prev_col = col_hi[col] if b == col_hi[col] else col_lo[col], col
    return ["".join(chr(0x2800 + b) for b in row) for row in bits]


class Chart(Widget):
    """One time series; ``plot(...)`` hands it data, it draws on the next refresh."""

    DEFAULT_CSS = "Chart { height: 1fr; min-height: 2; }"

    def __init__(self, color: str = "green", **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._style = Style.parse(color)
        self._axis_style = Style.parse("dim")
        self._rows: list[str] = []
        self._labels: tuple[str, str] = ("", "")

    def plot(
        self, t_s: Sequence[float], values: Sequence[float], now_s: float, window_s: float
    ) -> None:
        width = max(1, self.size.width - AXIS_W)
        height = max(1, self.size.height)
        start_s = now_s - window_s
        visible = [v for v in values[bisect.bisect_left(t_s, start_s) :] if not math.isnan(v)]
        if not visible:
            self._rows, self._labels = [], ("", "")
            self.refresh()
            return
        lo, hi = min(visible), max(visible)
        if hi - lo < 1e-6:
            lo, hi = lo - 0.5, hi + 0.5
        self._rows = braille_rows(t_s, values, start_s, window_s, width, height, lo, hi)
        self._labels = (f"{hi:>{AXIS_W - 1}.4g} ", f"{lo:>{AXIS_W - 1}.4g} ")
        self.refresh()

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        if y >= len(self._rows):
            return Strip.blank(width)
        label = self._labels[0] if y == 0 else self._labels[1] if y == len(self._rows) - 1 else ""
        label = f"{label:<{AXIS_W}}"[:AXIS_W]
        return Strip(
            [Segment(label, self._axis_style), Segment(self._rows[y], self._style)],
            AXIS_W + len(self._rows[y]),
        ).crop(0, width)
