"""NS16 kinematics: the DH chain in CasADi (for the NLP) and in Pinocchio (the independent check)."""

from coordplan.kinematics.casadi_fk import fk_function, fk_jacobian_function, tool_pose
from coordplan.kinematics.dh import dh_matrix, fk_numpy

__all__ = ["dh_matrix", "fk_function", "fk_jacobian_function", "fk_numpy", "tool_pose"]
