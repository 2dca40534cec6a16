"""The paper's Tables 2-5: the one place where WallMo's numbers are typed.

Sloth & Pedersen, "Control of Wall Mounting Robot", IFAC 2017, Appendix.
SI units throughout: m, rad, kg, N (prismatic joint) and N.m (revolute joints).

Every other module takes a :class:`RobotParams` (default :data:`DEFAULT`) and
never types one of these numbers itself.  The payload (mass of link 3 with its
glass panel, ``m3``) is the one value a run is expected to change: real panels
weigh 40-130 kg and the controller does not know which.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

#: Gravity along -y of the base frame [m/s^2].
GRAVITY = 9.81

#: Payload range that the product is specified for [kg] (link 3 with glass).
PAYLOAD_RANGE = (40.0, 130.0)


@dataclass(frozen=True)
class RobotParams:
    """Kinematic, dynamic and control parameters of WallMo's 3-joint arm.

    Joint order is (q1 revolute [rad], q2 prismatic [m], q3 revolute [rad]).
    Geometry conventions the paper leaves open (documented in
    :mod:`wallmo.robot.dynamics`): link 3's centre of mass lies ``lc3 = 2*h3/3`` from
    the joint-3 origin along the panel's up axis.
    """

    # Table 2: kinematics
    a2: float = 0.1520          #: offset between prismatic axis and joint 3 [m]
    delta_x: float = 0.2262     #: displacement of the panel (tool frame) [m]
    delta_y: float = 1.0        #: elevation of the panel top over joint 3 [m]

    # Table 3: joint ranges (q_min, q_max) and torque limits (tau_max, symmetric)
    q_min: tuple[float, float, float] = (-0.1016, 0.702, 0.0)          #: [rad, m, rad]
    q_max: tuple[float, float, float] = (1.3216, 1.202, math.pi / 2)   #: [rad, m, rad]
    tau_max: tuple[float, float, float] = (1000.0, 3600.0, 412.0)       #: [N.m, N, N.m]

    # Table 4: dynamics
    m1: float = 9.0     #: mass of link 1 [kg]
    m2: float = 9.0     #: mass of link 2 [kg]
    m3: float = 90.0    #: mass of link 3 with its glass panel (the payload) [kg]
    r1: float = 0.217   #: radius of link 1 [m]
    r2: float = 0.192   #: radius of link 2 [m]
    h1: float = 0.627   #: height of link 1 [m]
    h2: float = 0.500   #: height of link 2 [m]
    w3: float = 0.50    #: width of link 3 [m]
    d3: float = 0.15    #: depth of link 3 (the paper's delta_3) [m]
    h3: float = 1.0     #: height of link 3 [m]
    k_f: tuple[float, float, float] = (2.0, 2.0, 0.6)  #: viscous friction [N.m.s/rad, N.s/m, N.m.s/rad]
    gravity: float = GRAVITY  #: [m/s^2]

    # Table 5: control
    pid_p: tuple[float, float, float] = (50e3, 50e3, 50e3)   #: velocity PID proportional gains
    pid_i: tuple[float, float, float] = (50e6, 50e6, 50e6)   #: velocity PID integral gains
    pid_d: tuple[float, float, float] = (500.0, 500.0, 50.0)  #: velocity PID derivative gains
    kp_os: tuple[float, float, float] = (0.5, 0.5, 1.0)      #: operational-space gains P = diag(.) [1/s]

    # Derived quantities (Table 4 formulas); recomputed whenever a field changes.
    lc1: float = field(init=False)   #: link 1 centre of mass along its axis, h1/2 [m]
    lc2: float = field(init=False)   #: link 2 centre of mass behind joint 2, h2/2 [m]
    lc3: float = field(init=False)   #: link 3 centre of mass over joint 3, 2*h3/3 [m]
    I1: float = field(init=False)    #: out-of-plane inertia of link 1, I_{1,33} [kg.m^2]
    I2: float = field(init=False)    #: out-of-plane inertia of link 2, I_{2,11} [kg.m^2]
    I3: float = field(init=False)    #: out-of-plane inertia of link 3, I_{3,33} [kg.m^2]

    def __post_init__(self) -> None:
        if not (self.m1 > 0 and self.m2 > 0 and self.m3 > 0):
            raise ValueError(f"masses must be > 0 kg, got m1={self.m1}, m2={self.m2}, m3={self.m3}")
        s = object.__setattr__
        s(self, "lc1", self.h1 / 2)
        s(self, "lc2", self.h2 / 2)
        s(self, "lc3", 2 * self.h3 / 3)
        # Table 4 prints I_{1,33} = m1 r1^2 / 12 (a solid cylinder would be /2); kept as printed.
        s(self, "I1", self.m1 * self.r1 ** 2 / 12)
        s(self, "I2", self.m2 * (3 * self.r2 ** 2 + self.h2 ** 2) / 12)
        s(self, "I3", self.m3 * (self.w3 ** 2 + self.h3 ** 2) / 12)

    def with_payload(self, m3: float) -> "RobotParams":
        """A copy with link 3 (with its glass) weighing ``m3`` [kg]."""
        m3 = float(m3)
        if not math.isfinite(m3) or m3 <= 0:
            raise ValueError(f"payload must be a finite mass > 0 kg, got {m3!r}")
        return replace(self, m3=m3)

    def with_changes(self, **changes) -> "RobotParams":
        """A copy with any fields changed (e.g. ``gravity=0``, ``k_f=(0, 0, 0)``)."""
        return replace(self, **changes)


#: The paper's robot with its default 90 kg payload.
DEFAULT = RobotParams()

#: Names of the joints, for messages and outputs.
JOINT_NAMES = ("q1", "q2", "q3")
#: Kind of each joint.
JOINT_KINDS = ("revolute", "prismatic", "revolute")
#: Units of the joint coordinates, speeds and efforts.
JOINT_UNITS = ("rad", "m", "rad")
JOINT_SPEED_UNITS = ("rad/s", "m/s", "rad/s")
JOINT_EFFORT_UNITS = ("N.m", "N", "N.m")

# The plant's internal RK4 step h_int: here, beside the parameters that bound it, so that the
# scenarios (and the FMUs that play them) check a scenario's h_int without importing the plant.
#: Largest internal step [s] accepted.  RK4's linear stability limit of the
#: arm + drives, over the poses where the drives can hold 40-130 kg, is
#: 3.09 ms (40 kg, fastest mode 864 rad/s, zeta 0.43; see
#: :func:`wallmo.robot.arrays.rk4_stability_limit`); 2 ms keeps a margin for saturation switching.
H_INT_MAX = 2e-3
#: Smallest internal step [s] accepted by the plant FMU: h_int must be > 0, and FMI has no open
#: bounds, so its declared min is the smallest step worth taking (1 ms is split into at most
#: 1000 substeps).
H_INT_MIN = 1e-6
