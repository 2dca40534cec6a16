"""The four plots as a person reads them: what each axis shows and on what scale."""
from __future__ import annotations

import math

import numpy as np
import pytest

import wallmo
from wallmo.system.presentation import plots
from wallmo.system.studies import sweep


@pytest.fixture(scope="module")
def lift():
    return {s: wallmo.simulate("lift", s, stop_time=0.1) for s in ("nominal", "robust")}


@pytest.fixture()
def figures(monkeypatch):
    """The figures the plot functions make, kept instead of written."""
    kept = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: kept.append(fig) or path)
    return kept


def test_tracking_shows_x_y_theta_and_errors_on_their_own_axes(lift, figures):
    plots.plot_tracking({"nominal": lift["nominal"]}, "t.png")
    axes = {ax.get_ylabel(): ax for ax in figures[0].axes}
    assert {"x [m]", "y [m]", "theta [rad]", "position error [mm]", "angle error [mrad]"} <= set(axes)
    for name in ("x", "y", "theta"):      # the coordinate and its reference
        labels = [line.get_label() for line in axes[f"{name} [m]" if name != "theta" else "theta [rad]"].lines]
        assert f"{name} (nominal)" in labels and f"{name}_ref (nominal)" in labels
    pos = axes["position error [mm]"]
    assert pos.get_yscale() == "log"                          # 0.04 mm and 1.5 mm both readable
    assert pos.get_ylim()[0] <= 1e-3 and pos.get_ylim()[1] >= 1.5
    assert any("tolerance 1.5 mm" == line.get_label() for line in pos.lines)
    assert not any("angle" in line.get_label() for line in pos.lines)   # no mrad on the mm axis


def test_joints_title_says_what_saturates(lift, figures):
    held = wallmo.simulate("hold", "nominal", stop_time=0.05)
    plots.plot_joints({"nominal": held}, "j.png", "hold (nominal)")
    fig = figures[0]
    assert "at their limits" not in fig._suptitle.get_text()
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [f"joint {i}: never at its limit" for i in (1, 2, 3)]
    plots.plot_joints(lift, "j.png", "lift")
    titles = [ax.get_title() for ax in figures[1].axes if ax.get_title()]
    assert titles[0].startswith("joint 1: time at its limit: nominal ")


def test_compare_has_one_y_scale_per_row(lift, figures):
    plots.plot_compare(lift, "c.png")
    axes = np.array(figures[0].axes).reshape(4, 2)
    for row in axes:
        assert row[0].get_ylim() == row[1].get_ylim()
    assert axes[1, 0].get_yscale() == "log"


def test_sweep_plot_marks_scenarios_and_shows_cases_that_never_reach(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    rows = [{"scenario": sc, "strategy": st, "payload": m, "step": 1e-3, "status": "ok",
             "max_path_error_mm": 1.0 + m / 100, "wall_s": 0.5,
             "lift_time_0.3m_s": math.inf if (st == "robust" and m > 50) else 0.2 + m / 1000}
            for sc in ("lift", "move") for st in ("nominal", "robust") for m in (40.0, 90.0)]
    sweep.plot_summary(rows, tmp_path / "s.png")
    error_ax, time_ax = kept[0].axes[:2]
    markers = {line.get_label(): line.get_marker() for line in error_ax.lines}
    assert markers["lift nominal h=1 ms"] != markers["move nominal h=1 ms"]
    never = [line for line in time_ax.lines if line.get_marker() and line.get_mfc() == "none"]
    assert len(never) == 2                      # robust at 90 kg in lift and in move
    assert "never reaches 0.3 m (top edge)" in [line.get_label() for line in never]


def test_sweep_plot_title_counts_every_case_and_the_failed_ones(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    rows = [{"scenario": "lift", "strategy": "robust", "payload": m, "step": 1e-3, "status": status,
             "max_path_error_mm": 1.0, "wall_s": 0.5, "lift_time_0.3m_s": 0.25}
            for m, status in ((40.0, "ok"), (90.0, "ok"), (110.0, "failed"), (130.0, "failed"))]
    sweep.plot_summary(rows, tmp_path / "s.png", "wallmo sweep")
    assert kept[0]._suptitle.get_text() == "wallmo sweep: 4 cases, 2 failed"


@pytest.mark.parametrize("lo, hi", [(100.0, 245.0), (0.2, 0.9), (3.0, 60.0)])
def test_a_log_error_axis_over_less_than_two_decades_has_tick_labels(lo, hi):
    """At least two labelled ticks inside the axis, also where it holds no power of ten."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [lo, hi])
    plots._error_axis(ax, "mrad")
    fig.canvas.draw()
    y0, y1 = ax.get_ylim()
    labelled = [t.get_loc() for t in ax.yaxis.get_major_ticks() + ax.yaxis.get_minor_ticks()
                if t.label1.get_visible() and t.label1.get_text() and y0 <= t.get_loc() <= y1]
    plt.close(fig)
    assert len(labelled) >= 2, (lo, hi, labelled)
