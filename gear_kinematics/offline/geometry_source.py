"""Which geometry an offline tool uses for a recording: ``--config``, else the attached one.

A node recording carries the geometry file it ran with (the MCAP attachment
``landing_gear.yaml``, :mod:`gear_kinematics.bag.provenance`); ``analyze``, ``compare`` and
``plot`` use it by default, so a recording made with another geometry is analysed with its
own. ``--config`` overrides it; a recording without one (made by something else, or before
recordings described themselves) falls back to the packaged Table 2 geometry. The tools'
reports say which (:attr:`GeometryChoice.source`).
"""

from __future__ import annotations

from dataclasses import dataclass
import os

from gear_kinematics.bag.provenance import read_provenance, sha256_hex
from gear_kinematics.errors import ConfigError
from gear_kinematics.model.config import (
    config_from_text,
    default_config_path,
    load_config,
    load_geometry,
)
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.loads import Loads

ATTACHED = 'attached'
CONFIG = 'config'
PACKAGED = 'packaged'


@dataclass(frozen=True)
class GeometryChoice:
    """The geometry chosen and where it came from.

    Attributes
    ----------
    geometry : Geometry
        The validated geometry.
    kind : str
        :data:`ATTACHED`, :data:`CONFIG` or :data:`PACKAGED`.
    source : str
        For the report: ``landing_gear.yaml attached to <bag> (sha256 ...)``,
        ``--config <file>`` or ``the packaged <file> (no geometry attached to <bag>)``.
    sha256 : str
        The sha256 of the geometry file's bytes.
    loads : Loads or None
        The file's ``loads`` section (None without one).
    """

    geometry: Geometry
    kind: str
    source: str
    sha256: str
    loads: Loads | None = None


def _file_sha256(path: str | os.PathLike[str]) -> str:
    try:
        with open(path, 'rb') as stream:
            return sha256_hex(stream.read())
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read: {exc.strerror or exc}') from None


def choose_geometry(recording: str | os.PathLike[str] | None,
                    config: str | os.PathLike[str] | None) -> GeometryChoice:
    """The geometry to analyse ``recording`` with.

    Parameters
    ----------
    recording : path or None
        The recording (bag directory or ``.mcap``); None when there is none to look in.
    config : path or None
        ``--config``: when given, it is used whatever the recording holds.

    Raises
    ------
    ConfigError
        If the ``--config`` file or the attached geometry is not a valid geometry (one line
        naming which).
    BagError
        If ``recording`` is no readable recording.
    """
    if config is not None:
        chosen = load_config(config)
        return GeometryChoice(chosen.geometry, CONFIG, f'--config {config}',
                              _file_sha256(config), chosen.loads)
    if recording is not None:
        provenance = read_provenance(recording)
        data = provenance.geometry_yaml
        if data is not None:
            where = f'the geometry attached to {recording} ({provenance.geometry_source})'
            try:
                attached = config_from_text(data.decode('utf-8'))
            except (UnicodeDecodeError, AttributeError, TypeError) as exc:
                raise ConfigError(f'{where} is not a geometry file: {type(exc).__name__}; '
                                  'pass --config') from None
            except ConfigError as exc:
                raise ConfigError(f'{where}: {exc}; pass --config') from None
            digest = sha256_hex(data)
            return GeometryChoice(attached.geometry, ATTACHED,
                                  f'{provenance.geometry_source} attached to {recording} '
                                  f'(sha256 {digest[:12]}...)', digest, attached.loads)
    packaged = default_config_path()
    why = f' (no geometry attached to {recording})' if recording is not None else ''
    return GeometryChoice(load_geometry(None), PACKAGED, f'the packaged {packaged.name}{why}',
                          _file_sha256(packaged))
