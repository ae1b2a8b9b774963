"""Can the robot follow it? Reachability of Cartesian paths by inverse kinematics.

A learned motion is a path of tool poses in the robot's base frame. Before a robot is
asked to follow it, each pose must be *reachable*: some joint configuration within the
joint limits puts the tool there (and, optionally, is free of collisions).
:func:`validate_path` answers that for a whole path, with any solver of the
:class:`Reachability` protocol; :class:`SerialChain` is one, built from a URDF file.

The protocols, serial chains and damped least squares, the joint limits, the warm start
and what "unreachable" means are defined in ``docs/kinematics.md``. The modules, each
importing only those before it:

- :mod:`~robomem.kinematics.arrays`: the float array type; vectors and point arrays
  checked.
- :mod:`~robomem.kinematics.protocols`: :class:`Reachability`,
  :class:`CollisionChecker`, :class:`MotionChecks`.
- :mod:`~robomem.kinematics.joint`: :class:`Joint`, :data:`JointKind`.
- :mod:`~robomem.kinematics.urdf`: a URDF file read (its links, the tree of its joints),
  a joint on a chain as a :class:`Joint`.
- :mod:`~robomem.kinematics.chain`: :class:`SerialChain` (the Rust chain: FK, Jacobian,
  IK) and its IK settings checked.
- :mod:`~robomem.kinematics.validate`: :func:`validate_path`, :class:`PathCheck`.

>>> chain = SerialChain(
...     [
...         Joint("shoulder", "revolute", axis=(0, 0, 1), lower=-3.0, upper=3.0),
...         Joint("elbow", "revolute", xyz=(1, 0, 0), axis=(0, 0, 1), lower=-3.0, upper=3.0),
...     ],
...     tool_offset=(0.5, 0.0, 0.0),
... )
>>> position, _ = chain.fk([0.0, 0.0])
>>> position.round(3).tolist()
[1.5, 0.0, 0.0]
>>> check = validate_path([[1.0, 0.5, 0.0], [3.0, 0.0, 0.0], [0.0, 1.2, 0.0]], chain)
>>> check.reachable.tolist(), check.accepted
([True, False, True], False)
"""

from __future__ import annotations

from robomem.kinematics.arrays import FloatArray as FloatArray
from robomem.kinematics.chain import SerialChain
from robomem.kinematics.joint import Joint, JointKind
from robomem.kinematics.protocols import CollisionChecker, MotionChecks, Reachability
from robomem.kinematics.urdf import _limit as _limit
from robomem.kinematics.urdf import _Urdf as _Urdf
from robomem.kinematics.urdf import _where as _where
from robomem.kinematics.validate import PathCheck, validate_path

__all__ = [
    "CollisionChecker",
    "Joint",
    "JointKind",
    "MotionChecks",
    "PathCheck",
    "Reachability",
    "SerialChain",
    "validate_path",
]
