"""The console's dialogs: a yes/no confirmation, and the actions on one vehicle."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Static

from nsf_gcs.mission.status import VehicleState

__all__ = ["VEHICLE_ACTIONS", "Confirm", "VehicleActions"]

#: What the operator can do to one vehicle, and what it means for its formation.
VEHICLE_ACTIONS = {
    "hold": "hold it where it is (its formation holds around it)",
    "land": "land it (the rest of its formation holds or lands, as [runtime] says)",
    "return": "return it to its home (the rest of its formation holds or lands)",
}

_CSS = """
Confirm, VehicleActions { align: center middle; }
#dialog { width: 64; height: auto; padding: 1 2; border: thick $warning; background: $surface; }
#dialog Button { width: 100%; margin-top: 1; }
"""


class Confirm(ModalScreen[bool]):
    DEFAULT_CSS = _CSS
    BINDINGS: ClassVar[list[BindingType]] = [Binding("y", "answer(True)", "Yes"),
                                             Binding("n,escape", "answer(False)", "No")]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Static(self.question)
            yield Button("Yes (y)", id="yes", variant="error")
            yield Button("No (n)", id="no")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class VehicleActions(ModalScreen[str | None]):
    DEFAULT_CSS = _CSS
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("h", "choose('hold')", "Hold"), Binding("l", "choose('land')", "Land"),
        Binding("t", "choose('return')", "Return"), Binding("escape", "choose(None)", "Cancel")]

    def __init__(self, vehicle: VehicleState) -> None:
        super().__init__()
        self.vehicle = vehicle

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Static(f"Vehicle {self.vehicle.sysid} ({self.vehicle.name}, "
                         f"{self.vehicle.kind}, formation {self.vehicle.formation}):")
            for action, meaning in VEHICLE_ACTIONS.items():
                key = {"hold": "h", "land": "l", "return": "t"}[action]
                yield Button(f"{action} ({key}): {meaning}", id=action)
            yield Button("cancel (escape)", id="cancel")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(None if event.button.id == "cancel" else event.button.id)

    def action_choose(self, action: str | None) -> None:
        self.dismiss(action)
