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
    scale_x = n_cols / window_s
    scale_y = (n_dots - 1) / ((hi - lo) or 1.0)
    top = n_dots - 1

    def draw(col: int, a: int, b: int) -> None:
        for y in range(a, b + 1):
            row_from_top = top - y
            bits[row_from_top >> 2][col >> 1] |= _DOTS[col & 1][row_from_top & 3]

    # t_s is sorted, so bins come in order: keep one open bin, draw it when the next opens
    col_open, y_lo, y_hi, last_y, prev_y, prev_col = -1, 0, 0, 0, -1, -10
    for i in range(bisect.bisect_left(t_s, start_s), len(t_s)):
        v = values[i]
        if v != v:  # NaN: nothing received for this sample
            continue
        col = int((t_s[i] - start_s) * scale_x)
        if col >= n_cols:
            col = n_cols - 1
        y = int((v - lo) * scale_y + 0.5)
        y = 0 if y < 0 else top if y > top else y
        if col == col_open:
            if y < y_lo:
                y_lo = y
            elif y > y_hi:
                y_hi = y
            last_y = y
            continue
        if col_open >= 0:
            a, b = y_lo, y_hi
            if prev_y >= 0 and col_open - prev_col <= 2:  # join neighbours, not across gaps
                a, b = min(a, prev_y), max(b, prev_y)
            draw(col_open, a, b)
            prev_y, prev_col = last_y, col_open
        col_open, y_lo, y_hi, last_y = col, y, y, y
    if col_open >= 0:
        a, b = y_lo, y_hi
        if prev_y >= 0 and col_open - prev_col <= 2:
            a, b = min(a, prev_y), max(b, prev_y)
        draw(col_open, a, b)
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
