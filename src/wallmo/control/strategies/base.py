"""The interface every control strategy implements, and the values it works on."""
from __future__ import annotations

from typing import ClassVar, NamedTuple, Sequence

from ...robot.params import PAYLOAD_RANGE, RobotParams
from ...robot.state import Stateful
from ..prediction import JACOBI_DELAY
from ..primitives import Pose, Primitive


class Inputs(NamedTuple):
    """The controller's inputs for one control period: the joystick and the plant's measurements.

    ``mode`` 0-3 (hold, move, slide, lift), ``alpha`` stick deflection [-1, 1],
    ``knob`` speed knob [0, 1]; ``q`` [rad, m, rad], ``qd`` [rad/s, m/s, rad/s],
    ``tau`` applied drive efforts [N.m, N, N.m], ``sat`` the drives' saturation flags;
    ``payloads`` the payload interval [kg] the controller has identified from its
    measurements so far (:mod:`wallmo.control.payload`; PAYLOAD_RANGE until then).
    """

    mode: int
    alpha: float
    knob: float
    q: Sequence[float]
    qd: Sequence[float]
    tau: Sequence[float]
    sat: Sequence[bool]
    payloads: tuple[float, float] = PAYLOAD_RANGE


class PathStep(NamedTuple):
    """A strategy's path for one control period.

    ``lead``: 0 the joystick sets the path speed, 1-3 the joint that does;
    ``s`` [m or rad] and ``s_dot`` [m/s or rad/s] at the period's end;
    ``lead_s_dot``: the path speed the leading joint is commanded at, or None
    when it tracks the path like the others; ``k_normal`` [1/s]: the gain on
    the pose error across the path (0: only the operational-space P gains).
    """

    lead: int
    s: float
    s_dot: float
    lead_s_dot: float | None = None
    k_normal: float = 0.0


class Strategy(Stateful):
    """One control law: how the path parameter advances in one control period.

    A subclass sets ``name``, implements :meth:`path_step`, and, if it keeps
    anything between periods, declares it in ``STATE`` (see
    :mod:`wallmo.robot.state`) and clears it in :meth:`reset`.
    """

    #: The name the controller FMU and the command line use.
    name: ClassVar[str]
    #: Whether a mode change waits until the path speed is 0 (the path is braked first with the
    #: stick at rest), so that a primitive never ends while the panel still moves along it.
    rests_before_mode_change: ClassVar[bool] = False
    #: Why the law holds only at a fixed communication step, or None if it holds at any: the
    #: controller warns (:attr:`wallmo.control.controller.Controller.warning`) when the step first varies.
    fixed_step_only: ClassVar[str | None] = None

    def __init__(self, params: RobotParams, delay: int = JACOBI_DELAY):
        self.p = params
        #: the controller's exchange delay [steps] (:mod:`wallmo.control.prediction`)
        self.delay = delay

    def reset(self) -> None:
        """A new primitive starts."""

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float,
                  s_dot_stick: float, h: float, u: Inputs) -> PathStep:
        """The path at the end of one control period of h [s].

        ``prim`` and ``xe0`` are the primitive and its latched start pose,
        ``s`` and ``s_dot`` the path at the period's start, ``s_dot_stick``
        the path speed the joystick asks for (alpha * knob * s_max), ``u``
        the period's inputs.  The result must keep the path inside the safe
        workspace (:func:`wallmo.control.limits.guard_path`).
        """
        raise NotImplementedError
