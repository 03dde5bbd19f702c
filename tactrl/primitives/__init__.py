"""Movement primitives: planar kinematics of the page-flipping arm (FK/IK), page-flip demonstrations, the policy
that plays a joint trajectory, DMPs (eq. 2.1–2.6) and their perceptual coupling to touch (eq. 2.21)."""

from ._coupling import CouplingParams, NominalTraces, PerceptualCoupling
from ._demos import FAMILIES, DemoParams, Demonstration, FlipGeometry, flip_path, make_demonstration, make_demonstrations, min_jerk
from ._dmp import DMP, DMPError, DMPParams, DMPStepper, cartesian_goal, check_goal_in_limits, gaussian_kernels
from ._dmp_policy import CoupledDMPPolicy, DMPPolicy
from ._kinematics import JACO_LIMITS_DEG, JACO_LINKS_M, KinematicsError, PlanarArm, PrimitiveError
from ._playback import TrajectoryCommand, TrajectoryPolicy

__all__ = [
    "DMP",
    "FAMILIES",
    "JACO_LIMITS_DEG",
    "JACO_LINKS_M",
    "CoupledDMPPolicy",
    "CouplingParams",
    "DMPError",
    "DMPParams",
    "DMPPolicy",
    "DMPStepper",
    "DemoParams",
    "Demonstration",
    "FlipGeometry",
    "KinematicsError",
    "NominalTraces",
    "PerceptualCoupling",
    "PlanarArm",
    "PrimitiveError",
    "TrajectoryCommand",
    "TrajectoryPolicy",
    "cartesian_goal",
    "check_goal_in_limits",
    "flip_path",
    "gaussian_kernels",
    "make_demonstration",
    "make_demonstrations",
    "min_jerk",
]
