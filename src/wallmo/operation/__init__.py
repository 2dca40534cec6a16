"""Operating the arm: the joystick, an operator in the loop, and the scenarios."""
