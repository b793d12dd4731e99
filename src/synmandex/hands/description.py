"""Kinematic descriptions: parse URDF and MJCF into one typed tree, write our own URDF.

The code lives in three modules; this one re-exports their public names, so
``from synmandex.hands.description import parse_urdf`` and the like keep working:

- :mod:`synmandex.hands.tree`: the tree every description becomes (:class:`KinematicTree`,
  :class:`LinkSpec`, :class:`JointSpec`, :class:`Inertial`, :class:`MeshRef`, ``JointType``;
  its joint convention is in that module's docstring) and the frame helpers
  :func:`rpy_to_matrix`, :func:`matrix_to_rpy`, :func:`make_T`;
- :mod:`synmandex.hands.urdf`: :func:`parse_urdf`, :func:`resolve_mesh_path`,
  :func:`write_urdf` (our own URDF: kinematics and inertials, no meshes) and
  :func:`vendor_kinematics` (a hand out of a vendor URDF, for ``hands export-kinematics``);
- :mod:`synmandex.hands.mjcf`: :func:`parse_mjcf`, :func:`compile_mjcf` and
  :func:`check_mjcf_paths`, through MuJoCo's own compiler.

The path confinement URDF and MJCF share is in :mod:`synmandex.hands.paths`.
"""

from __future__ import annotations

from synmandex.hands.mjcf import check_mjcf_paths, compile_mjcf, parse_mjcf
from synmandex.hands.tree import (
    Inertial,
    JointSpec,
    JointType,
    KinematicTree,
    LinkSpec,
    MeshRef,
    make_T,
    matrix_to_rpy,
    rpy_to_matrix,
)
from synmandex.hands.urdf import parse_urdf, resolve_mesh_path, vendor_kinematics, write_urdf

__all__ = [
    "Inertial",
    "JointSpec",
    "JointType",
    "KinematicTree",
    "LinkSpec",
    "MeshRef",
    "check_mjcf_paths",
    "compile_mjcf",
    "make_T",
    "matrix_to_rpy",
    "parse_mjcf",
    "parse_urdf",
    "resolve_mesh_path",
    "rpy_to_matrix",
    "vendor_kinematics",
    "write_urdf",
]
