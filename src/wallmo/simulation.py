"""Reference simulation: plant, controller and joystick coupled as in the SSP, into a numpy array.

The coupling is exactly that of fmpy's SSP master (Jacobi, fixed step h):
at each communication point t_k every component's outputs are exchanged,
then every component steps from t_k to t_k + h on its inputs.  So the
controller works on the measurements at t_k, and the reference it computes
is held by the plant over [t_k+1, t_k+2].  Before the first exchange every
input is 0.0, as under fmpy.

This is the oracle the co-simulation results are checked against.
"""
from __future__ import annotations

from itertools import accumulate
from typing import Any, Sequence

import numpy as np

from .control.controller import Controller, Inputs
from .control.strategies import Strategy
from .operation.scenarios import Scenario, get
from .robot.plant import Plant
from .signals import BOOL_FIELDS, FIELDS, INT_FIELDS

#: numpy dtype of a result: one field per :data:`FIELDS`.
DTYPE = np.dtype([(f, np.int32 if f in INT_FIELDS else np.bool_ if f in BOOL_FIELDS
                   else np.float64) for f in FIELDS])


def simulate(scenario: str | Scenario = "lift", strategy: str | int = "nominal",
             **params: Any) -> np.ndarray:
    """Run a scenario; return a structured array with the fields of :data:`FIELDS`.

    Args:
        scenario: a name of :data:`wallmo.operation.scenarios.BUILDERS` or a Scenario.
        strategy: a name or FMU id of :data:`wallmo.control.controller.STRATEGY_IDS`
            ("nominal" 0, "paper" 1, "robust" 2).
        params: scenario parameters, e.g. ``q0`` [rad, m, rad], ``payload``
            [kg], ``s_max`` (the primitive's s_max [m/s or rad/s]), ``step``
            (control period [s]), ``stop_time`` [s], ``h_int`` (plant
            internal step [s]) and the joystick profile's own (``ramp``,
            ``alpha``, ``knob``, ...).

    Row k holds every signal at t_k = k * step (row 0: the initial values).
    """
    sc = get(scenario, **params) if isinstance(scenario, str) else scenario
    if params and not isinstance(scenario, str):
        raise ValueError("pass parameters with a scenario name, or change the Scenario itself")
    return simulate_scenario(sc, strategy)


def simulate_scenario(sc: Scenario, strategy: str | int | Strategy = "nominal",
                      steps: Sequence[float] | None = None, **controller: Any) -> np.ndarray:
    """Simulate a Scenario object (see :func:`simulate`); ``strategy`` as :func:`simulate` takes it
    or a Strategy object; ``steps``: the communication steps [s] one after the other, as a master
    that varies its step takes them (None: ``sc.step`` to ``sc.stop_time``); ``controller``:
    further keywords of :class:`wallmo.control.controller.Controller` (e.g. ``delay``)."""
    if steps is None:
        h = sc.step
        n = int(round(sc.stop_time / h))
        hs = [h] * n
        times = [k * h for k in range(n + 1)]
    else:
        hs = [float(v) for v in steps]
        n = len(hs)
        times = [0.0, *accumulate(hs)]
    plant = Plant(sc.q0, payload=sc.payload, h_int=sc.h_int, setpoint=sc.setpoint_mode)
    ctrl = Controller(strategy, s_max=sc.s_max, setpoint_mode=sc.setpoint_mode, **controller)
    out = np.zeros(n + 1, DTYPE)
    rows: list[tuple] = []          # written into out a block at a time (numpy's per-field
    stick = sc.stick()              # assignment costs more than the row itself)
    joy = stick.start(0.0)
    zeros = (0.0, 0.0, 0.0)
    for k in range(n + 1):
        t = times[k]
        rows.append(_row(t, plant, ctrl, joy))
        if len(rows) == _BLOCK:
            out[k + 1 - _BLOCK:k + 1] = np.array(rows, DTYPE)
            rows.clear()
        if k == n:
            break
        h = hs[k]
        if k == 0:   # fmpy: every input is 0.0 before the first exchange
            u_ctrl = Inputs(0, 0.0, 0.0, zeros, zeros, zeros, (False,) * 3)
        else:
            sat = plant.sat
            u_ctrl = Inputs(joy[0], joy[1], joy[2], plant.q, plant.qd, plant.tau,
                            (bool(sat[0]), bool(sat[1]), bool(sat[2])))
        u_plant = ctrl.qd_ref
        u_joy = zeros if k == 0 else plant.pose
        ctrl.step(t, h, u_ctrl)
        plant.step(u_plant, h)
        joy = stick.step(t, h, u_joy)
    if rows:
        out[n + 1 - len(rows):] = np.array(rows, DTYPE)
    return out


#: Rows of a result converted to numpy at a time.
_BLOCK = 4096


def _row(t, plant: Plant, ctrl: Controller, joy) -> tuple:
    """One result row, the values in the order of :data:`FIELDS`."""
    q, qd, tau, sat, stop, pose = plant.q, plant.qd, plant.tau, plant.sat, plant.stop, plant.pose
    return (t, q[0], q[1], q[2], qd[0], qd[1], qd[2], tau[0], tau[1], tau[2],
            bool(sat[0]), bool(sat[1]), bool(sat[2]), stop[0], stop[1], stop[2],
            pose[0], pose[1], pose[2], ctrl.x_ref, ctrl.y_ref, ctrl.theta_ref,
            ctrl.s, ctrl.s_dot, ctrl.lead, joy[0], joy[1], joy[2])
