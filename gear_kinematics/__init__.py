"""gear_kinematics: closed-form kinematics of a landing-gear retraction linkage.

The model is Ciubotariu et al., Appl. Sci. 2026, 16, 8831. The core (this namespace) is pure
numpy and works in the paper's mm and degrees; the ROS 2 node lives in
:mod:`gear_kinematics.ros.node`. The package is tiered, each tier importing only those
below it: model (numpy) -> wire (CDR, SI) -> ros (rclpy) / bag (mcap) -> offline -> rig, cli.
"""

from gear_kinematics.errors import AssemblyError, ConfigError, GearKinematicsError
from gear_kinematics.model.config import load_config, load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import assembles, d2_mm, Solution, solve, unwrap_deg
from gear_kinematics.model.sensitivity import Sensitivity, sensitivity
from gear_kinematics.model.topology import ANGLES, MOBILE_JOINTS

__all__ = [
    'ANGLES', 'AssemblyError', 'ConfigError', 'GearKinematicsError', 'Geometry',
    'MOBILE_JOINTS', 'Sensitivity', 'Solution', 'assembles', 'd2_mm', 'load_config',
    'load_geometry', 'sensitivity', 'solve', 'unwrap_deg',
]
