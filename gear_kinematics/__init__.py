"""gear_kinematics: closed-form kinematics of a landing-gear retraction linkage.

The model is Ciubotariu et al., Appl. Sci. 2026, 16, 8831. The core (this namespace) is pure
numpy and works in the paper's mm and degrees; the ROS 2 node lives in
:mod:`gear_kinematics.node`.
"""

from gear_kinematics.config import load_geometry
from gear_kinematics.errors import AssemblyError, ConfigError, GearKinematicsError
from gear_kinematics.geometry import Geometry, MOBILE_JOINTS
from gear_kinematics.kinematics import ANGLES, assembles, d2_mm, Solution, solve, unwrap_deg

__all__ = [
    'ANGLES', 'AssemblyError', 'ConfigError', 'GearKinematicsError', 'Geometry',
    'MOBILE_JOINTS', 'Solution', 'assembles', 'd2_mm', 'load_geometry', 'solve', 'unwrap_deg',
]
