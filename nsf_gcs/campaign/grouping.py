"""Groups of a campaign's rows by factor level, for the report's tables and plots: a discrete
factor by its levels (in the campaign's order), a continuous one (a range of a random or
Latin-hypercube design) by equal-width bins of its range."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from nsf_gcs.campaign.factors import Domain

__all__ = ["Group", "group_rows", "pass_rate"]

_BINS = 4


@dataclass(frozen=True)
class Group:
    label: str
    rows: list[Mapping[str, Any]]


def _label(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def group_rows(rows: Sequence[Mapping[str, Any]], name: str,
               domain: Domain | None) -> list[Group]:  # fmt: skip
    """`rows` by the level of column `name` (`domain` None: by the distinct values, e.g. the
    mission)."""
    if domain is not None and domain.continuous:
        assert domain.low is not None and domain.high is not None
        low, high = domain.low, domain.high
        width = (high - low) / _BINS
        groups = []
        for k in range(_BINS):
            a, b = low + k * width, low + (k + 1) * width
            last = k == _BINS - 1
            members = [r for r in rows if r.get(name) is not None
                       and a <= r[name] and (r[name] < b or (last and r[name] <= b))]
            groups.append(Group(f"[{a:.3g}, {b:.3g}{']' if last else ')'}", members))
        missing = [r for r in rows if r.get(name) is None]
        return groups + ([Group("n/a", missing)] if missing else [])
    order: list[Any] = list(domain.levels) if domain is not None and domain.levels else []
    for row in rows:
        if row.get(name) not in order:
            order.append(row.get(name))
    return [Group(_label(level), [r for r in rows if r.get(name) == level])
            for level in order]  # fmt: skip


def pass_rate(rows: Sequence[Mapping[str, Any]]) -> float:
    """Fraction of `rows` that passed (failed cases count as not passed); NaN for none."""
    if not rows:
        return math.nan
    return sum(bool(r.get("passed")) for r in rows) / len(rows)
