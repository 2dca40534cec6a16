"""WallMoPlant: FMI 2.0 co-simulation slave over ``wallmo.robot.plant.Plant``.

Joint order (q1 revolute [rad], q2 prismatic [m], q3 revolute [rad]).  The
plant integrates the arm with its velocity-PID drives, holding the joint-speed
references qd_ref1..3 over each communication step.  Defaults give the install
scenario (the build writes them into the FMU's resources).  The core is the copy of
CORE_MODULES and what they import bundled in this FMU's resources.
"""
from __future__ import annotations

from wallmo_fmu_support import CoreStateSlave, end_of_slave_file, per_joint, Var  # bundled under a private name by build_fmus.py

FMU_TAG = "plant"
#: The core modules this slave uses, as ``core.<name>``: the build bundles them and what they
#: import, nothing else (the arm's side only), and refuses a use of the core not listed here.
CORE_MODULES = ("robot.drives", "robot.dynamics", "robot.params", "robot.plant")


def variables(core) -> tuple[Var, ...]:
    """WallMoPlant's interface; ranges and units come from the core's parameters."""
    p = core.robot.params
    out = per_joint(core, "q{i}_0", "Real", "parameter", "Start position of joint {joint}",
                    p.JOINT_UNITS, (p.DEFAULT.q_min, p.DEFAULT.q_max))
    out += [
        Var("payload", "Real", "parameter", "Mass of link 3 with its glass panel (m3)", "kg",
            p.PAYLOAD_RANGE[0], p.PAYLOAD_RANGE[1]),
        Var("h_int", "Real", "parameter", "Largest internal RK4 step (> 0): each communication step h "
            f"is split into ceil(h/h_int) equal substeps (one if h <= h_int), at most "
            f"{core.robot.plant.MAX_SUBSTEPS}", "s", p.H_INT_MIN, p.H_INT_MAX),
    ]
    out += per_joint(core, "qd_ref{i}", "Real", "input", "Speed reference of joint {joint}", p.JOINT_SPEED_UNITS)
    out += per_joint(core, "q{i}", "Real", "output", "Position of joint {joint} (end stops at its range)",
                     p.JOINT_UNITS, (p.DEFAULT.q_min, p.DEFAULT.q_max))
    out += per_joint(core, "qd{i}", "Real", "output", "Speed of joint {joint}", p.JOINT_SPEED_UNITS)
    out += per_joint(core, "tau{i}", "Real", "output", "Applied (saturated) drive effort of joint {joint}",
                     p.JOINT_EFFORT_UNITS, (tuple(-t for t in p.DEFAULT.tau_max), p.DEFAULT.tau_max))
    out += per_joint(core, "sat{i}", "Boolean", "output", "True while the drive of joint {joint} "
                     "is at its torque limit")
    out += per_joint(core, "stop{i}", "Boolean", "output", "True while joint {joint} is at an end stop")
    out += [
        Var("x", "Real", "output", "Tool (panel top) x in the base frame", "m"),
        Var("y", "Real", "output", "Tool (panel top) y in the base frame", "m"),
        Var("theta", "Real", "output", "Panel angle, 0 = vertical", "rad"),
        # last, so that the value references of the variables before it stay as they were
        Var("setpoint_mode", "Integer", "parameter", "How the drives take the speed references "
            "qd_ref1..3 received at each communication point: " + ", ".join(
                f"{i} {cls.name} ({cls.summary})" for i, cls in sorted(core.robot.drives.SETPOINT_MODES.items())),
            None, min(core.robot.drives.SETPOINT_MODES), max(core.robot.drives.SETPOINT_MODES)),
    ]
    return tuple(out)


def initial_dependencies(core) -> dict[str, tuple[str, ...]]:
    """Outputs computed at initialisation (FMI initial="calculated"), with the parameters they
    depend on; the joint speeds start at 0 whatever the parameters (initial="exact")."""
    q0 = ("q1_0", "q2_0", "q3_0")
    deps = {}
    for i in (1, 2, 3):
        deps[f"q{i}"] = deps[f"stop{i}"] = (f"q{i}_0",)
        deps[f"tau{i}"] = deps[f"sat{i}"] = q0 + ("payload",)      # the drives hold g(q0)
    deps.update({name: q0 for name in ("x", "y", "theta")})
    return deps


class WallMoPlant(CoreStateSlave):
    """WallMo arm with its drives (plant of the co-simulation)."""

    author = "wallmo project"
    description = "WallMo glass-panel mounting robot: 3-joint arm dynamics with velocity-PID drives"

    def __init__(self, **kwargs):
        # sets the parameters q1_0..q3_0, payload, h_int, setpoint_mode: the default scenario's
        super().__init__(FMU_TAG, variables, **kwargs)
        self.qd_ref1 = self.qd_ref2 = self.qd_ref3 = 0.0
        self._declare()

    def _make(self):
        """A core Plant from the current parameter values (raises ValueError on bad ones,
        including a start pose the drives cannot hold against gravity)."""
        plant = self._core.robot.plant.Plant((self.q1_0, self.q2_0, self.q3_0), payload=self.payload,
                                       h_int=self.h_int, setpoint=int(self.setpoint_mode))
        problem = self._core.robot.dynamics.hold_problem(plant.q, plant.p)
        if problem:
            raise ValueError(problem)
        return plant

    def _publish(self, plant) -> None:
        """Copy the plant's state to the output attributes."""
        q, qd, tau, sat, stop, pose = plant.q, plant.qd, plant.tau, plant.sat, plant.stop, plant.pose
        self.q1, self.q2, self.q3 = float(q[0]), float(q[1]), float(q[2])
        self.qd1, self.qd2, self.qd3 = float(qd[0]), float(qd[1]), float(qd[2])
        self.tau1, self.tau2, self.tau3 = float(tau[0]), float(tau[1]), float(tau[2])
        self.sat1, self.sat2, self.sat3 = bool(sat[0]), bool(sat[1]), bool(sat[2])   # signs -1, 0, 1
        self.stop1, self.stop2, self.stop3 = bool(stop[0]), bool(stop[1]), bool(stop[2])
        self.x, self.y, self.theta = float(pose[0]), float(pose[1]), float(pose[2])

    def _advance(self, current_time: float, step_size: float) -> None:
        self._model.step((self.qd_ref1, self.qd_ref2, self.qd_ref3), step_size)
        self._publish(self._model)


end_of_slave_file(locals(), globals(), "WallMoPlant")   # see wallmo_fmu_support.SlaveClass
