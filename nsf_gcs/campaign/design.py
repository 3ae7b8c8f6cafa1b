"""Design points: which combinations of factor values a campaign flies (per mission).

* ``grid``: every combination of the levels (the product, in factor order);
* ``random``: `cases` points, each factor drawn on its own (levels equally likely, ranges
  uniform) from a generator seeded by the campaign seed, the point's number and the factor: point
  k is the same point when `cases` grows and when another factor is added;
* ``latin_hypercube``: `cases` points; each factor's [0, 1) is cut into `cases` strata, one
  point in each, the strata of different factors paired at random (seeded per factor): every
  factor is covered evenly with few cases, and levels of a discrete factor come up equally often.

A point is a dict of factor name to value, in the factors' order.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Mapping

import numpy as np

from nsf_gcs.campaign.factors import Domain, Level

__all__ = ["Point", "design_points", "stable_int"]

Point = dict[str, Level | None]  # None: the value does not apply to this case


def stable_int(*parts: object, bits: int = 63) -> int:
    """A number from `parts` that is the same in every process and Python version (unlike
    `hash`): seeds and streams of the campaign."""
    digest = hashlib.sha256("\x1f".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:8], "big") >> (64 - bits)


def _grid(domains: Mapping[str, Domain]) -> list[Point]:
    names = list(domains)
    levels = []
    for name in names:
        levels_of = domains[name].levels
        if levels_of is None:  # the config refuses it; a bug if it gets here
            raise ValueError(f"{name}: a grid needs levels, not a range")
        levels.append(levels_of)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*levels)]


def _random(domains: Mapping[str, Domain], cases: int, seed: int) -> list[Point]:
    points: list[Point] = []
    for k in range(cases):
        point: Point = {}
        for name, domain in domains.items():
            u = np.random.default_rng(stable_int(seed, "random", k, name)).random()
            point[name] = domain.at(float(u))
        points.append(point)
    return points


def _latin_hypercube(domains: Mapping[str, Domain], cases: int, seed: int) -> list[Point]:
    columns: dict[str, list[Level]] = {}
    for name, domain in domains.items():
        rng = np.random.default_rng(stable_int(seed, "latin_hypercube", cases, name))
        strata = rng.permutation(cases)
        u = (strata + rng.random(cases)) / cases
        if not domain.continuous:
            # Discrete levels: the stratum's own quantile decides, so each level gets
            # cases / levels points whatever the jitter.
            u = (strata + 0.5) / cases
        columns[name] = [domain.at(float(v)) for v in u]
    return [{name: columns[name][k] for name in domains} for k in range(cases)]


def design_points(domains: Mapping[str, Domain], design: str, cases: int | None,
                  seed: int) -> list[Point]:  # fmt: skip
    """The campaign's points (see the module docstring); no factor gives one empty point."""
    if design == "grid":
        return _grid(domains)
    if cases is None:
        raise ValueError(f"design {design!r} needs a number of cases")
    if design == "random":
        return _random(domains, cases, seed)
    if design == "latin_hypercube":
        return _latin_hypercube(domains, cases, seed)
    raise ValueError(f"unknown design {design!r}")
