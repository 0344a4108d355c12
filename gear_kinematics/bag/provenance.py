"""What made a recording, carried by the recording itself: version, geometry, parameters.

The node writes (and :func:`read_provenance` reads back):

* rosbag2's ``custom_data`` (in ``metadata.yaml`` and in the MCAP's ``rosbag2`` metadata
  record): :data:`VERSION_KEY` the package version, :data:`GEOMETRY_SHA256_KEY` the sha256 of
  the geometry file's bytes, :data:`PARAMETERS_KEY` the node's parameters as a JSON object;
* the geometry file itself, as the MCAP attachment :data:`GEOMETRY_ATTACHMENT`
  (:data:`GEOMETRY_MEDIA_TYPE`), so the offline tools analyse a recording with the geometry
  it was made with.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import hashlib
from importlib.metadata import PackageNotFoundError, version
import json
import os
from pathlib import Path
from typing import Any

from mcap.records import Attachment as AttachmentRecord
from mcap.records import Metadata
import yaml

from gear_kinematics.bag import metadata as meta
from gear_kinematics.bag.reader import bag_files, read_file, RecordSink
from gear_kinematics.bag.writer import Attachment
from gear_kinematics.errors import BagError

VERSION_KEY = 'gear_kinematics.version'
GEOMETRY_SHA256_KEY = 'gear_kinematics.geometry_sha256'
PARAMETERS_KEY = 'gear_kinematics.parameters'
GEOMETRY_ATTACHMENT = 'landing_gear.yaml'
GEOMETRY_MEDIA_TYPE = 'application/yaml'
PACKAGE = 'gear_kinematics'


def package_version() -> str:
    """The installed version of gear_kinematics ('unknown' when not installed)."""
    try:
        return version(PACKAGE)
    except PackageNotFoundError:
        return 'unknown'


def sha256_hex(data: bytes) -> str:
    """The sha256 of ``data``, 64 hex digits."""
    return hashlib.sha256(data).hexdigest()


def custom_data(geometry_bytes: bytes, parameters: Mapping[str, Any]) -> dict[str, str]:
    """The ``custom_data`` of a node recording.

    Parameters
    ----------
    geometry_bytes : bytes
        The geometry file's content, as read from disk.
    parameters : Mapping[str, Any]
        Parameter name -> value (bool, int, float, str or lists of them), as JSON.
    """
    return {VERSION_KEY: package_version(),
            GEOMETRY_SHA256_KEY: sha256_hex(geometry_bytes),
            PARAMETERS_KEY: json.dumps(dict(sorted(parameters.items())), allow_nan=True)}


def geometry_attachment(geometry_bytes: bytes, create_time_ns: int) -> Attachment:
    """The geometry file as the recording's :data:`GEOMETRY_ATTACHMENT`."""
    return Attachment(GEOMETRY_ATTACHMENT, GEOMETRY_MEDIA_TYPE, geometry_bytes, create_time_ns)


@dataclass(frozen=True)
class Provenance:
    """What a recording says about its making (:func:`read_provenance`).

    Attributes
    ----------
    custom_data : Mapping[str, str]
        rosbag2's ``custom_data``: from ``metadata.yaml`` when the recording has one with
        it, else from the first MCAP's ``rosbag2`` metadata record (empty if neither).
    geometry_yaml : bytes or None
        The :data:`GEOMETRY_ATTACHMENT` attachment of the first file that has one.
    geometry_source : str or None
        Where it was found: ``<file>.mcap:landing_gear.yaml``.
    """

    custom_data: Mapping[str, str]
    geometry_yaml: bytes | None
    geometry_source: str | None

    @property
    def version(self) -> str | None:
        """The gear_kinematics version that recorded it."""
        return self.custom_data.get(VERSION_KEY)

    @property
    def geometry_sha256(self) -> str | None:
        """The recorded sha256 of the geometry file."""
        return self.custom_data.get(GEOMETRY_SHA256_KEY)

    @property
    def parameters(self) -> dict[str, Any] | None:
        """The node's parameters, or None if not recorded.

        Raises
        ------
        BagError
            If the recorded value is not a JSON object.
        """
        text = self.custom_data.get(PARAMETERS_KEY)
        if text is None:
            return None
        try:
            value = json.loads(text)
        except ValueError as exc:
            raise BagError(f'custom_data {PARAMETERS_KEY} is not JSON: {exc}') from None
        if not isinstance(value, dict):
            raise BagError(f'custom_data {PARAMETERS_KEY} is not a JSON object')
        return value


class _Collector(RecordSink):
    """Keeps the metadata and attachment records of a file (no messages are read for it)."""

    def __init__(self) -> None:
        self.metadata_records: list[Metadata] = []
        self.attachments: list[AttachmentRecord] = []

    def metadata(self, metadata: Metadata) -> None:
        self.metadata_records.append(metadata)

    def attachment(self, attachment: AttachmentRecord) -> None:
        self.attachments.append(attachment)


def _yaml_custom_data(text: str) -> dict[str, str]:
    """The custom_data of metadata.yaml's text or of the MCAP record's serialized_metadata.

    metadata.yaml wraps the mapping in ``rosbag2_bagfile_information``; the record does not.
    """
    try:
        data = yaml.safe_load(text)
        data = data.get('rosbag2_bagfile_information', data)
        custom = data.get('custom_data') or {}
    except (yaml.YAMLError, TypeError, KeyError, AttributeError):
        return {}
    if not isinstance(custom, dict):
        return {}
    return {str(k): str(v) for k, v in custom.items()}


def read_provenance(path: str | os.PathLike[str]) -> Provenance:
    """Read the custom_data and the attached geometry of a recording.

    Parameters
    ----------
    path : path
        A rosbag2 directory, its ``metadata.yaml``, or an ``.mcap`` file.

    Raises
    ------
    BagError
        If the path is no readable MCAP recording.
    """
    files = bag_files(path, partial=True)  # any file describes the bag
    custom: dict[str, str] = {}
    directory = files[0].parent
    yaml_file = directory / meta.METADATA_FILE
    if Path(path).is_dir() or Path(path).name == meta.METADATA_FILE:
        try:
            custom = _yaml_custom_data(yaml_file.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError):
            custom = {}
    geometry: bytes | None = None
    source: str | None = None
    for file in files:
        _, records = read_file(file, _Collector, messages=False)
        if not custom:
            for record in records.metadata_records:
                if record.name == meta.ROSBAG2_METADATA:
                    custom = _yaml_custom_data(record.metadata.get(meta.SERIALIZED_METADATA, ''))
                    break
        if geometry is None:
            for attachment in records.attachments:
                if attachment.name == GEOMETRY_ATTACHMENT:
                    geometry, source = bytes(attachment.data), f'{file.name}:{attachment.name}'
                    break
        if custom and geometry is not None:
            break
    return Provenance(custom, geometry, source)
