"""Errors of gear_kinematics, rooted at one base class, and the one-line text of any error.

Every class the package raises on purpose is here, so a caller catches
:class:`GearKinematicsError` (the command line prints it as one line and exits 2) or one of
its kinds: the model's (:class:`ConfigError`, :class:`AssemblyError`), the bag's
(:class:`BagError` and its kinds), the offline tools' and the command line's.
"""

import enum


class GearKinematicsError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(GearKinematicsError):
    """A geometry file or value that cannot describe this mechanism."""


class BagError(GearKinematicsError):
    """A path that is not a readable bag, or a bag file that cannot be read or rewritten."""


class RecorderError(BagError):
    """A recording that cannot be set up (topics, types, QoS or options)."""


class CorruptRecordError(BagError):
    """An MCAP record that cannot be read: where a torn or damaged file stops being usable."""


class IrregularPayloadError(GearKinematicsError):
    """A CDR payload the layout walker cannot lay out (big-endian, cut short, unknown type).

    The offline reader then decodes that payload with the generic decoder instead.
    """


class AnalysisError(GearKinematicsError):
    """A recording that cannot be analysed (one line naming the file and why)."""


class ReferenceDataError(GearKinematicsError):
    """A reference table, file or comparison option that cannot be used."""


class PlotError(GearKinematicsError):
    """A figure that cannot be written."""


class UsageError(GearKinematicsError):
    """A command-line value that cannot be used."""


class RigError(GearKinematicsError):
    """The rig could not run (the node did not start, bad options)."""


class LiveViewError(GearKinematicsError):
    """The live view cannot start (the port is in use, the host cannot be bound)."""


class ParameterError(GearKinematicsError):
    """A node parameter given at start that the node cannot take (one line, its name first)."""


class InputMessageError(GearKinematicsError):
    """An input message the node cannot take (malformed CDR, a joint missing, bad lengths)."""


class Loop(enum.Enum):
    """The loop closure that failed; each value is the reason as people read it."""

    ABC = 'triangle ABC does not close (actuator length out of reach of BC)'
    DYAD = 'guiding dyad GH-HI cannot close on I (d2 out of [|g - h|, g + h])'


class AssemblyError(GearKinematicsError, ValueError):
    """An actuator length at which the linkage cannot assemble.

    Attributes
    ----------
    station : int
        Index of the first offending station (0 for a scalar call).
    s_mm : float
        The actuator length at that station, in mm.
    reason : str
        Which loop failed to close, or which input or result is not finite.
    loop : Loop or None
        The loop that failed to close (given as ``reason``); None for a non-finite input or
        an overflow.
    """

    def __init__(self, station: int, s_mm: float, reason: str | Loop) -> None:
        self.station = station
        self.s_mm = s_mm
        self.loop = reason if isinstance(reason, Loop) else None
        self.reason = reason.value if isinstance(reason, Loop) else reason
        super().__init__(f'station {station}: s_mm={s_mm!r}: {self.reason}')


def one_line(exc: BaseException) -> str:
    """An error as one line of text, white space folded.

    An OSError gives its strerror, this package's errors their message, anything else its
    type and message (``ValueError: ...``).
    """
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    elif isinstance(exc, GearKinematicsError):
        text = str(exc) or type(exc).__name__
    else:
        text = f'{type(exc).__name__}: {exc}' if str(exc) else type(exc).__name__
    return ' '.join(text.split())
