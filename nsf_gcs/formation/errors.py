"""The formation core's one base error: every refusal of the pure math is a `FormationError`
(and a ValueError: what was given cannot be computed with, or flown)."""

from __future__ import annotations

__all__ = ["FormationError"]


class FormationError(ValueError):
    """A reference, an expression or a configuration the formation math refuses."""
