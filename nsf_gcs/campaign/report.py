"""The campaign's report: ``report.md`` (Markdown) and PNGs in ``report/`` (matplotlib, Agg).

* the overview: cases, finished, failed, pass rate, wall time;
* per factor varied (and per mission when there are several): pass rate per level, with a
  column per mission, and box plots of the outcomes per level (RMS errors of the three groups,
  log scale; closest approach);
* heatmaps of the pass rate over two factors (``[report] heatmaps``);
* the worst cases (by exit code, then the worst RMS over its limit) with the command that
  replays each one alone, and the failed cases.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from nsf_gcs.campaign.config import Campaign
from nsf_gcs.campaign.grouping import Group, group_rows, pass_rate
from nsf_gcs.campaign.progress import format_duration

__all__ = ["BOX_METRICS", "write_report"]

Row = Mapping[str, Any]
#: What the box plots show, with their axis labels and whether on a log scale.
BOX_METRICS = (("rms_centroid_m", "RMS centroid error [m]", True),
               ("rms_shape_m", "RMS shape error [m]", True),
               ("rms_angles_rad", "RMS angle error [rad]", True),
               ("min_separation_m", "closest approach [m]", False))  # fmt: skip


def _percent(value: float) -> str:
    return "-" if math.isnan(value) else f"{100.0 * value:.0f}%"


def _median(rows: Sequence[Row], column: str) -> str:
    values = sorted(r[column] for r in rows if r.get(column) is not None)
    if not values:
        return "-"
    n = len(values)
    mid = values[n // 2] if n % 2 else 0.5 * (values[n // 2 - 1] + values[n // 2])
    return f"{mid:.3g}"


def _varied(campaign: Campaign, rows: Sequence[Row]) -> list[str]:
    names = [n for n, d in campaign.domains.items() if d.varied]
    if len({r["mission"] for r in rows}) > 1:
        names.insert(0, "mission")
    return names


def _groups(campaign: Campaign, rows: Sequence[Row], name: str) -> list[Group]:
    return group_rows(rows, name, campaign.domains.get(name))


def _pass_table(campaign: Campaign, rows: Sequence[Row], name: str) -> list[str]:
    missions = list(campaign.missions) if name != "mission" and len(campaign.missions) > 1 else []
    head = ["level", "cases", "pass rate", *[f"pass {m}" for m in missions],
            "median RMS centroid [m]", "median closest approach [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for group in _groups(campaign, rows, name):
        per_mission = [_percent(pass_rate([r for r in group.rows if r["mission"] == m]))
                       for m in missions]  # fmt: skip
        cells = [group.label, str(len(group.rows)), _percent(pass_rate(group.rows)),
                 *per_mission, _median(group.rows, "rms_centroid_m"),
                 _median(group.rows, "min_separation_m")]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _box_plot(campaign: Campaign, rows: Sequence[Row], name: str, path: Path) -> None:
    plt = _plt()
    groups = _groups(campaign, rows, name)
    fig, axes = plt.subplots(1, len(BOX_METRICS), figsize=(4.0 * len(BOX_METRICS), 3.6))
    for ax, (column, label, log) in zip(axes, BOX_METRICS, strict=True):
        data = [[r[column] for r in g.rows if r.get(column) is not None
                 and (not log or r[column] > 0.0)] for g in groups]  # fmt: skip
        positions = [k for k, d in enumerate(data) if d]
        if positions:
            ax.boxplot([data[k] for k in positions], positions=positions, widths=0.6)
        ax.set_xticks(range(len(groups)), [g.label for g in groups], rotation=30, ha="right")
        ax.set_xlim(-0.5, len(groups) - 0.5)  # a level with no tracked case keeps its place
        if log and positions:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xlabel(name)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{campaign.name}: outcomes per level of {name}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _pass_plot(campaign: Campaign, rows: Sequence[Row], names: Sequence[str],
               path: Path) -> None:  # fmt: skip
    plt = _plt()
    columns = min(3, len(names))
    lines = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(4.5 * columns, 3.2 * lines),
                             squeeze=False)  # fmt: skip
    for ax, name in zip(axes.flat, names, strict=False):
        groups = _groups(campaign, rows, name)
        rates = [pass_rate(g.rows) for g in groups]
        ax.bar(range(len(groups)), [0.0 if math.isnan(v) else 100.0 * v for v in rates])
        ax.set_xticks(range(len(groups)), [g.label for g in groups], rotation=30, ha="right")
        ax.set_ylim(0.0, 100.0)
        ax.set_ylabel("pass rate [%]")
        ax.set_xlabel(name)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle(f"{campaign.name}: pass rate per factor level")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _heatmap(campaign: Campaign, rows: Sequence[Row], pair: tuple[str, str],
             path: Path) -> list[str]:  # fmt: skip
    plt = _plt()
    first, second = pair
    rows_of = _groups(campaign, rows, first)
    cols_of = _groups(campaign, rows, second)
    members = [{id(r) for r in h.rows} for h in cols_of]
    grid = [[pass_rate([r for r in g.rows if id(r) in ids]) for ids in members]
            for g in rows_of]  # fmt: skip
    fig, ax = plt.subplots(figsize=(1.2 * len(cols_of) + 2.5, 0.7 * len(rows_of) + 1.8))
    image = ax.imshow([[100.0 * v if not math.isnan(v) else math.nan for v in line]
                       for line in grid], vmin=0.0, vmax=100.0, cmap="RdYlGn", aspect="auto")
    for i, line in enumerate(grid):
        for j, v in enumerate(line):
            ax.text(j, i, _percent(v), ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(cols_of)), [h.label for h in cols_of], rotation=30, ha="right")
    ax.set_yticks(range(len(rows_of)), [g.label for g in rows_of])
    ax.set_xlabel(second)
    ax.set_ylabel(first)
    fig.colorbar(image, ax=ax, label="pass rate [%]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    head = [f"{first} \\ {second}", *[h.label for h in cols_of]]
    table = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    table += ["| " + " | ".join([g.label, *map(_percent, line)]) + " |"
              for g, line in zip(rows_of, grid, strict=True)]  # fmt: skip
    return table


def _badness(row: Row) -> tuple[int, float]:
    # Failed to run, then refused / vehicle failure / outside criteria, then by how far out.
    severity = {None: 5, 3: 4, 2: 3, 4: 2, 1: 1, 0: 0}.get(row.get("exit_code"), 5)
    ratio = row.get("worst_rms_ratio")
    return severity, math.inf if ratio is None else float(ratio)


def _worst(campaign: Campaign, rows: Sequence[Row], count: int,
           replay: Callable[[str], str]) -> list[str]:  # fmt: skip
    ranked = sorted(rows, key=_badness, reverse=True)[:count]
    varied = [n for n, d in campaign.domains.items() if d.varied]
    lines: list[str] = []
    for rank, row in enumerate(ranked, start=1):
        factors = ", ".join(f"{n} = {row.get(n)}" for n in varied)
        ratio = row.get("worst_rms_ratio")
        lines += [f"{rank}. `{row['case_id']}` {row['mission']} (seed {row['seed']}"
                  + (f"; {factors}" if factors else "") + "): exit "
                  + f"{row.get('exit_code', 'none')}, {row.get('exit_reason', '')}"
                  + (f"; worst RMS / limit {ratio:.2f}" if ratio is not None else ""),
                  f"   `{replay(row['case_id'])}`"]
    return lines


def write_report(campaign: Campaign, rows: Sequence[Row], out_dir: Path, *,
                 replay: Callable[[str], str], total: int, flown_now: int,
                 wall_s: float | None) -> Path:  # fmt: skip
    """Write report.md and its PNGs for `rows` (the table); returns report.md's path."""
    figures = out_dir / "report"
    figures.mkdir(parents=True, exist_ok=True)
    done = [r for r in rows if r.get("status") == "done"]
    failed = [r for r in rows if r.get("status") == "failed"]
    info = campaign.info
    lines = [f"# Campaign {campaign.name}", ""]
    if info.description:
        lines += [info.description, ""]
    lines += [f"- file: `{campaign.source}`; mode {info.mode}, design {info.design}"
              + (f" ({info.cases} points per mission)" if info.cases else "")
              + f", {info.replicates} replicate(s), campaign seed {info.seed}",
              f"- missions: {', '.join(campaign.missions)}",
              f"- cases: {total}; finished {len(done)}, failed {len(failed)}, not run "
              f"{total - len(done) - len(failed)}",
              f"- passed: {sum(bool(r.get('passed')) for r in done)} of {len(done)} finished "
              f"({_percent(pass_rate(done))})"]
    if wall_s is not None and flown_now:
        lines.append(f"- this run: {flown_now} cases in {format_duration(wall_s)} "
                     f"({60.0 * flown_now / wall_s:.1f} cases/min)")
    lines.append("")
    names = _varied(campaign, rows)
    if names and done:
        _pass_plot(campaign, rows, names, figures / "pass_rate.png")
        lines += ["## Pass rate per factor level", "", "![pass rate](report/pass_rate.png)", ""]
        for name in names:
            lines += [f"### {name}", "", *_pass_table(campaign, rows, name), ""]
        lines += ["## Outcome distributions", ""]
        for name in names:
            _box_plot(campaign, done, name, figures / f"box_{name}.png")
            lines += [f"![{name}](report/box_{name}.png)", ""]
    if campaign.report.heatmaps and done:
        lines += ["## Pass rate over two factors", ""]
        for first, second in campaign.report.heatmaps:
            png = f"heatmap_{first}_{second}.png"
            lines += _heatmap(campaign, rows, (first, second), figures / png)
            lines += ["", f"![{first} x {second}](report/{png})", ""]
    if campaign.report.worst and rows:
        lines += ["## Worst cases", "", "Each replays alone, with its plots and logs:", ""]
        lines += [*_worst(campaign, rows, campaign.report.worst, replay), ""]
    if failed:
        lines += ["## Failed cases (not run; a re-run tries them again)", ""]
        lines += [f"- `{r['case_id']}`: {r['exit_reason']} ({r['attempts']} attempts)"
                  for r in failed]  # fmt: skip
        lines.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
