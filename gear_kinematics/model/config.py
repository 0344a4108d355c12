"""Load and validate a geometry file (msg_configs/landing_gear.yaml is Table 2).

Every error is a :class:`ConfigError` with one line that names the file, the key and the
value, or the station at which the mechanism stops assembling. The optional ``tolerances``
section (msg_configs/landing_gear_tolerances.yaml) and the optional ``loads`` section
(msg_configs/landing_gear_loads.yaml: masses, gravity and point forces, see
:mod:`gear_kinematics.model.loads`) are validated with the rest.

The file is YAML 1.2 (ruamel.yaml's safe, pure-Python loader), read strictly: a key given
twice in one mapping is an error naming both lines, ``1e308`` is a number, and a number
that overflows to inf (``1e400``) is refused with its key; YAML 1.1's spellings are no
longer special (``yes`` is a string, ``010`` is ten). :func:`config_from_text` is the one
parser of geometry files, for files on disk and those attached to recordings alike.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from ruamel.yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from gear_kinematics.errors import ConfigError
from gear_kinematics.model.geometry import BRANCH_SIGN, Geometry
from gear_kinematics.model.kinematics import d2_mm, REASON_ABC
from gear_kinematics.model.loads import BlockMass, LinkMass, Loads, STANDARD_GRAVITY_M_S2
from gear_kinematics.model.sensitivity import parameter_values, PARAMETERS
from gear_kinematics.model.tolerance import DISTRIBUTIONS, Tolerances
from gear_kinematics.model.topology import FIXED_JOINTS, MOBILE_JOINTS

#: The Table 2 geometry in the source tree (an installed package finds it via ament).
SOURCE_CONFIG = Path(__file__).resolve().parents[2] / 'msg_configs' / 'landing_gear.yaml'

# section -> (required keys, optional keys); a value of 'xy' is a point, else a number.
_SCHEMA: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    'fixed_joints_mm': (('A', 'C', 'G'), ()),
    'links_mm': (('BC', 'CD', 'CI', 'JE', 'EF', 'GH', 'HI', 'KL'), ()),
    'block_angles_deg': (('theta', 'phi', 'psi'), ()),
    'actuator': (('s0_mm', 'rate_mm_s', 'stroke_time_s'), ()),
    'dyad': (('gamma_min_deg',), ()),
    'assembly': ((), ('B', 'H')),
    'indication': ((), ('down_tolerance_mm', 'up_tolerance_mm', 'hysteresis_mm')),
}
_OPTIONAL_SECTIONS = ('assembly', 'indication')
# Stations at which the loader checks that the dyad closes, besides the exact extremes.
_CHECK_STATIONS = 2001


#: The packaged Table 2 geometry with its manufacturing tolerances.
TOLERANCES_CONFIG_NAME = 'landing_gear_tolerances.yaml'
#: The packaged Table 2 geometry with example masses and loads.
LOADS_CONFIG_NAME = 'landing_gear_loads.yaml'


def default_config_path(name: str = SOURCE_CONFIG.name) -> Path:
    """A packaged geometry file, from the source tree or the installed share directory."""
    source = SOURCE_CONFIG.with_name(name)
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('gear_kinematics'))
        return share / 'msg_configs' / name
    except (ImportError, LookupError, ValueError):  # no ament index: name the missing file
        return source


class Config(NamedTuple):
    """A loaded geometry file: the mechanism, its tolerances and its loads.

    ``tolerances`` and ``loads`` are None when the file has no such section.
    """

    geometry: Geometry
    tolerances: Tolerances | None
    loads: Loads | None = None


def _number(where: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{where}: expected a number, got {value!r}')
    try:
        number = float(value)
    except OverflowError:                           # an int beyond the float range
        raise ConfigError(f'{where}: expected a finite number, got an integer beyond the '
                          'float range (overflows to inf)') from None
    if not math.isfinite(number):
        raise ConfigError(f'{where}: expected a finite number, got {value!r}')
    if positive and number <= 0.0:
        raise ConfigError(f'{where}: must be positive, got {value!r}')
    return number


def _point(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(f'{where}: expected a point [x, y], got {value!r}')
    return _number(f'{where}[0]', value[0]), _number(f'{where}[1]', value[1])


def _sections(data: Any) -> dict[str, Mapping[str, Any]]:
    if not isinstance(data, Mapping):
        raise ConfigError(f'expected a mapping of sections, got {type(data).__name__}')
    for key in data:
        if key not in _SCHEMA and key not in (_TOLERANCES, _LOADS):
            raise ConfigError(f'unknown key {key!r} (expected one of '
                              f'{", ".join((*_SCHEMA, _TOLERANCES, _LOADS))})')
    out: dict[str, Mapping[str, Any]] = {}
    for section, (required, optional) in _SCHEMA.items():
        if section not in data:
            if section in _OPTIONAL_SECTIONS:
                out[section] = {}
                continue
            raise ConfigError(f'missing key {section!r}')
        body = data[section]
        if not isinstance(body, Mapping):
            raise ConfigError(f'{section}: expected a mapping, got {body!r}')
        for key in body:
            if key not in required + optional:
                raise ConfigError(f'unknown key {f"{section}.{key}"!r} '
                                  f'(expected {", ".join(required + optional)})')
        for key in required:
            if key not in body:
                raise ConfigError(f'missing key {section}.{key}')
        out[section] = body
    return out


def geometry_from_mapping(data: Any) -> Geometry:
    """Build and validate a :class:`Geometry` from the parsed YAML mapping."""
    return config_from_mapping(data).geometry


def config_from_mapping(data: Any) -> Config:
    """Build and validate a :class:`Config` (geometry, tolerances, loads) from the mapping."""
    geometry = _geometry_from_mapping(data)
    body = data.get(_TOLERANCES)
    tolerances = None if body is None else _tolerances(body, geometry)
    # Present but empty (`loads:`) is an error, not an absent section: the file meant one.
    loads = _loads(data[_LOADS]) if _LOADS in data else None
    return Config(geometry, tolerances, loads)


_TOLERANCES = 'tolerances'
# tolerances: sub-section -> {key in the file: parameter name (a point gives two)}.
_TOLERANCE_SCHEMA: dict[str, dict[str, tuple[str, ...]]] = {
    'fixed_joints_mm': {j: (f'{j}_x_mm', f'{j}_y_mm') for j in ('A', 'C', 'G')},
    'links_mm': {link: (f'{link}_mm',) for link in
                 ('BC', 'CD', 'CI', 'JE', 'EF', 'GH', 'HI', 'KL')},
    'block_angles_deg': {a: (f'{a}_deg',) for a in ('theta', 'phi', 'psi')},
    'actuator': {'s0_mm': ('s0_mm',)},
}
_ANGLE_TOLERANCE_LIMIT_DEG = 180.0


def _tolerances(body: Any, geometry: Geometry) -> Tolerances:
    """Validate the ``tolerances`` section against the geometry it perturbs."""
    if not isinstance(body, Mapping):
        raise ConfigError(f'{_TOLERANCES}: expected a mapping, got {body!r}')
    known = ('distribution', 'k_sigma', *_TOLERANCE_SCHEMA)
    for key in body:
        if key not in known:
            raise ConfigError(f'unknown key {f"{_TOLERANCES}.{key}"!r} '
                              f'(expected {", ".join(known)})')
    if 'distribution' not in body:
        raise ConfigError(f'missing key {_TOLERANCES}.distribution '
                          f'({" or ".join(DISTRIBUTIONS)})')
    distribution = body['distribution']
    if distribution not in DISTRIBUTIONS:
        raise ConfigError(f'{_TOLERANCES}.distribution: expected '
                          f'{" or ".join(DISTRIBUTIONS)}, got {distribution!r}')
    k_sigma = 3.0
    if 'k_sigma' in body:
        if distribution != 'normal':
            raise ConfigError(f'{_TOLERANCES}.k_sigma: applies to distribution normal only, '
                              f'not {distribution}')
        k_sigma = _number(f'{_TOLERANCES}.k_sigma', body['k_sigma'], positive=True)
    nominal = parameter_values(geometry)
    bounds = dict.fromkeys(PARAMETERS, 0.0)
    for section, entries in _TOLERANCE_SCHEMA.items():
        where = f'{_TOLERANCES}.{section}'
        sub = body.get(section, {})
        if not isinstance(sub, Mapping):
            raise ConfigError(f'{where}: expected a mapping, got {sub!r}')
        for key, value in sub.items():
            if key not in entries:
                raise ConfigError(f'unknown parameter {f"{where}.{key}"!r} '
                                  f'(expected {", ".join(entries)})')
            names = entries[key]
            numbers = _point(f'{where}.{key}', value) if len(names) == 2 else (
                _number(f'{where}.{key}', value),)
            for name, number in zip(names, numbers, strict=True):
                _check_tolerance(f'{where}.{key}', section, name, number, nominal[name])
                bounds[name] = number
    if not any(bounds.values()):
        raise ConfigError(f'{_TOLERANCES}: every tolerance is 0; give at least one positive')
    return Tolerances(distribution=distribution, k_sigma=k_sigma, bounds=bounds)


_LOADS = 'loads'
_LOADS_KEYS = ('gravity_m_s2', 'block', 'GH', 'HI', 'point_forces_N', 'actuator_rated_force_N')
_BODY_KEYS = {'block': ('mass_kg', 'cg_mm', 'inertia_kg_m2'),
              'GH': ('mass_kg', 'inertia_kg_m2'), 'HI': ('mass_kg', 'inertia_kg_m2')}


def _loads(body: Any) -> Loads:
    """Validate the ``loads`` section: masses and inertias >= 0, forces on mobile joints."""
    if not isinstance(body, Mapping):
        raise ConfigError(f'{_LOADS}: expected a mapping, got {body!r}')
    for key in body:
        if key not in _LOADS_KEYS:
            raise ConfigError(f'unknown key {f"{_LOADS}.{key}"!r} '
                              f'(expected {", ".join(_LOADS_KEYS)})')
    gravity = (_point(f'{_LOADS}.gravity_m_s2', body['gravity_m_s2'])
               if 'gravity_m_s2' in body else STANDARD_GRAVITY_M_S2)
    bodies: dict[str, dict[str, Any]] = {}
    for name, keys in _BODY_KEYS.items():
        where = f'{_LOADS}.{name}'
        sub = body.get(name, {})
        if not isinstance(sub, Mapping):
            raise ConfigError(f'{where}: expected a mapping, got {sub!r}')
        for key in sub:
            if key not in keys:
                raise ConfigError(f'unknown key {f"{where}.{key}"!r} (expected {", ".join(keys)})')
        values: dict[str, Any] = {}
        for key, value in sub.items():
            if key == 'cg_mm':
                values[key] = _point(f'{where}.{key}', value)
            else:
                values[key] = _number(f'{where}.{key}', value)
                if values[key] < 0.0:
                    raise ConfigError(f'{where}.{key}: must be >= 0, got {value!r}')
        bodies[name] = values
    return Loads(gravity_m_s2=gravity, block=BlockMass(**bodies['block']),
                 GH=LinkMass(**bodies['GH']), HI=LinkMass(**bodies['HI']),
                 point_forces_N=_point_forces(body.get('point_forces_N', {})),
                 actuator_rated_force_N=(
                     _number(f'{_LOADS}.actuator_rated_force_N', body['actuator_rated_force_N'],
                             positive=True) if 'actuator_rated_force_N' in body else None))


def _point_forces(body: Any) -> tuple[tuple[str, tuple[float, float]], ...]:
    where = f'{_LOADS}.point_forces_N'
    if not isinstance(body, Mapping):
        raise ConfigError(f'{where}: expected a mapping of joint: [fx, fy], got {body!r}')
    mobile = ', '.join(MOBILE_JOINTS)
    forces = []
    for joint, value in body.items():
        if joint in FIXED_JOINTS:
            raise ConfigError(f'{where}.{joint}: {joint} is a fixed joint (a force there goes '
                              f'straight into its reaction); expected a mobile joint: {mobile}')
        if joint not in MOBILE_JOINTS:
            raise ConfigError(f'unknown joint {f"{where}.{joint}"!r} (expected a mobile joint: '
                              f'{mobile})')
        forces.append((str(joint), _point(f'{where}.{joint}', value)))
    return tuple(forces)


def _check_tolerance(where: str, section: str, name: str, tolerance: float, nominal: float
                     ) -> None:
    if tolerance < 0.0:
        raise ConfigError(f'{where}: a tolerance must be >= 0, got {tolerance!r}')
    if section == 'block_angles_deg':
        if tolerance >= _ANGLE_TOLERANCE_LIMIT_DEG:
            raise ConfigError(f'{where}: {tolerance!r} deg is not below '
                              f'{_ANGLE_TOLERANCE_LIMIT_DEG:g} deg')
    elif section != 'fixed_joints_mm':              # a length: links and the actuator's s0
        if tolerance >= nominal:
            raise ConfigError(f'{where}: {tolerance!r} mm is not smaller than the length '
                              f'{name} = {nominal!r}')


def _geometry_from_mapping(data: Any) -> Geometry:
    sec = _sections(data)
    fixed = {k: _point(f'fixed_joints_mm.{k}', v) for k, v in sec['fixed_joints_mm'].items()}
    links = {k: _number(f'links_mm.{k}', v, positive=True) for k, v in sec['links_mm'].items()}
    angles = {k: _number(f'block_angles_deg.{k}', v) for k, v in sec['block_angles_deg'].items()}
    act = sec['actuator']
    s0 = _number('actuator.s0_mm', act['s0_mm'], positive=True)
    rate = _number('actuator.rate_mm_s', act['rate_mm_s'])
    if rate == 0.0:
        raise ConfigError('actuator.rate_mm_s: must be non-zero, got 0')
    stroke_time = _number('actuator.stroke_time_s', act['stroke_time_s'], positive=True)
    gamma_min = _number('dyad.gamma_min_deg', sec['dyad']['gamma_min_deg'])
    if not 0.0 < gamma_min < 90.0:
        raise ConfigError(f'dyad.gamma_min_deg: must lie in (0, 90), got {gamma_min!r}')
    branches = {}
    for joint in ('B', 'H'):
        side = sec['assembly'].get(joint, Geometry.__dataclass_fields__[f'branch_{joint}']
                                   .default)
        if not isinstance(side, str) or side not in BRANCH_SIGN:
            raise ConfigError(f'assembly.{joint}: expected left or right, got {side!r}')
        branches[f'branch_{joint}'] = side
    tolerances = {key: _number(f'indication.{key}', value, positive=key != 'hysteresis_mm')
                  for key, value in sec['indication'].items()}
    if tolerances.get('hysteresis_mm', 0.0) < 0.0:
        raise ConfigError('indication.hysteresis_mm: must be >= 0, got '
                          f'{tolerances["hysteresis_mm"]!r}')
    for a, b in (('A', 'C'), ('A', 'G'), ('C', 'G')):
        if fixed[a] == fixed[b]:
            raise ConfigError(f'fixed_joints_mm: {a} and {b} coincide at {list(fixed[a])}')
    geometry = Geometry(
        A_mm=fixed['A'], C_mm=fixed['C'], G_mm=fixed['G'],
        BC_mm=links['BC'], CD_mm=links['CD'], CI_mm=links['CI'], JE_mm=links['JE'],
        EF_mm=links['EF'], GH_mm=links['GH'], HI_mm=links['HI'], KL_mm=links['KL'],
        theta_deg=angles['theta'], phi_deg=angles['phi'], psi_deg=angles['psi'],
        s0_mm=s0, rate_mm_s=rate, stroke_time_s=stroke_time, gamma_min_deg=gamma_min,
        branch_B=branches['branch_B'], branch_H=branches['branch_H'], **tolerances)
    check_stroke(geometry)
    return geometry


def check_stroke(geometry: Geometry) -> None:
    """Raise :class:`ConfigError` unless the mechanism assembles over the whole stroke.

    Triangle ABC closes on an interval of s, so checking both stroke ends is exact. The dyad
    is checked at the exact extremes of d2 (see :func:`gear_kinematics.model.dyad.d2_extremes`) and
    on a grid of stations.
    """
    d0, b = geometry.AC_mm, geometry.BC_mm
    lo, hi = abs(d0 - b), d0 + b
    for t_s, s in ((0.0, geometry.s0_mm), (geometry.stroke_time_s, geometry.s_end_mm)):
        if not lo < s < hi:
            raise ConfigError(
                f'actuator: s = {s:.3f} mm at t = {t_s:g} s is outside ({lo:.3f}, {hi:.3f}) mm'
                f', where {REASON_ABC}')
    from gear_kinematics.model.dyad import d2_extremes  # dyad builds on kinematics, as does this
    extremes = d2_extremes(geometry)
    stations_s = np.concatenate([np.linspace(0.0, geometry.stroke_time_s, _CHECK_STATIONS),
                                 [extremes.t_max_s, extremes.t_min_s]])
    d2 = d2_mm(geometry, geometry.s_at(stations_s))
    g, h = geometry.GH_mm, geometry.HI_mm
    far = np.flatnonzero(d2 >= g + h)
    near = np.flatnonzero(d2 <= abs(g - h))
    for idx, limit, name in ((far, f'g + h = {g + h:.3f}', 'beyond'),
                             (near, f'|g - h| = {abs(g - h):.3f}', 'below')):
        if idx.size:
            i = int(idx[np.argmin(stations_s[idx])])
            raise ConfigError(
                f'dyad: d2 = {d2[i]:.3f} mm at t = {stations_s[i]:.3f} s (s = '
                f'{geometry.s_at(stations_s[i]):.3f} mm) is {name} {limit} mm: the guiding dyad '
                'GH-HI cannot close')


def load_geometry(path: str | os.PathLike[str] | None = None) -> Geometry:
    """Load and validate a geometry file; ``None`` loads the packaged Table 2 geometry.

    Raises
    ------
    ConfigError
        With one line naming the file and what is wrong with it.
    """
    return load_config(path).geometry


def load_config(path: str | os.PathLike[str] | None = None, *,
                default: str = SOURCE_CONFIG.name) -> Config:
    """Load and validate a geometry file with its tolerances section, if any.

    ``None`` loads the packaged file named ``default`` (e.g. :data:`TOLERANCES_CONFIG_NAME`).

    Raises
    ------
    ConfigError
        With one line naming the file and what is wrong with it.
    """
    file = Path(path) if path is not None else default_config_path(default)
    try:
        text = file.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f'{file}: cannot read: {exc}') from None
    try:
        return config_from_text(text)
    except ConfigError as exc:
        raise ConfigError(f'{file}: {exc}') from None


def config_from_text(text: str) -> Config:
    """Parse and validate the text of a geometry file (YAML 1.2, one document).

    Raises
    ------
    ConfigError
        With one line naming the key (or the line of malformed YAML) and what is wrong; the
        caller prefixes where the text came from.
    """
    return config_from_mapping(parse_yaml(text))


_FLOAT_RANGE_TAGS = ('tag:yaml.org,2002:int', 'tag:yaml.org,2002:float')
_MERGE_TAG = 'tag:yaml.org,2002:merge'                # a << key: it has no value of its own


def parse_yaml(text: str) -> Any:
    """One YAML 1.2 document as plain Python data, or ConfigError (one line, no file).

    The package's one strict YAML reader: geometry files and rig scenarios.
    """
    yaml = YAML(typ='safe', pure=True)
    yaml.composer.warn_double_anchors = False   # a stderr warning: refused below as one line
    try:
        node = yaml.compose(text)
        if node is None:                            # empty, or only comments
            return None
        # Checked on the node tree, before the mapping is built: there each key still has
        # its line, and a number its text.
        _NodeCheck(yaml.constructor).check(node, '')
        return yaml.constructor.construct_document(node)
    except YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ConfigError(f'malformed YAML{where}: {" ".join(problem.split())}') from None
    except ValueError as exc:                       # a scalar of its type out of range
        raise ConfigError(f'malformed YAML: {" ".join(str(exc).split())}') from None


class _NodeCheck:
    """The strict checks of a composed document, each error naming where it is.

    A key given twice in one mapping, an anchor defined twice (YAML 1.2 allows it: the file
    is then read differently by different readers) and a number that overflows to inf.
    """

    def __init__(self, constructor: Any) -> None:
        self.constructor = constructor
        self.seen: set[int] = set()
        self.anchors: dict[str, Node] = {}

    def check(self, node: Node, where: str) -> None:
        if id(node) in self.seen:                   # an alias: checked where it was anchored
            return
        self.seen.add(id(node))
        if node.anchor is not None:
            if node.anchor in self.anchors:
                raise ConfigError(f'duplicate anchor {node.anchor!r} at '
                                  f'{_position(node, self.anchors[node.anchor])}')
            self.anchors[node.anchor] = node
        if isinstance(node, MappingNode):
            self._mapping(node, where)
        elif isinstance(node, SequenceNode):
            for index, item in enumerate(node.value):
                self.check(item, f'{where}[{index}]')
        elif isinstance(node, ScalarNode) and node.tag in _FLOAT_RANGE_TAGS and where:
            try:
                overflows = math.isinf(float(self.constructor.construct_object(node)))
            except (OverflowError, ValueError):     # an int too large for a float or for str
                overflows = True
            if overflows and 'inf' not in node.value.lower():   # not an explicit .inf
                raise ConfigError(f'{where}: expected a finite number, got '
                                  f'{_shown(node.value)} (overflows to inf)')

    def _mapping(self, node: MappingNode, where: str) -> None:
        first: dict[Any, Node] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, ScalarNode):    # left to the schema to refuse
                self.check(value_node, where)
                continue
            # The key as the mapping will hold it: 1 and 0x1, or dyad and 'dyad', are one.
            key = ('<<' if key_node.tag == _MERGE_TAG
                   else self.constructor.construct_object(key_node))
            path = f'{where}.{key}' if where else str(key)
            if key in first:
                raise ConfigError(f'duplicate key {path!r} at {_position(key_node, first[key])}')
            first[key] = key_node
            self.check(value_node, path)


def _position(again: Node, first: Node) -> str:
    """``line 12 (first at line 5)``, with columns when both are on one line."""
    if again.start_mark.line == first.start_mark.line:
        return (f'line {again.start_mark.line + 1}, column {again.start_mark.column + 1} '
                f'(first at line {first.start_mark.line + 1}, column '
                f'{first.start_mark.column + 1})')
    return f'line {again.start_mark.line + 1} (first at line {first.start_mark.line + 1})'


def _shown(text: str, limit: int = 32) -> str:
    """A number's text for a message, cut short when it runs to hundreds of digits."""
    return text if len(text) <= limit else f'{text[:limit - 8]}... ({len(text)} characters)'
