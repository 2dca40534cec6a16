"""An operator in the loop: a person who watches the panel and works the joystick.

The install of Fig. 5 is three primitives, each moving one coordinate of the
tool pose to its target while the path keeps the others: Move takes x to the
top rail's ``rail_x``, Slide takes theta to 0 (vertical, into the top rail),
Lift takes y to ``seat_y`` (the bottom seated).  Along each primitive's path
that coordinate moves at the path speed (d x/ds = 1, d theta/ds = 1,
d y/ds = 1), so the stick deflection alpha asks for alpha * s_max of it.

The operator modelled here is a skilled one:

* **reaction delay**: at time t they act on the pose they saw at t - delay
  (:data:`REACTION_DELAY`, 0.2 s); before the first pose they saw, the panel
  rested at its start pose, so that is what they saw then;
* **what they did meanwhile**: they know what their hand did with the stick
  since then (an internal model: alpha times the stick's full-scale speed
  s_max, the speed setting they work with), so they expect the panel to
  have moved on by that much.  Where the drives cannot follow the stick the
  panel is behind what they expect, and they see that one delay later and
  push again;
* **easing off**: the speed they ask for is the one from which they can
  still stop at the target braking at :data:`BRAKING` (their feel for the
  arm, the same at every payload), and near the target proportional to the
  remaining distance (:data:`GAIN`), never more than full stick;
* **moving on**: when the pose they see and the one they expect are both
  within :data:`TOLERANCE` of the target, they let the stick go and, once it
  is at rest (alpha = 0), select the next primitive; after Lift, mode 0;
* **the hand**: the stick never changes faster than
  :data:`wallmo.operation.joystick.ALPHA_RATE_MAX` per second, and the mode changes
  only while alpha = 0 (as a profile must, :mod:`wallmo.operation.joystick`).

The operator acts only on poses observed at the end of a communication step
after its first: a master's inputs before the first exchange are no pose
(fmpy starts every connector at 0.0).

Units: pose (x [m], y [m], theta [rad]); times [s]; s_max (Move m/s, Slide
rad/s, Lift m/s).  Standard library only (an FMU runs it).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Sequence

from .joystick import ALPHA_RATE_MAX

#: Default reaction delay of the operator [s].
REACTION_DELAY = 0.2
#: Largest reaction delay the operator model takes [s] (its memory of poses and strokes).
REACTION_DELAY_MAX = 2.0
#: Primitives of the install in order: (joystick mode, pose coordinate it moves: 0 x, 1 y, 2 theta).
PRIMITIVES = ((1, 0), (2, 2), (3, 1))
#: Distance from the target within which the operator moves on: position [m], angle [rad].
#: Tighter than the task's 1.5 mm and 1 mrad, which the panel must still meet after the later
#: primitives' tracking errors.
TOLERANCE = {0: 0.5e-3, 1: 0.5e-3, 2: 0.3e-3}
#: Deceleration the operator plans to stop with, per primitive (Move m/s^2, Slide rad/s^2,
#: Lift m/s^2): what the drives give at the heaviest payload, so the panel follows the stick.
BRAKING = (0.8, 4.0, 2.0)
#: Gain of the last part of the approach, speed per remaining distance [1/s].
GAIN = 20.0
#: Joystick knob the operator works with (full scale).
KNOB = 1.0
#: Times closer than this are the same instant [s] (a master's time adds up steps, a
#: simulation's multiplies them: they differ in the last bits).
SAME_TIME = 1e-9


def approach_speed(error: float, s_max: float, braking: float, gain: float = GAIN) -> float:
    """Path speed [per s] asked for at ``error`` from the target: the speed that can still
    stop there at ``braking``, at most gain * |error| and s_max, signed as the error."""
    e = abs(error)
    return math.copysign(min(s_max, math.sqrt(2.0 * braking * e), gain * e), error)


class Operator:
    """The operator of the module docstring: :meth:`start`, then :meth:`step` per communication
    step, each returning the joystick's (mode, alpha, knob)."""

    def __init__(self, rail_x: float, seat_y: float, s_max: Sequence[float],
                 delay: float = REACTION_DELAY):
        s_max = tuple(float(v) for v in s_max)
        if len(s_max) != 3 or not all(math.isfinite(v) and v > 0 for v in s_max):
            raise ValueError(f"s_max = {s_max!r} must be 3 speeds > 0 (Move m/s, Slide rad/s, Lift m/s)")
        if not (math.isfinite(delay) and 0.0 <= delay <= REACTION_DELAY_MAX):
            raise ValueError(f"reaction delay = {delay!r} s must be in [0, {REACTION_DELAY_MAX:g}] s")
        for name, v in (("rail_x", rail_x), ("seat_y", seat_y)):
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r} m is not a finite number")
        self.targets = (float(rail_x), float(seat_y), 0.0)
        self.s_max = s_max
        self.delay = float(delay)
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first step."""
        self.steps = 0
        self.phase = 0            # index into PRIMITIVES; len(PRIMITIVES): done
        self.releasing = False
        self.mode = PRIMITIVES[0][0]
        self.alpha = 0.0
        self._seen: deque = deque()     # (time, x, y, theta) observed
        self._strokes: deque = deque()  # (time, alpha) put out in the current primitive

    def start(self, t0: float = 0.0) -> tuple[int, float, float]:
        """The stick at the start time: the first primitive selected, the stick at rest."""
        return self.mode, self.alpha, KNOB

    def step(self, t: float, h: float, pose: Sequence[float]) -> tuple[int, float, float]:
        """Observe ``pose`` (x, y, theta) at time t [s]; return the stick at t + h."""
        self.steps += 1
        if self.steps > 1:
            self._seen.append((float(t), float(pose[0]), float(pose[1]), float(pose[2])))
        t_out = t + h
        target_alpha = self._decide(t_out)
        if target_alpha is not None:
            dmax = ALPHA_RATE_MAX * h
            self.alpha = max(-1.0, min(1.0, self.alpha + max(-dmax, min(dmax, target_alpha - self.alpha))))
        self._strokes.append((t_out, self.alpha))
        self._forget(t_out)
        return self.mode, self.alpha, KNOB

    def seen(self, t: float) -> tuple[float, float, float, float] | None:
        """(time, x, y, theta) the operator has in mind at time t: the latest pose observed at or
        before t - delay, the first pose observed if t - delay is earlier, None before any."""
        if not self._seen:
            return None
        when = t - self.delay + SAME_TIME
        best = self._seen[0]
        for obs in self._seen:
            if obs[0] > when:
                break
            best = obs
        return best

    def _decide(self, t_out: float) -> float | None:
        """The stick deflection the operator aims at for t_out (None: keep it), and the mode."""
        if self.phase >= len(PRIMITIVES):
            return 0.0
        obs = self.seen(t_out)
        if obs is None:
            return 0.0
        _, coord = PRIMITIVES[self.phase]
        s_max, target = self.s_max[self.phase], self.targets[coord]
        error_seen = target - obs[1 + coord]
        # what the stick asked for since that pose (each output drives the path for one step)
        expected = 0.0
        prev_t = None
        for t_a, a in self._strokes:
            if t_a > obs[0] + SAME_TIME and prev_t is not None:
                expected += a * s_max * (t_a - prev_t)
            prev_t = t_a
        error = error_seen - expected
        tol = TOLERANCE[coord]
        if not self.releasing and abs(error_seen) <= tol and abs(error) <= tol:
            self.releasing = True
        if self.releasing:
            if self.alpha == 0.0:       # the stick is at rest: the next primitive (or hold)
                self.phase += 1
                self.releasing = False
                self.mode = PRIMITIVES[self.phase][0] if self.phase < len(PRIMITIVES) else 0
                self._strokes.clear()
            return 0.0
        return approach_speed(error, s_max, BRAKING[self.phase]) / s_max

    def _forget(self, t: float) -> None:
        """Drop what the operator no longer needs: poses older than the one in mind at t, and
        strokes before it but the last (the start of the first interval that counts)."""
        keep = t - self.delay + SAME_TIME
        while len(self._seen) > 1 and self._seen[1][0] <= keep:
            self._seen.popleft()
        oldest = self._seen[0][0] if self._seen else -math.inf
        while len(self._strokes) > 1 and self._strokes[1][0] <= oldest + SAME_TIME:
            self._strokes.popleft()

    # -- FMU state -------------------------------------------------------------

    def get_state(self) -> list[float]:
        """Everything needed to resume bit-identically, as a flat list of numbers."""
        out = [float(self.steps), float(self.phase), float(self.releasing), float(self.mode),
               self.alpha, float(len(self._seen)), float(len(self._strokes))]
        for obs in self._seen:
            out += obs
        for stroke in self._strokes:
            out += stroke
        return out

    def set_state(self, state: Sequence[float]) -> None:
        """Restore a state from :meth:`get_state`."""
        v = [float(x) for x in state]
        n_seen, n_strokes = int(v[5]), int(v[6])
        if len(v) != 7 + 4 * n_seen + 2 * n_strokes:
            raise ValueError(f"Operator: a state of {len(v)} values does not fit")
        self.steps, self.phase, self.releasing, self.mode = int(v[0]), int(v[1]), bool(v[2]), int(v[3])
        self.alpha = v[4]
        k = 7
        self._seen = deque(tuple(v[k + 4 * i:k + 4 * i + 4]) for i in range(n_seen))
        k += 4 * n_seen
        self._strokes = deque(tuple(v[k + 2 * i:k + 2 * i + 2]) for i in range(n_strokes))
