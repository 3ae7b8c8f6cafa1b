"""The map of one formation: a top-down view (east right, north up, true scale) of the measured
triangle, the reference's triangle, short trails and the robots' labels, and beside it each
robot's altitude as a bar against the minimum altitude.

`map_lines` is pure (a FormationState and the trails in, styled text rows out) so that it is
tested without Textual; `FormationMap` is the widget that lays it out at its own size.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence

from rich.text import Text
from textual.widget import Widget

from nsf_gcs.mission.status import FormationState
from nsf_gcs.tui.canvas import BrailleCanvas, Viewport

__all__ = ["FormationMap", "Trails", "altitude_lines", "map_lines"]

#: Styles of what the map draws (Rich style strings).
STYLES = {"reference": "grey50", "formation": "bold cyan", "trail": "blue",
          "quad": "bold yellow", "rover": "bold green"}  # fmt: skip
TRAIL_POINTS = 40
_BAR_CELLS = 10


class Trails:
    """The last `TRAIL_POINTS` positions of each robot of each formation."""

    def __init__(self) -> None:
        self._points: dict[tuple[str, int], collections.deque[tuple[float, float]]] = {}

    def add(self, formation: FormationState) -> None:
        if formation.robots is None:
            return
        for i, (e, n, _) in enumerate(formation.robots):
            trail = self._points.setdefault((formation.name, i),
                                            collections.deque(maxlen=TRAIL_POINTS))  # fmt: skip
            if not trail or trail[-1] != (e, n):
                trail.append((e, n))

    def of(self, formation: str, robot: int) -> Sequence[tuple[float, float]]:
        return tuple(self._points.get((formation, robot), ()))


def map_lines(formation: FormationState, trails: Trails, width: int, height: int) -> list[Text]:
    """The top-down view in `width` x `height` cells."""
    canvas = BrailleCanvas(width, height)
    reference = [(e, n) for e, n, _ in formation.reference]
    robots = [] if formation.robots is None else [(e, n) for e, n, _ in formation.robots]
    history = [p for i in range(3) for p in trails.of(formation.name, i)]
    view = Viewport.fit([*reference, *robots, *history], canvas.width_dots, canvas.height_dots)
    for i in range(3):
        for e, n in trails.of(formation.name, i):
            canvas.point(*view.dot(e, n), style="trail")
    for triangle, style in ((reference, "reference"), (robots, "formation")):
        if len(triangle) == 3:
            for a, b in ((0, 1), (1, 2), (2, 0)):
                canvas.line(view.dot(*triangle[a]), view.dot(*triangle[b]), style)
    for i, (e, n) in enumerate(robots):
        kind = "rover" if formation.ground[i] else "quad"
        canvas.label(*view.dot(e, n), f"R{i + 1}", style=kind)
    scale = f" {view.metres_per_dot * canvas.width_dots:.0f} m across"
    canvas.label(0, 0, formation.name[: max(0, width - len(scale))] + scale, "reference")
    return [_styled(row) for row in canvas.render()]


def altitude_lines(formation: FormationState, min_altitude_m: float,
                   top_m: float = 4.0) -> list[Text]:  # fmt: skip
    """One bar per robot: its altitude on a scale to `top_m`, the floor marked."""
    lines = []
    for i in range(3):
        label = f"R{i + 1} "
        if formation.ground[i]:
            lines.append(Text(label + "ground", style=STYLES["rover"]))
            continue
        z = None if formation.robots is None else formation.robots[i][2]
        if z is None:
            lines.append(Text(label + "-"))
            continue
        filled = max(0, min(_BAR_CELLS, round(z / top_m * _BAR_CELLS)))
        floor = max(0, min(_BAR_CELLS - 1, round(min_altitude_m / top_m * _BAR_CELLS)))
        bar = "".join("█" if k < filled else ("┆" if k == floor else "·")
                      for k in range(_BAR_CELLS))  # fmt: skip
        style = "bold red" if z < min_altitude_m else STYLES["quad"]
        lines.append(Text.assemble(label, (bar, style), f" {z:4.1f} m"))
    return lines


def _styled(row: list[tuple[str, str]]) -> Text:
    text = Text()
    for char, style in row:
        text.append(char, STYLES.get(style, ""))
    return text


class FormationMap(Widget):
    """One formation's map and altitude bars; give it states with `show`."""

    DEFAULT_CSS = """
    FormationMap { border: round $primary-darken-2; height: 1fr; min-width: 24; }
    """

    def __init__(self, name: str, trails: Trails, min_altitude_m: float) -> None:
        super().__init__(id=f"map-{name}")
        self.formation_name = name
        self.trails = trails
        self.min_altitude_m = min_altitude_m
        self.state: FormationState | None = None
        self.border_title = name

    def show(self, state: FormationState) -> None:
        self.state = state
        self.refresh()

    def render(self) -> Text:
        state = self.state
        if state is None:
            return Text("no positions yet", style="grey50")
        width, height = self.content_size
        bars = altitude_lines(state, self.min_altitude_m)
        map_height = max(1, height - len(bars))
        rows = map_lines(state, self.trails, max(1, width), map_height)
        return Text("\n").join([*rows, *bars])
