"""NS16 kinematics: the DH chain in CasADi (for the NLP) and in Pinocchio (the independent check).

Importing this package is light (numpy only); CasADi and Pinocchio load with the modules that use
them (``casadi_fk``, ``clearance``, ``pinocchio_model``, ``urdf``).
"""

from typing import Any

from coordplan.kinematics.chain import Body, Chain, DHRow, Shape, pose_matrix, rpy_matrix
from coordplan.kinematics.dh import dh_matrix, fk_numpy

_LAZY = {
    "fk_function": "coordplan.kinematics.casadi_fk",
    "fk_jacobian_function": "coordplan.kinematics.casadi_fk",
    "frames_function": "coordplan.kinematics.casadi_fk",
    "tool_pose": "coordplan.kinematics.casadi_fk",
}


def __getattr__(name: str) -> Any:  # module-level lazy attribute
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Body", "Chain", "DHRow", "Shape", "dh_matrix", "fk_function", "fk_jacobian_function", "fk_numpy",
           "frames_function", "pose_matrix", "rpy_matrix", "tool_pose"]
