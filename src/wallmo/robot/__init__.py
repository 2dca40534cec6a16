"""The arm: its parameters, kinematics, dynamics, drives and the plant (the robot side)."""
