"""Plots in the style of the paper's Figs. 8, 9 and 11 (matplotlib, written as PNG)."""
from __future__ import annotations

import math
import os
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import LogFormatterSciNotation  # noqa: E402

from ...analysis import max_error, path_error, valid_rows  # noqa: E402
from ...robot.params import DEFAULT, JOINT_EFFORT_UNITS, JOINT_UNITS  # noqa: E402
from ...operation.scenarios import POSITION_TOLERANCE  # noqa: E402

STYLE = {"nominal": "tab:red", "paper": "tab:blue", "robust": "tab:green"}


def _color(name: str, k: int) -> str:
    return STYLE.get(name, f"C{k}")


def saturating_joints(runs: Mapping[str, np.ndarray]) -> list[int]:
    """Joints (1-3) whose drive reaches its limit in any run."""
    return [i for i in (1, 2, 3) if any(np.any(r[f"sat{i}"]) for r in runs.values())]


#: The path tolerance drawn on the position error axes [mm].
TOLERANCE_MM = POSITION_TOLERANCE * 1e3
#: Lowest error shown on the log axes: position [mm], angle [mrad].
ERROR_FLOOR = 1e-4


def _reference(r: np.ndarray, name: str) -> np.ndarray:
    """The controller's reference ``name``, NaN before its first one (there it is 0.0, not a pose)."""
    return np.where(valid_rows(r), r[name], np.nan)


#: Decades an axis may span with its minor ticks labelled: a subset (2, 5) up to the first,
#: every one up to the second (matplotlib's defaults).  A log axis over less than a decade
#: (100-245 mrad) may hold no power of ten, and so no major tick label at all.
MINOR_LABEL_DECADES = (1.0, 0.4)


def _log_axis(ax) -> None:
    """A log y axis whose minor ticks are labelled where it spans at most a decade, and only
    its decades where it spans more (minor labels would crowd it)."""
    ax.set_yscale("log")
    ax.yaxis.set_minor_formatter(LogFormatterSciNotation(labelOnlyBase=False,
                                                         minor_thresholds=MINOR_LABEL_DECADES))


def _error_axis(ax, unit: str, tolerance: float | None = None) -> None:
    """A log axis for an error that may span orders of magnitude, with the tolerance dashed."""
    _log_axis(ax)
    if tolerance is not None:
        ax.axhline(tolerance, color="k", ls="--", lw=0.8, label=f"tolerance {tolerance:g} {unit}")
    lo, hi = ax.get_ylim()
    ax.set_ylim(max(lo, ERROR_FLOOR), max(hi, 2 * (tolerance or 0)))


def _largest(err: np.ndarray, r: np.ndarray, unit: str) -> str:
    """"max 1.23 mm" of a path error column [m or rad] of ``r`` shown in milli-``unit``, or "no
    reference reported" for a controller that outputs none."""
    m = max_error(err, r)
    return "no reference reported" if math.isnan(m) else f"max {m * 1e3:.3g} {unit}"


def _positive(v: np.ndarray) -> np.ndarray:
    """``v`` with zeros as NaN: a log axis cannot draw 0 (no error at all)."""
    return np.where(v > 0, v, np.nan)


def plot_tracking(runs: Mapping[str, np.ndarray], path: str, title: str = "") -> str:
    """Figs. 9/11: x, y and theta against their references, the position error [mm] and the
    angle error [mrad] on log axes (the 1.5 mm tolerance dashed), and the path speed; one
    colour per strategy."""
    fig, axes = plt.subplots(6, 1, figsize=(8, 13), sharex=True)
    for k, (name, r) in enumerate(runs.items()):
        c = _color(name, k)
        t = r["time"]
        for ax, f, unit in zip(axes[:3], ("x", "y", "theta"), ("m", "m", "rad")):
            ax.plot(t, _reference(r, f"{f}_ref"), "--", color="k" if len(runs) == 1 else c, lw=1,
                    label=f"{f}_ref ({name})")
            ax.plot(t, r[f], "-", color=c, lw=1.5, alpha=0.8, label=f"{f} ({name})")
            ax.set_ylabel(f"{f} [{unit}]")
        pos, ang = path_error(r)
        axes[3].plot(t, _positive(pos * 1e3), color=c, label=f"{name}: {_largest(pos, r, 'mm')}")
        axes[4].plot(t, _positive(ang * 1e3), color=c, label=f"{name}: {_largest(ang, r, 'mrad')}")
        axes[5].plot(t, r["s_dot"], color=c, label=name)
    axes[3].set_ylabel("position error [mm]")
    _error_axis(axes[3], "mm", TOLERANCE_MM)
    axes[4].set_ylabel("angle error [mrad]")
    _error_axis(axes[4], "mrad")
    axes[5].set_ylabel("s_dot [m/s | rad/s]")
    axes[5].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3, which="both" if ax.get_yscale() == "log" else "major")
        ax.legend(fontsize=7, loc="best")
    axes[0].set_title(title or "tool pose against its reference (paper Figs. 9 and 11)")
    return _save(fig, path)


def plot_joints(runs: Mapping[str, np.ndarray], path: str, title: str = "", p=DEFAULT) -> str:
    """Fig. 8: position and drive effort of each joint, its range and effort limit dashed; each
    column's title says how long its drive spends at the limit."""
    fig, axes = plt.subplots(2, 3, figsize=(13.5, 6), squeeze=False, sharex=True)
    for col, i in enumerate((1, 2, 3)):
        ax_q, ax_t = axes[0, col], axes[1, col]
        at_limit = []
        for k, (name, r) in enumerate(runs.items()):
            c = _color(name, k)
            ax_q.plot(r["time"], r[f"q{i}"], color=c, label=name)
            ax_t.plot(r["time"], r[f"tau{i}"], color=c, label=name)
            h = float(r["time"][1] - r["time"][0]) if len(r) > 1 else 0.0
            at_limit.append(f"{name} {np.count_nonzero(r[f'sat{i}']) * h:.3g} s")
        for lim in (p.q_min[i - 1], p.q_max[i - 1]):
            ax_q.axhline(lim, color="r", ls="--", lw=0.8)
        for lim in (-p.tau_max[i - 1], p.tau_max[i - 1]):
            ax_t.axhline(lim, color="r", ls="--", lw=0.8)
        saturates = i in saturating_joints(runs)
        ax_q.set_title(f"joint {i}: " + ("time at its limit: " + ", ".join(at_limit) if saturates
                                          else "never at its limit"), fontsize=9)
        ax_q.set_ylabel(f"q{i} [{JOINT_UNITS[i - 1]}]")
        ax_t.set_ylabel(f"tau{i} [{JOINT_EFFORT_UNITS[i - 1]}]")
        ax_t.set_xlabel("time [s]")
        for ax in (ax_q, ax_t):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle((title + ": " if title else "") + "joint positions and efforts (paper Fig. 8); "
                 "red dashed: Table 3 ranges and limits")
    return _save(fig, path)


def plot_compare(runs: Mapping[str, np.ndarray], path: str, title: str = "", p=DEFAULT) -> str:
    """Figs. 9 and 11 side by side: one column per strategy, one y-scale per row.

    Rows: y against y_ref; the position error [mm] on a log axis (1.5 mm dashed); the
    path speed s_dot; the efforts of the joints that saturate in any run, as a fraction of
    their limits (the limits at +-1, dashed).
    """
    joints = saturating_joints(runs) or [1, 2, 3]
    n = len(runs)
    fig, axes = plt.subplots(4, n, figsize=(4.2 * n, 9), sharex=True, sharey="row", squeeze=False)
    for col, (name, r) in enumerate(runs.items()):
        t = r["time"]
        c = _color(name, col)
        ax = axes[:, col]
        ax[0].plot(t, _reference(r, "y_ref"), "k--", lw=1, label="y_ref")
        ax[0].plot(t, r["y"], color=c, lw=1.5, label="y")
        pos, ang = path_error(r, p)
        ax[1].plot(t, _positive(pos * 1e3), color=c, label="position [mm]")
        ax[1].axhline(TOLERANCE_MM, color="k", ls="--", lw=0.8, label=f"{TOLERANCE_MM:g} mm")
        ax[1].set_title(", ".join(dict.fromkeys((_largest(pos, r, "mm"), _largest(ang, r, "mrad")))), fontsize=8)
        ax[2].plot(t, r["s_dot"], color=c)
        for k, i in enumerate(joints):
            ax[3].plot(t, r[f"tau{i}"] / p.tau_max[i - 1], color=f"C{k}", lw=1,
                       label=f"tau{i} / {p.tau_max[i - 1]:g} {JOINT_EFFORT_UNITS[i - 1]}")
        for lim in (-1.0, 1.0):
            ax[3].axhline(lim, color="r", ls="--", lw=0.8)
        ax[0].set_title(name)
        ax[3].set_xlabel("time [s]")
    _log_axis(axes[1, 0])
    lo, hi = axes[1, 0].get_ylim()
    axes[1, 0].set_ylim(max(lo, ERROR_FLOOR), max(hi, 2 * TOLERANCE_MM))
    for a in axes.flat:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="best")
    axes[0, 0].set_ylabel("y [m]")
    axes[1, 0].set_ylabel("position error [mm]")
    axes[2, 0].set_ylabel("s_dot [m/s | rad/s]")
    axes[3, 0].set_ylabel("effort / limit")
    fig.suptitle(title or "strategies side by side (paper Figs. 9 and 11)")
    return _save(fig, path)


def _save(fig, path: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def plot_operator(runs: Mapping[str, np.ndarray], targets: Mapping[str, float], path: str,
                  title: str = "") -> str:
    """The operator in the loop: the stick (alpha, with the mode as a step line), the panel
    top's x and y and the panel angle theta against the task's targets (rail_x, seat_y,
    vertical) and the tolerance band (1.5 mm, 1 mrad), over time; one colour per run."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    tol_m, tol_rad = TOLERANCE_MM * 1e-3, 1e-3
    for k, (name, r) in enumerate(runs.items()):
        c = _color(name, k)
        t = r["time"]
        axes[0].plot(t, r["alpha"], color=c, label=f"{name}: alpha")
        axes[0].step(t, r["mode"] / 3.0, color=c, ls=":", lw=0.8, where="post",
                     label=f"{name}: mode / 3")
        axes[1].plot(t, (r["x"] - targets["rail_x"]) * 1e3, color=c, label=name)
        axes[2].plot(t, (r["y"] - targets["seat_y"]) * 1e3, color=c, label=name)
        axes[3].plot(t, r["theta"] * 1e3, color=c, label=name)
    labels = ("stick alpha [-], mode/3 (1 Move, 2 Slide, 3 Lift, 0 hold)",
              "x - rail_x [mm]", "y - seat_y [mm]", "theta [mrad] (target 0: vertical)")
    for ax, label, band in zip(axes, labels, (None, TOLERANCE_MM, TOLERANCE_MM, tol_rad * 1e3)):
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if band is not None:
            ax.axhline(0.0, color="k", lw=0.8)
            ax.axhspan(-band, band, color="k", alpha=0.1, label=f"target +/- {band:g}")
            ax.set_yscale("symlog", linthresh=band)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "operator in the loop")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return os.fspath(path)
