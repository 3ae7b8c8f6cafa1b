"""A line (or a few) of text that repaints only itself when its text changes.

Textual's `Static.update` asks for a new layout of the whole screen (the new text might need
another size), and at five statuses a second that re-layout and re-render was most of the
console's CPU. The console's status line, banner and error labels have fixed heights, so a
changed text only needs its own region repainted.
"""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget

__all__ = ["TextLine"]


class TextLine(Widget):
    """Fixed-size text; `show` repaints it only when the text differs from what is shown."""

    DEFAULT_CSS = """
    TextLine { height: 1; }
    """

    def __init__(self, text: str | Text = "", *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._text = Text(text) if isinstance(text, str) else text

    def show(self, text: str | Text) -> None:
        new = Text(text) if isinstance(text, str) else text
        if new != self._text:
            self._text = new
            self.refresh()

    @property
    def text(self) -> Text:
        return self._text

    def render(self) -> Text:
        return self._text
