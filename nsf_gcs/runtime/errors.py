"""The errors of the GCS runtime (links, vehicles, commands): every one is a `GcsRuntimeError`,
so a caller can tell a vehicle's or a link's failure from a bug of its own."""

from __future__ import annotations

__all__ = ["GcsRuntimeError"]


class GcsRuntimeError(Exception):
    """A link, a vehicle or a command did not do what was asked."""
