"""Errors of gear_kinematics, rooted at one base class."""


class GearKinematicsError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(GearKinematicsError):
    """A geometry file or value that cannot describe this mechanism."""


class RecorderError(GearKinematicsError):
    """A recording that cannot be set up, or a directory that is not a readable bag."""


class AssemblyError(GearKinematicsError, ValueError):
    """An actuator length at which the linkage cannot assemble.

    Attributes
    ----------
    station : int
        Index of the first offending station (0 for a scalar call).
    s_mm : float
        The actuator length at that station, in mm.
    reason : str
        Which loop failed to close.
    """

    def __init__(self, station: int, s_mm: float, reason: str) -> None:
        self.station = station
        self.s_mm = s_mm
        self.reason = reason
        super().__init__(f'station {station}: s_mm={s_mm!r}: {reason}')
