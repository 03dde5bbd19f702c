"""Movement primitives: planar kinematics of the page-flipping arm (FK/IK), page-flip demonstrations and the
policy that plays a joint trajectory (DMPs and perceptual coupling join this room later)."""

from ._demos import FAMILIES, DemoParams, Demonstration, FlipGeometry, flip_path, make_demonstration, make_demonstrations, min_jerk
from ._kinematics import JACO_LIMITS_DEG, JACO_LINKS_M, KinematicsError, PlanarArm
from ._playback import TrajectoryCommand, TrajectoryPolicy

__all__ = [
    "FAMILIES",
    "JACO_LIMITS_DEG",
    "JACO_LINKS_M",
    "DemoParams",
    "Demonstration",
    "FlipGeometry",
    "KinematicsError",
    "PlanarArm",
    "TrajectoryCommand",
    "TrajectoryPolicy",
    "flip_path",
    "make_demonstration",
    "make_demonstrations",
    "min_jerk",
]
