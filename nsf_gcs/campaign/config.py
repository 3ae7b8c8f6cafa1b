"""The campaign file (TOML, validated with pydantic like the mission files).

Layout (see ``configs/campaigns/*.toml``)::

    [campaign]   name, description, missions (shipped names or paths relative to this file),
                 mode = "lockstep" | "offline", design = "grid" | "random" | "latin_hypercube",
                 cases (design points per mission; random and latin_hypercube), replicates
                 (seeds per point), seed, duration_s / transient_s (override every mission's)
    [factors]    one entry per factor varied (nsf_gcs.campaign.factors.FACTORS): a value, a
                 list of levels, or a range { min = a, max = b } (with levels = n in a grid)
    [report]     worst (how many worst cases to list), heatmaps = [["loss_rate", "latency_s"]]

Every table forbids unknown keys. Every failure is a `ConfigError` naming the file and the
field (`factors.loss_rate: 1.5 is outside loss_rate's range [0, 1] ...`): exit 2.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from nsf_gcs.campaign.factors import FACTORS, NEEDS, REQUIRES, Domain, Level
from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.library import mission_path
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.validation import problem_lines

__all__ = ["MAX_CASES", "Campaign", "CampaignFile", "campaign_from_mapping", "load_campaign"]

#: A campaign larger than this is a typo in a grid (five factors of 20 levels), not a study.
MAX_CASES = 200_000
Name = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,63}$")]
Design = Literal["grid", "random", "latin_hypercube"]
Mode = Literal["lockstep", "offline"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CampaignInfo(_Strict):
    name: Name
    description: str = ""
    missions: Annotated[list[str], Field(min_length=1, max_length=100)]
    mode: Mode = "lockstep"
    design: Design = "grid"
    cases: Annotated[int, Field(ge=1, le=MAX_CASES)] | None = None
    replicates: Annotated[int, Field(ge=1, le=10_000)] = 1
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] | None = None
    transient_s: Annotated[float, Field(ge=0.0, le=3600.0)] | None = None

    @model_validator(mode="after")
    def _cases_with_sampling(self) -> Self:
        if self.design == "grid" and self.cases is not None:
            raise ValueError('cases: a grid flies every combination of the levels; `cases` is '
                             'for design = "random" or "latin_hypercube"')
        if self.design != "grid" and self.cases is None:
            raise ValueError(f'cases: design = "{self.design}" needs the number of cases '
                             "(design points per mission)")
        if (self.duration_s is not None and self.transient_s is not None
                and self.transient_s >= self.duration_s):
            raise ValueError(f"transient_s ({self.transient_s:g}) must be below duration_s "
                             f"({self.duration_s:g}): nothing would be evaluated")
        return self


class RangeSpec(_Strict):
    min: float
    max: float
    levels: Annotated[int, Field(ge=2, le=1000)] | None = None


class ReportConfig(_Strict):
    worst: Annotated[int, Field(ge=0, le=1000)] = 10
    heatmaps: list[tuple[str, str]] = Field(default_factory=list)


class CampaignFile(_Strict):
    campaign: CampaignInfo
    # Each entry is checked against the factor catalogue by `_domains` (one message per factor
    # instead of one per member of a union of value types).
    factors: dict[str, Any] = Field(default_factory=dict)
    report: ReportConfig = Field(default_factory=ReportConfig)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: its file's settings, its missions (loaded, with the campaign's
    duration and transient applied) and each factor's domain, in `FACTORS` order."""

    source: str
    info: CampaignInfo
    missions: dict[str, Mission]  # by label (the name given in the file)
    domains: dict[str, Domain]
    report: ReportConfig

    @property
    def name(self) -> str:
        return self.info.name


#: Model names pydantic puts in an error's location where a field may be one of them.
_MODELS = ("RangeSpec",)


def _levels(spec: Any) -> list[Level]:
    values = spec if isinstance(spec, list) else [spec]
    if not values:
        raise ValueError("give at least one level")
    for value in values:
        if isinstance(value, dict | list) or not isinstance(value, int | float | str):
            raise ValueError(f"a level is a number or a string, got {value!r}")
    return values


def _domain(name: str, spec: Any, design: str) -> Domain:
    factor = FACTORS[name]
    if isinstance(spec, dict):
        try:
            span = RangeSpec.model_validate(spec)
        except ValidationError as exc:
            raise ValueError("a range is { min = a, max = b } (and levels = n in a grid): "
                             + "; ".join(problem_lines(exc, _MODELS))) from None
        if design == "grid" and span.levels is None:
            raise ValueError("a range in a grid needs `levels = n` (evenly spaced values); "
                             "or give the levels as a list")
        return Domain.of_range(factor, span.min, span.max, span.levels)
    levels = _levels(spec)
    if factor.numeric:  # 0 and 0.0 are one level (and one case identity)
        levels = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                  for v in levels]
    return Domain.of_levels(factor, levels)


def _domains(data: CampaignFile) -> dict[str, Domain]:
    errors: list[str] = []
    unknown = sorted(set(data.factors) - set(FACTORS))
    if unknown:
        errors.append(f"factors: unknown factor(s) {', '.join(unknown)} (allowed: "
                      f"{', '.join(FACTORS)})")
    domains: dict[str, Domain] = {}
    for name in FACTORS:  # the catalogue's order: columns and design axes are always the same
        if name not in data.factors:
            continue
        try:
            domains[name] = _domain(name, data.factors[name], data.campaign.design)
        except ValueError as exc:
            errors.append(f"factors.{name}: {exc}")
    for name, needed in REQUIRES.items():
        if name in domains and needed not in domains:
            errors.append(f"factors.{name}: means something only with factors.{needed}")
    for name, needed_all in NEEDS.items():
        for needed in needed_all:
            if name in domains and needed not in domains:
                errors.append(f"factors.{name}: needs factors.{needed} too")
    if data.campaign.mode == "offline":
        errors += [f"factors.{name}: acts on the emulator or the link, and mode = \"offline\" "
                   "has neither (perfect velocity tracking): fly it in lockstep"
                   for name in domains if FACTORS[name].flight_only]  # fmt: skip
    for k, pair in enumerate(data.report.heatmaps):
        for name in pair:
            if name not in domains and name != "mission":
                errors.append(f"report.heatmaps[{k}]: {name} is not a factor of this campaign")
    if errors:
        raise ValueError("\n  ".join(errors))
    return domains


def _resolve(entry: str, base: Path) -> Path:
    relative = base / entry
    return relative if relative.exists() else mission_path(entry)


def _with_overrides(mission: Mission, info: CampaignInfo) -> Mission:
    update: dict[str, Any] = {}
    if info.duration_s is not None:
        update["mission"] = mission.mission.model_copy(update={"duration_s": info.duration_s})
    if info.transient_s is not None:
        update["criteria"] = mission.criteria.model_copy(
            update={"transient_s": info.transient_s})
        if mission.flight_criteria is not None:
            update["flight_criteria"] = mission.flight_criteria.model_copy(
                update={"transient_s": info.transient_s})
    return mission.model_copy(update=update) if update else mission


def _missions(info: CampaignInfo, base: Path, source: str) -> dict[str, Mission]:
    from nsf_gcs.mission.flight import build_flight  # the reference checks, once per mission

    missions: dict[str, Mission] = {}
    for k, entry in enumerate(info.missions):
        label = Path(entry).stem
        if label in missions:
            raise ConfigError(f"{source}: campaign.missions[{k}]: {entry} is named {label} like "
                              "an earlier mission; give each mission a distinct file name")
        path = _resolve(entry, base)
        mission = load_mission(path)
        if mission.formation_entries is not None:
            raise ConfigError(f"{source}: campaign.missions[{k}]: {path} has [[formations]]; "
                              "a campaign case flies one [formation] of three vehicles")
        mission = _with_overrides(mission, info)
        transient = mission.criteria_for_flight.transient_s
        if transient >= mission.mission.duration_s:
            raise ConfigError(f"{source}: campaign.missions[{k}]: {path}: transient_s "
                              f"{transient:g} s is not below duration_s "
                              f"{mission.mission.duration_s:g} s: set campaign.transient_s")
        build_flight([mission], [str(path)])
        missions[label] = mission
    return missions


def campaign_from_mapping(data: Mapping[str, Any], source: str = "<campaign>",
                          base: Path | None = None) -> Campaign:  # fmt: skip
    """Validate parsed TOML; missions given by path are found relative to `base`."""
    try:
        parsed = CampaignFile.model_validate(dict(data))
    except ValidationError as exc:
        lines = problem_lines(exc, _MODELS)
        raise ConfigError(f"{source}: invalid campaign:\n  " + "\n  ".join(lines)) from None
    try:
        domains = _domains(parsed)
    except ValueError as exc:
        raise ConfigError(f"{source}: invalid campaign:\n  {exc}") from None
    missions = _missions(parsed.campaign, base or Path("."), source)
    return Campaign(source, parsed.campaign, missions, domains, parsed.report)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file (ConfigError naming the file and field otherwise)."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read campaign file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text ({exc.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: TOML syntax error: {exc}") from None
    return campaign_from_mapping(data, str(file), file.parent)
