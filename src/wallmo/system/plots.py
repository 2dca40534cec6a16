"""Plots in the style of the paper's Figs. 8, 9 and 11 (matplotlib, written as PNG)."""
from __future__ import annotations

import os
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..analysis import path_error, valid_rows  # noqa: E402
from ..params import DEFAULT, JOINT_EFFORT_UNITS, JOINT_UNITS  # noqa: E402

STYLE = {"nominal": "tab:red", "paper": "tab:blue", "robust": "tab:green"}


def _color(name: str, k: int) -> str:
    return STYLE.get(name, f"C{k}")


def saturating_joints(runs: Mapping[str, np.ndarray]) -> list[int]:
    """Joints (1-3) whose drive reaches its limit in any run."""
    return [i for i in (1, 2, 3) if any(np.any(r[f"sat{i}"]) for r in runs.values())]


def plot_tracking(runs: Mapping[str, np.ndarray], path: str, title: str = "") -> str:
    """Figs. 9/11: y against y_ref, the path error, and the path speed, one curve per strategy."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, (name, r) in enumerate(runs.items()):
        c = _color(name, k)
        t = r["time"]
        y_ref = np.where(valid_rows(r), r["y_ref"], np.nan)   # no reference before the 2nd step
        axes[0].plot(t, y_ref, "--", color=c, lw=1, label=f"y_ref ({name})")
        axes[0].plot(t, r["y"], "-", color=c, lw=1.5, label=f"y ({name})")
        pos, ang = path_error(r)
        axes[1].plot(t, pos * 1e3, color=c, label=f"{name}: position")
        if np.nanmax(ang, initial=0.0) > 0:
            axes[1].plot(t, ang * 1e3, ":", color=c, label=f"{name}: angle [mrad]")
        axes[2].plot(t, r["s_dot"], color=c, label=name)
    axes[0].set_ylabel("y [m]")
    axes[1].set_ylabel("path error [mm]")
    axes[1].axhline(1.5, color="k", ls="--", lw=0.8, label="1.5 mm")
    axes[2].set_ylabel("s_dot [m/s | rad/s]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_title(title or "tool y against its reference (paper Figs. 9 and 11)")
    return _save(fig, path)


def plot_joints(runs: Mapping[str, np.ndarray], path: str, title: str = "", p=DEFAULT) -> str:
    """Fig. 8: position and drive effort of each saturating joint, limits dashed."""
    joints = saturating_joints(runs) or [1, 2, 3]
    fig, axes = plt.subplots(2, len(joints), figsize=(4.5 * len(joints), 6), squeeze=False,
                             sharex=True)
    for col, i in enumerate(joints):
        ax_q, ax_t = axes[0, col], axes[1, col]
        for k, (name, r) in enumerate(runs.items()):
            c = _color(name, k)
            ax_q.plot(r["time"], r[f"q{i}"], color=c, label=name)
            ax_t.plot(r["time"], r[f"tau{i}"], color=c, label=name)
        for lim in (p.q_min[i - 1], p.q_max[i - 1]):
            ax_q.axhline(lim, color="r", ls="--", lw=0.8)
        for lim in (-p.tau_max[i - 1], p.tau_max[i - 1]):
            ax_t.axhline(lim, color="r", ls="--", lw=0.8)
        ax_q.set_ylabel(f"q{i} [{JOINT_UNITS[i - 1]}]")
        ax_t.set_ylabel(f"tau{i} [{JOINT_EFFORT_UNITS[i - 1]}]")
        ax_t.set_xlabel("time [s]")
        for ax in (ax_q, ax_t):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(title or "joints at their limits (paper Fig. 8); red dashed: Table 3 limits")
    return _save(fig, path)


def plot_compare(runs: Mapping[str, np.ndarray], path: str, title: str = "", p=DEFAULT) -> str:
    """Figs. 9 and 11 side by side: one column per strategy.

    Rows: y against y_ref; the path error (position [mm], angle [mrad]); the
    path speed s_dot; the efforts of the joints that saturate in any run, as
    a fraction of their limits (the limits at +-1, dashed).
    """
    joints = saturating_joints(runs) or [1, 2, 3]
    n = len(runs)
    fig, axes = plt.subplots(4, n, figsize=(4.2 * n, 9), sharex=True, squeeze=False)
    for col, (name, r) in enumerate(runs.items()):
        t = r["time"]
        ok = valid_rows(r)
        ax = axes[:, col]
        ax[0].plot(t, np.where(ok, r["y_ref"], np.nan), "k--", lw=1, label="y_ref")
        ax[0].plot(t, r["y"], color=_color(name, col), lw=1.5, label="y")
        pos, ang = path_error(r, p)
        ax[1].plot(t, pos * 1e3, color=_color(name, col), label="position [mm]")
        if np.nanmax(ang, initial=0.0) > 0:
            ax[1].plot(t, ang * 1e3, ":", color=_color(name, col), label="angle [mrad]")
        ax[1].axhline(1.5, color="k", ls="--", lw=0.8, label="1.5 mm")
        own = float(np.nanmax(pos, initial=0.0)) * 1e3
        ax[1].set_ylim(0, max(2.0, 1.05 * own))
        ax[1].set_title(f"max {own:.3g} mm", fontsize=8)
        ax[2].plot(t, r["s_dot"], color=_color(name, col))
        for k, i in enumerate(joints):
            ax[3].plot(t, r[f"tau{i}"] / p.tau_max[i - 1], color=f"C{k}", lw=1,
                       label=f"tau{i} / {p.tau_max[i - 1]:g} {JOINT_EFFORT_UNITS[i - 1]}")
        for lim in (-1.0, 1.0):
            ax[3].axhline(lim, color="r", ls="--", lw=0.8)
        ax[0].set_title(name)
        ax[3].set_xlabel("time [s]")
        for a in ax:
            a.grid(True, alpha=0.3)
            if a.get_legend_handles_labels()[0]:
                a.legend(fontsize=7, loc="best")
    axes[0, 0].set_ylabel("y [m]")
    axes[1, 0].set_ylabel("path error")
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
