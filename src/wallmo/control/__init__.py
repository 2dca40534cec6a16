"""Control: the motion primitives, the path speed, the joint-limit guard, the payload estimate, the prediction of the drives, the controller and its strategies."""
