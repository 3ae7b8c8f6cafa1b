"""A Braille canvas: a character grid where each cell holds 2 x 4 dots, for drawing the
formation map in a terminal (lines, points, labels), and its scaling from metres.

Pure (no Textual): `render()` returns the rows as strings, with labels written over the dots
and a style name per cell (so that the widget colours robots, reference and trails apart).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["BrailleCanvas", "Viewport"]

#: Unicode Braille: dot (col, row) of a cell is bit _DOT[row][col] above U+2800.
_DOT = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))
_BLANK = 0x2800


@dataclass(frozen=True)
class Viewport:
    """A square-metre-preserving map of the east-north plane onto a canvas of dots."""

    east_min: float
    north_min: float
    metres_per_dot: float
    height_dots: int

    @classmethod
    def fit(cls, points: Sequence[tuple[float, float]], width_dots: int, height_dots: int,
            margin_m: float = 1.0) -> Viewport:  # fmt: skip
        """The viewport showing every point with `margin_m` around (at least 2 m across).
        Terminal cells are about twice as tall as wide and hold 2 x 4 dots, so a dot is
        square and distances on the map are true in both directions."""
        if not points:
            points = [(0.0, 0.0)]
        es = [p[0] for p in points]
        ns = [p[1] for p in points]
        span_e = max(max(es) - min(es) + 2 * margin_m, 2.0)
        span_n = max(max(ns) - min(ns) + 2 * margin_m, 2.0)
        scale = max(span_e / max(width_dots - 1, 1), span_n / max(height_dots - 1, 1))
        centre_e, centre_n = (max(es) + min(es)) / 2, (max(ns) + min(ns)) / 2
        return cls(centre_e - scale * (width_dots - 1) / 2,
                   centre_n - scale * (height_dots - 1) / 2, scale, height_dots)  # fmt: skip

    def dot(self, east: float, north: float) -> tuple[int, int]:
        """(column, row) of the dot for a point; row 0 at the top (north)."""
        col = round((east - self.east_min) / self.metres_per_dot)
        row = self.height_dots - 1 - round((north - self.north_min) / self.metres_per_dot)
        return col, row


class BrailleCanvas:
    def __init__(self, width_cells: int, height_cells: int) -> None:
        self.width = max(1, width_cells)
        self.height = max(1, height_cells)
        self._bits = [[0] * self.width for _ in range(self.height)]
        self._style = [[""] * self.width for _ in range(self.height)]
        self._text: dict[tuple[int, int], tuple[str, str]] = {}

    @property
    def width_dots(self) -> int:
        return 2 * self.width

    @property
    def height_dots(self) -> int:
        return 4 * self.height

    def point(self, col: int, row: int, style: str = "") -> None:
        if 0 <= col < self.width_dots and 0 <= row < self.height_dots:
            cy, cx = row // 4, col // 2
            self._bits[cy][cx] |= _DOT[row % 4][col % 2]
            if style:
                self._style[cy][cx] = style

    def line(self, a: tuple[int, int], b: tuple[int, int], style: str = "") -> None:
        """Bresenham's line between two dots."""
        (x0, y0), (x1, y1) = a, b
        dx, dy = abs(x1 - x0), -abs(y1 - y0)
        sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
        err = dx + dy
        for _ in range(self.width_dots + self.height_dots + 2):  # bounded: never spins
            self.point(x0, y0, style)
            if (x0, y0) == (x1, y1):
                return
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x0 += sx
            if e2 <= dx:
                err += dx
                y0 += sy

    def label(self, col: int, row: int, text: str, style: str = "") -> None:
        """Text at the cell of dot (col, row), clipped to the canvas."""
        cy, cx = row // 4, col // 2
        if not 0 <= cy < self.height:
            return
        for i, char in enumerate(text):
            if 0 <= cx + i < self.width:
                self._text[(cy, cx + i)] = (char, style)

    def render(self) -> list[list[tuple[str, str]]]:
        """Rows of (character, style) cells."""
        rows = []
        for y in range(self.height):
            row = []
            for x in range(self.width):
                if (y, x) in self._text:
                    row.append(self._text[(y, x)])
                else:
                    row.append((chr(_BLANK + self._bits[y][x]), self._style[y][x]))
            rows.append(row)
        return rows

    def lines(self) -> list[str]:
        return ["".join(c for c, _ in row) for row in self.render()]


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
