"""Paper-style PNG plots of a run (matplotlib, Agg backend: no display needed).

shape.png, orientation.png, position.png: each variable against its reference (Figs. 5-7);
errors.png: shape, orientation and centroid errors (Figs. 10 and 12); trajectory_3d.png: the
robots' paths with the formation triangle at a few instants (Figs. 9 and 11); safety.png, for a
run with safety tasks: what each one watches (closest pair, lowest airborne quad, distance
inside the geofence) against its limit.

On the time plots, shaded bands mark when a safety task was active (it changed the command:
one colour per task, the same in every figure) and, grey, the take-off before t = 0.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: headless, deterministic

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from nsf_gcs.mission.simulate import SimulationResult

__all__ = ["write_plots"]

_LABELS = {
    "xF": ("$x_F$", "m"), "yF": ("$y_F$", "m"), "zF": ("$z_F$", "m"),
    "pF": ("$p_F$", "m"), "qF": ("$q_F$", "m"), "betaF": (r"$\beta_F$", "rad"),
    "phiF": (r"$\phi_F$", "rad"), "thetaF": (r"$\theta_F$", "rad"), "psiF": (r"$\psi_F$", "rad"),
}
_ROWS = {n: i for i, n in enumerate(_LABELS)}
_ROBOT_COLOURS = ("tab:blue", "tab:orange", "tab:green")
_TASK_COLOURS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times of the runs of True in ``mask`` (each sample covers one step)."""
    if not mask.any():
        return []
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(float(t[a]), float(t[b - 1]) + dt) for a, b in zip(edges[::2], edges[1::2],
                                                                  strict=True)]


def _mark_phases(ax: Axes, result: SimulationResult, legend: bool = False) -> None:
    """Shade the take-off and every interval where a safety task was active."""
    if result.takeoff_s > 0.0:
        ax.axvspan(float(result.t[0]), 0.0, color="0.85", alpha=0.6, lw=0,
                   label="take-off" if legend else None)
    for k, (name, active) in enumerate(result.safety_active.items()):
        colour = _TASK_COLOURS[k % len(_TASK_COLOURS)]
        for n, (a, b) in enumerate(_intervals(result.t, active)):
            ax.axvspan(a, b, color=colour, alpha=0.15, lw=0,
                       label=f"{name} active" if legend and n == 0 else None)


def _variables_figure(result: SimulationResult, names: tuple[str, ...], title: str) -> Figure:
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.3 * len(names)), sharex=True)
    for ax, name in zip(axes, names, strict=True):
        row = _ROWS[name]
        label, unit = _LABELS[name]
        ax.plot(result.t, result.q_ref[:, row], "k--", lw=1.5, label="reference")
        ax.plot(result.t, result.q[:, row], color="tab:red", lw=1.2, label="simulated")
        _mark_phases(ax, result, legend=ax is axes[0])
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{title} - {result.mission_name}")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def _errors_figure(result: SimulationResult) -> Figure:
    groups = (
        ("Shape errors", ("pF", "qF", "betaF")),
        ("Orientation errors", ("phiF", "thetaF", "psiF")),
        ("Centroid position errors", ("xF", "yF", "zF")),
    )
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, (title, names) in zip(axes, groups, strict=True):
        for name in names:
            label, unit = _LABELS[name]
            ax.plot(result.t, result.error[:, _ROWS[name]], lw=1.2, label=f"{label} [{unit}]")
        ax.axhline(0.0, color="k", lw=0.6)
        _mark_phases(ax, result)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("error")
        ax.legend(loc="upper right", fontsize=8, ncol=3)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Control errors (reference - measured) - {result.mission_name}")
    fig.tight_layout()
    return fig


def _trajectory_figure(result: SimulationResult, snapshots: int = 6) -> Figure:
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for i in range(3):
        kind = "UGV" if result.ground[i] else "UAV"
        ax.plot(*result.x[:, i].T, color=_ROBOT_COLOURS[i], lw=1.2,
                label=f"R{i + 1} {result.robot_names[i]} ({kind})")
        ax.scatter(*result.x[0, i], color=_ROBOT_COLOURS[i], marker="o", s=20)
    centroid = result.x.mean(axis=1)
    ax.plot(*result.q_ref[:, :3].T, "k--", lw=1.0, label="centroid reference")
    ax.plot(*centroid.T, color="tab:red", lw=0.8, alpha=0.7, label="centroid")
    for k in np.linspace(0, result.t.size - 1, snapshots).astype(int):
        triangle = np.vstack([result.x[k], result.x[k, :1]])
        ax.plot(*triangle.T, color="0.3", lw=0.9)
        ax.text(*result.x[k, 0], f" t={result.t[k]:.0f}s", fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_zlim(bottom=min(0.0, float(result.x[:, :, 2].min())))
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Formation in 3D - {result.mission_name}")
    fig.tight_layout()
    return fig


def _safety_figure(result: SimulationResult) -> Figure:
    names = list(result.safety_closest)
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.4 * len(names)), sharex=True,
                             squeeze=False)
    titles = {"collision_avoidance": "closest pair or obstacle [m]",
              "altitude_floor": "lowest airborne quad [m]",
              "geofence": "closest to the geofence [m]"}
    for k, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        closest = np.where(np.isfinite(result.safety_closest[name]),
                           result.safety_closest[name], np.nan)
        colour = _TASK_COLOURS[k % len(_TASK_COLOURS)]
        ax.plot(result.t, closest, color=colour, lw=1.2, label=name)
        ax.axhline(result.safety_limit.get(name, 0.0), color="k", ls="--", lw=1.0, label="limit")
        _mark_phases(ax, result, legend=k == 0)
        ax.set_ylabel(titles.get(name, f"{name} [m]"), fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title(f"Safety tasks: watched distances (bands: active) - "
                         f"{result.mission_name}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def write_plots(result: SimulationResult, out_dir: Path) -> list[Path]:
    """Write the PNGs into ``out_dir`` (safety.png only with safety tasks) and return their
    paths."""
    figures = {
        "shape.png": _variables_figure(result, ("pF", "qF", "betaF"), "Shape variables"),
        "orientation.png": _variables_figure(
            result, ("phiF", "thetaF", "psiF"), "Orientation variables"
        ),
        "position.png": _variables_figure(result, ("xF", "yF", "zF"), "Centroid position"),
        "errors.png": _errors_figure(result),
        "trajectory_3d.png": _trajectory_figure(result),
    }
    if result.safety_closest:
        figures["safety.png"] = _safety_figure(result)
    paths = []
    for name, fig in figures.items():
        path = out_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
