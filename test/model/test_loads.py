"""The loads section of a geometry file and the Newton-Euler forces along the stroke.

The forces are checked three ways at every station: the virtual power F s_dot + P_external =
dT/dt and the global balance R_A + R_C + R_G + sum m g + sum P = sum m a, both at rounding
level, and against a reference that shares nothing with the closed form: the Newton
positions of :mod:`test_independent_solver` (the linkage as 18 distance and angle
constraints), differenced in time into velocities and accelerations, and the Newton-Euler
equations of the three bodies written about their centres of mass and solved as one generic
9 x 9 linear system per station. That agreement is to 1e-4 of each force's peak magnitude,
on Table 2 with the example loads of msg_configs/landing_gear_loads.yaml, at the stroke of
Table 2 and a 20x faster one, for the constant-rate law and a cosine law (s_ddot != 0).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from pathlib import Path
import re
from typing import Any

import numpy as np
import pytest
from test_independent_solver import _FD_STEP_S, _law, _unpack, branch, newton, TABLE2
import yaml

import gear_kinematics as gk
from gear_kinematics.model.config import (
    config_from_mapping,
    config_from_text,
    default_config_path,
    load_config,
    LOADS_CONFIG_NAME,
)
from gear_kinematics.model.kinematics import solve_scalar
from gear_kinematics.model.loads import (
    BlockMass,
    LinkMass,
    load_constants,
    Loads,
    loads_scalar,
    solve_loads,
    STANDARD_GRAVITY_M_S2,
    stroke_loads,
)
from gear_kinematics.model.topology import FIXED_JOINTS

LOADS_TEXT = default_config_path(LOADS_CONFIG_NAME).read_text()
LOADS_MAPPING: dict[str, Any] = yaml.safe_load(LOADS_TEXT)
EXAMPLE = load_config(default_config_path(LOADS_CONFIG_NAME)).loads
assert EXAMPLE is not None
#: Table 2's stroke 20 times faster: the inertial terms are then of the order of the weights.
FAST = dataclasses.replace(TABLE2, rate_mm_s=20.0 * TABLE2.rate_mm_s,
                           stroke_time_s=TABLE2.stroke_time_s / 20.0)
GEOMETRIES = {'table2': TABLE2, 'table2-20x': FAST}
LAWS = ('constant-rate', 'cosine')
_M = 1e-3                        # m per mm
_STATIONS = 41                   # stations compared with the reference per law
_ROUNDING = 1e-12                # rounding level, relative to the largest term


def _with_loads(**changes: Any) -> dict[str, Any]:
    """The example mapping with ``a__b=value`` set in its loads section (None deletes)."""
    data = copy.deepcopy(LOADS_MAPPING)
    for dotted, value in changes.items():
        target = data['loads']
        *parents, last = dotted.split('__')
        for key in parents:
            target = target[key]
        if value is None:
            del target[last]
        else:
            target[last] = value
    return data


# --- the loads section ---------------------------------------------------------------------------

def test_shipped_example_is_table2_with_the_example_loads() -> None:
    """msg_configs/landing_gear_loads.yaml: the Table 2 geometry and every example value."""
    config = config_from_text(LOADS_TEXT)
    assert config.geometry == TABLE2
    assert config.tolerances is None
    assert config.loads == Loads(
        gravity_m_s2=(0.0, -9.81), block=BlockMass(150.0, (150.0, -800.0), 12.0),
        GH=LinkMass(1.5), HI=LinkMass(1.5), point_forces_N=(('L', (-800.0, 0.0)),),
        actuator_rated_force_N=20000.0)


def test_without_loads_nothing_changes() -> None:
    """A file without the section loads as before: the same geometry, and no loads."""
    config = load_config()
    assert config.loads is None
    assert config.geometry == gk.load_geometry() == TABLE2
    assert tuple(config) == (TABLE2, None, None)


def test_every_key_is_optional_and_missing_masses_are_zero() -> None:
    """`loads: {}` is standard gravity along -Y, no mass and no force: every force is 0."""
    data = copy.deepcopy(LOADS_MAPPING)
    data['loads'] = {}
    loads = config_from_mapping(data).loads
    assert loads == Loads()
    assert loads.gravity_m_s2 == STANDARD_GRAVITY_M_S2 == (0.0, -9.81)
    _, solution = stroke_loads(TABLE2, loads, 50)
    assert not np.any(solution.actuator_force_N)
    for force in (*solution.reaction_N.values(), *solution.pin_N.values()):
        assert not np.any(force)
    assert solution.power_balance_max_rel() == 0.0


@pytest.mark.parametrize(('changes', 'message'), [
    ({'block__mass_kg': -1.0}, r'^loads\.block\.mass_kg: must be >= 0, got -1\.0$'),
    ({'GH__inertia_kg_m2': -0.5}, r'^loads\.GH\.inertia_kg_m2: must be >= 0, got -0\.5$'),
    ({'HI__mass_kg': float('inf')}, r'^loads\.HI\.mass_kg: expected a finite number, got inf$'),
    ({'block__inertia_kg_m2': float('nan')},
     r'^loads\.block\.inertia_kg_m2: expected a finite number, got nan$'),
    ({'block__mass_kg': 'heavy'}, r"^loads\.block\.mass_kg: expected a number, got 'heavy'$"),
    ({'point_forces_N__Z': [1.0, 0.0]},
     r"^unknown joint 'loads\.point_forces_N\.Z' \(expected a mobile joint: B, D, E, F, H, I, "
     r'J, K, L\)$'),
    ({'point_forces_N__A': [1.0, 0.0]},
     r'^loads\.point_forces_N\.A: A is a fixed joint \(a force there goes straight into its '
     r'reaction\); expected a mobile joint: B, D, E, F, H, I, J, K, L$'),
    ({'point_forces_N__L': [1.0]}, r'^loads\.point_forces_N\.L: expected a point \[x, y\]'),
    ({'point_forces_N': [1.0, 2.0]}, r'^loads\.point_forces_N: expected a mapping of joint'),
    ({'wind_N': 3.0}, r"^unknown key 'loads\.wind_N' \(expected gravity_m_s2, block, GH, HI, "
                      r'point_forces_N, actuator_rated_force_N\)$'),
    ({'block__colour': 'red'}, r"^unknown key 'loads\.block\.colour' \(expected mass_kg, cg_mm,"
                               r' inertia_kg_m2\)$'),
    ({'GH__cg_mm': [0.0, 0.0]}, r"^unknown key 'loads\.GH\.cg_mm' \(expected mass_kg, "
                                r'inertia_kg_m2\)$'),
    ({'GH': 1.5}, r'^loads\.GH: expected a mapping, got 1\.5$'),
    ({'gravity_m_s2': [0.0]}, r'^loads\.gravity_m_s2: expected a point \[x, y\]'),
    ({'block__cg_mm': [1.0, float('inf')]},
     r'^loads\.block\.cg_mm\[1\]: expected a finite number, got inf$'),
    ({'actuator_rated_force_N': 0.0}, r'^loads\.actuator_rated_force_N: must be positive'),
])
def test_bad_loads_are_one_line_errors(changes: dict[str, Any], message: str) -> None:
    """Each error of the loads section is one line naming its key (and the value)."""
    with pytest.raises(gk.ConfigError, match=message) as info:
        config_from_mapping(_with_loads(**changes))
    assert '\n' not in str(info.value)


@pytest.mark.parametrize(('text', 'message'), [
    ('loads:\n', r'^{file}: loads: expected a mapping, got None$'),
    ('loads:\n  HI: {mass_kg: .inf}\n',
     r'^{file}: loads\.HI\.mass_kg: expected a finite number, got inf$'),
    ('loads:\n  block: {mass_kg: 1e400}\n',
     r'^{file}: loads\.block\.mass_kg: expected a finite number, got 1e400 \(overflows to inf\)$'),
    ('loads:\n  GH: {mass_kg: 1.0}\n  GH: {mass_kg: 2.0}\n',
     r"^{file}: duplicate key 'loads\.GH' at line \d+ \(first at line \d+\)$"),
])
def test_bad_loads_in_a_file_name_the_file_and_the_key(tmp_path: Path, text: str,
                                                       message: str) -> None:
    """Read through the strict loader, a file's error is one line: the file, then the key."""
    path = tmp_path / 'gear.yaml'
    path.write_text(default_config_path().read_text() + text, encoding='utf-8')
    with pytest.raises(gk.ConfigError, match=message.format(file=re.escape(str(path)))):
        load_config(path)


# --- the mechanics -------------------------------------------------------------------------------

def _block_cg_weights(geometry: gk.Geometry, cg_mm: tuple[float, float]) -> tuple[float, float]:
    """(l1, l2) with CG = C + l1 (B - C) + l2 (D - C) at wheel-down, so at every station."""
    down = gk.solve(geometry, geometry.s0_mm)
    c = np.asarray(geometry.C_mm)
    basis = np.column_stack([down.position['B'] - c, down.position['D'] - c])
    l1, l2 = np.linalg.solve(basis, np.asarray(cg_mm) - c)
    return float(l1), float(l2)


def _global_residual(geometry: gk.Geometry, loads: Loads, s: np.ndarray, sd: Any, sdd: Any
                     ) -> tuple[np.ndarray, float]:
    """R_A + R_C + R_G + sum m g + sum P - sum m a at every station (N), and its scale."""
    forces = solve_loads(geometry, loads, s, sd, sdd)
    kin = gk.solve(geometry, s, sd, sdd)
    acc = {j: kin.acceleration[j] * _M for j in gk.MOBILE_JOINTS}
    l1, l2 = _block_cg_weights(geometry, loads.block.cg_mm or geometry.C_mm)
    a_cg = {'block': l1 * acc['B'] + l2 * acc['D'], 'GH': 0.5 * acc['H'],
            'HI': 0.5 * (acc['H'] + acc['I'])}
    masses = {'block': loads.block.mass_kg, 'GH': loads.GH.mass_kg, 'HI': loads.HI.mass_kg}
    gravity = np.asarray(loads.gravity_m_s2)
    terms = [forces.reaction_N[j] for j in FIXED_JOINTS]
    terms += [np.broadcast_to(m * gravity, s.shape + (2,)) for m in masses.values()]
    terms += [np.broadcast_to(np.asarray(p), s.shape + (2,)) for _, p in loads.point_forces_N]
    terms += [-masses[body] * a for body, a in a_cg.items()]
    scale = max(float(np.max(np.abs(t))) for t in terms)
    return sum(terms), scale


def _laws(geometry: gk.Geometry, stations: int = 500) -> dict[str, tuple[np.ndarray, ...]]:
    t = np.linspace(0.0, geometry.stroke_time_s, stations)
    out = {}
    for kind in LAWS:
        law = _law(geometry, kind)
        out[kind] = (law.s(t), law.s_dot(t), law.s_ddot(t))
    return out


@pytest.mark.parametrize('name', GEOMETRIES)
def test_virtual_power_and_global_balance_hold_at_every_station(name: str) -> None:
    """F s_dot + P_external = dT/dt and the global force balance, to rounding, at 500 stations.

    On Table 2 with the example loads, at its stroke and a 20x faster one, for the
    constant-rate law and a cosine law whose s_ddot is not zero.
    """
    geometry = GEOMETRIES[name]
    for kind, (s, sd, sdd) in _laws(geometry).items():
        forces = solve_loads(geometry, EXAMPLE, s, sd, sdd)
        assert forces.power_balance_max_rel() <= _ROUNDING, kind
        residual, scale = _global_residual(geometry, EXAMPLE, s, sd, sdd)
        assert np.max(np.abs(residual)) <= _ROUNDING * scale, kind


def test_actuator_reaction_is_f_along_the_actuator() -> None:
    """R_A = F u with u = (B - A) / |B - A|; F is positive in compression for the example."""
    s = TABLE2.s_at(np.linspace(0.0, TABLE2.stroke_time_s, 200))
    forces = solve_loads(TABLE2, EXAMPLE, s, TABLE2.rate_mm_s)
    u = (gk.solve(TABLE2, s).position['B'] - np.asarray(TABLE2.A_mm)) / s[:, None]
    np.testing.assert_allclose(forces.reaction_N['A'], forces.actuator_force_N[:, None] * u,
                               rtol=1e-13, atol=1e-12)
    assert np.all(forces.actuator_force_N > 0.0)   # holding the gear leg up: a push


def test_a_force_at_b_along_the_actuator_is_carried_by_the_actuator_alone() -> None:
    """By hand: a push P toward A at B, nothing else, gives F = P, R_A = P u and R_C = 0."""
    s = TABLE2.s_at(np.linspace(0.0, TABLE2.stroke_time_s, 7))
    push_n = 1234.5
    for i, s_mm in enumerate(s):
        b = gk.solve(TABLE2, float(s_mm)).position['B']
        u = (b - np.asarray(TABLE2.A_mm)) / s_mm
        loads = Loads(gravity_m_s2=(0.0, 0.0), point_forces_N=(('B', tuple(-push_n * u)),))
        forces = solve_loads(TABLE2, loads, [s_mm])
        assert forces.actuator_force_N[0] == pytest.approx(push_n, rel=1e-12), i
        np.testing.assert_allclose(forces.reaction_N['C'][0], 0.0, atol=1e-9 * push_n)
        np.testing.assert_allclose(forces.reaction_N['G'][0], 0.0, atol=0.0)


def test_holds_are_static_and_match_virtual_work() -> None:
    """At s_dot = 0 the forces are static: F = -P_external / s_dot, by virtual work.

    P_external is the power of the weights and point forces over the closed-form velocities
    of any s_dot (here 1 mm/s): with no inertia, F s_dot + P_external = 0.
    """
    s = TABLE2.s_at(np.linspace(0.0, TABLE2.stroke_time_s, 100))
    static = solve_loads(TABLE2, EXAMPLE, s)
    moving = solve_loads(TABLE2, EXAMPLE, s, 1.0)
    virtual_work = -moving.external_power_W / (1.0 * _M)
    np.testing.assert_allclose(static.actuator_force_N, virtual_work, rtol=1e-12)
    assert not np.any(static.kinetic_power_W)


def test_the_guiding_dyad_carries_only_its_own_weight_and_inertia() -> None:
    """The guiding dyad, an Assur group adding no constraint on the block, carries its own.

    Whatever loads the block moves neither R_G nor the dyad's pin forces, and a massless
    dyad carries no force at all.
    """
    s, sd, sdd = _laws(FAST, 200)['cosine']
    base = solve_loads(FAST, EXAMPLE, s, sd, sdd)
    other_block = dataclasses.replace(
        EXAMPLE, block=BlockMass(400.0, (300.0, -600.0), 30.0),
        point_forces_N=(('L', (2500.0, -700.0)), ('E', (0.0, 900.0)), ('I', (-50.0, 10.0))))
    changed = solve_loads(FAST, other_block, s, sd, sdd)
    assert not np.allclose(changed.actuator_force_N, base.actuator_force_N)
    np.testing.assert_array_equal(changed.reaction_N['G'], base.reaction_N['G'])
    np.testing.assert_array_equal(changed.pin_N['H'], base.pin_N['H'])
    np.testing.assert_array_equal(changed.pin_N['I'], base.pin_N['I'])
    massless = dataclasses.replace(other_block, GH=LinkMass(), HI=LinkMass())
    free = solve_loads(FAST, massless, s, sd, sdd)
    for force in (free.reaction_N['G'], free.pin_N['H'], free.pin_N['I']):
        assert not np.any(force)


def test_scalar_path_is_the_array_path() -> None:
    """loads_scalar on solve_scalar's state gives the forces of solve_loads at that station."""
    s, sd, sdd = _laws(FAST, 25)['cosine']
    array = solve_loads(FAST, EXAMPLE, s, sd, sdd)
    constants = load_constants(FAST, EXAMPLE)
    for i in range(s.shape[0]):
        one = loads_scalar(constants, solve_scalar(FAST, float(s[i]), float(sd[i]),
                                                   float(sdd[i])))
        assert isinstance(one.actuator_force_N, float)
        scale = max(abs(float(array.actuator_force_N[i])), 1.0)
        assert one.actuator_force_N == pytest.approx(array.actuator_force_N[i], abs=1e-12 * scale)
        for j, joint in enumerate(('A', 'C', 'G')):
            np.testing.assert_allclose(one.reaction_N[j], array.reaction_N[joint][i],
                                       rtol=0, atol=1e-12 * scale)
        for j, joint in enumerate(('H', 'I')):
            np.testing.assert_allclose(one.pin_N[j], array.pin_N[joint][i], rtol=0,
                                       atol=1e-12 * scale)


def test_an_assembly_error_names_the_station_of_the_whole_call() -> None:
    """Past the first pass of stations, the failing station is still counted from 0."""
    s = np.full(70_001, TABLE2.s0_mm)
    s[70_000] = 10.0 * TABLE2.s0_mm
    with pytest.raises(gk.AssemblyError) as info:
        solve_loads(TABLE2, EXAMPLE, s)
    assert info.value.station == 70_000
    assert info.value.loop is not None


# --- the independent reference -------------------------------------------------------------------

def _unwrap(a: np.ndarray) -> np.ndarray:
    return np.unwrap(a, axis=0)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


@functools.lru_cache(maxsize=None)
def reference(name: str, kind: str) -> dict[str, np.ndarray]:
    """F, R_A, R_C, R_G from Newton positions and a generic linear solve of Newton-Euler.

    The positions at t + m h (m = -2..2) are solved from the constraints alone; the centres
    of mass and the angles of the three bodies are differenced in time (Richardson, as the
    kinematic reference does), the step scaled with the stroke's speed; the equations are
    the forces and the moments about each body's centre of mass, unknowns F, R_C, R_G, the
    force of GH on HI at H and of the block on HI at I.
    """
    geometry = GEOMETRIES[name]
    law = _law(geometry, kind)
    s_path, x_path = branch('table2')             # the same s range at any speed
    t = np.linspace(0.0, geometry.stroke_time_s, _STATIONS)
    h = _FD_STEP_S * TABLE2.rate_mm_s / geometry.rate_mm_s
    guess = np.array([np.interp(law.s(t), s_path, row) for row in x_path])
    x0 = newton(geometry, law.s(t), guess)
    at = {m: _unpack(newton(geometry, law.s(t + m * h), x0) if m else x0) for m in range(-2, 3)}
    down = _unpack(x_path[:, :1])                 # Newton at s0, wheel-down
    A, C, G = (np.asarray(p) * _M for p in (geometry.A_mm, geometry.C_mm, geometry.G_mm))
    loads = EXAMPLE
    cg0 = np.asarray(loads.block.cg_mm) * _M
    b_down = down['B'][0] * _M - C
    theta0 = math.atan2(b_down[1], b_down[0])

    def bodies(p: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        q = {j: v * _M for j, v in p.items()}
        theta = np.arctan2(q['B'][:, 1] - C[1], q['B'][:, 0] - C[0])
        c, s = np.cos(theta - theta0), np.sin(theta - theta0)
        r = cg0 - C
        return {'block': C + np.column_stack([c * r[0] - s * r[1], s * r[0] + c * r[1]]),
                'GH': 0.5 * (G + q['H']), 'HI': 0.5 * (q['H'] + q['I']),
                'th_block': theta, 'th_GH': np.arctan2(*(q['H'] - G).T[::-1]),
                'th_HI': np.arctan2(*(q['H'] - q['I']).T[::-1]), **q}

    b = {m: bodies(p) for m, p in at.items()}
    # Angles unwrapped across the five instants of each station (steps far below pi).
    for key in ('th_block', 'th_GH', 'th_HI'):
        stacked = _unwrap(np.array([b[m][key] for m in range(-2, 3)]))
        for m in range(-2, 3):
            b[m][key] = stacked[m + 2]

    def accel(key: str) -> np.ndarray:
        return (16.0 * (b[1][key] + b[-1][key]) - (b[2][key] + b[-2][key])
                - 30.0 * b[0][key]) / (12.0 * h * h)

    p0 = b[0]
    grav = np.asarray(loads.gravity_m_s2)
    m_b, m1, m2 = loads.block.mass_kg, loads.GH.mass_kg, loads.HI.mass_kg
    j_b = loads.block.inertia_kg_m2
    j1 = m1 * (geometry.GH_mm * _M) ** 2 / 12.0
    j2 = m2 * (geometry.HI_mm * _M) ** 2 / 12.0
    forces = dict(loads.point_forces_N)
    u = (p0['B'] - A) / np.linalg.norm(p0['B'] - A, axis=1)[:, None]
    n = t.shape[0]
    # Unknowns: F, R_C (x, y), R_G (x, y), Q (x, y) on HI at H, S (x, y) on HI at I.
    mat = np.zeros((n, 9, 9))
    rhs = np.zeros((n, 9))

    def moment_row(row: int, col: int, arm: np.ndarray, sign: float = 1.0) -> None:
        """Add sign * arm x (x, y) of the unknown pair at ``col`` to equation ``row``."""
        mat[:, row, col] += -sign * arm[:, 1]
        mat[:, row, col + 1] += sign * arm[:, 0]

    cb, c1, c2 = p0['block'], p0['GH'], p0['HI']
    # Block: F u + R_C - S + sum P + m g = m a; moments about its centre of mass.
    mat[:, 0, 0], mat[:, 1, 0] = u[:, 0], u[:, 1]
    mat[:, 0, 1] = mat[:, 1, 2] = 1.0
    mat[:, 0, 7] = mat[:, 1, 8] = -1.0
    block_forces = [(j, f) for j, f in forces.items() if j != 'H']
    rhs[:, 0:2] = m_b * (accel('block') - grav) - sum(np.asarray(f) for _, f in block_forces)
    mat[:, 2, 0] = _cross(p0['B'] - cb, u)
    moment_row(2, 1, C - cb)
    moment_row(2, 7, p0['I'] - cb, -1.0)
    rhs[:, 2] = j_b * accel('th_block') - sum(
        _cross(p0[j] - cb, np.broadcast_to(f, (n, 2))) for j, f in block_forces)
    # GH: R_G - Q + m g = m a; moments about its centre.
    mat[:, 3, 3] = mat[:, 4, 4] = 1.0
    mat[:, 3, 5] = mat[:, 4, 6] = -1.0
    rhs[:, 3:5] = m1 * (accel('GH') - grav)
    moment_row(5, 3, G - c1)
    moment_row(5, 5, p0['H'] - c1, -1.0)
    rhs[:, 5] = j1 * accel('th_GH')
    # HI: Q + S + P_H + m g = m a; moments about its centre.
    p_h = np.asarray(forces.get('H', (0.0, 0.0)))
    mat[:, 6, 5] = mat[:, 7, 6] = 1.0
    mat[:, 6, 7] = mat[:, 7, 8] = 1.0
    rhs[:, 6:8] = m2 * (accel('HI') - grav) - p_h
    moment_row(8, 5, p0['H'] - c2)
    moment_row(8, 7, p0['I'] - c2)
    rhs[:, 8] = j2 * accel('th_HI') - _cross(p0['H'] - c2, np.broadcast_to(p_h, (n, 2)))
    x = np.linalg.solve(mat, rhs[..., None])[..., 0]
    return {'s_mm': law.s(t), 's_dot_mm_s': law.s_dot(t), 's_ddot_mm_s2': law.s_ddot(t),
            'F': x[:, 0], 'A': x[:, :1] * u, 'C': x[:, 1:3], 'G': x[:, 3:5]}


@pytest.mark.parametrize('kind', LAWS)
@pytest.mark.parametrize('name', GEOMETRIES)
def test_forces_match_the_independent_reference(name: str, kind: str) -> None:
    """F, R_A, R_C and R_G agree with the independent reference to 1e-4 of their peak.

    At every station, on Table 2 with the example loads, at its stroke and 20x faster.
    """
    ref = reference(name, kind)
    forces = solve_loads(GEOMETRIES[name], EXAMPLE, ref['s_mm'], ref['s_dot_mm_s'],
                         ref['s_ddot_mm_s2'])
    peak = np.max(np.abs(forces.actuator_force_N))
    assert np.max(np.abs(forces.actuator_force_N - ref['F'])) <= 1e-4 * peak
    for joint in ('A', 'C', 'G'):
        closed = forces.reaction_N[joint]
        peak = np.max(np.linalg.norm(closed, axis=1))
        error = np.max(np.linalg.norm(closed - ref[joint], axis=1))
        assert error <= 1e-4 * peak, (joint, error, peak)


def test_the_fast_stroke_is_dominated_by_inertia_somewhere() -> None:
    """At 20x the speed the inertial terms matter: F moves by more than 10 % of its peak."""
    s, sd, sdd = _laws(FAST, 500)['constant-rate']
    fast = solve_loads(FAST, EXAMPLE, s, sd, sdd).actuator_force_N
    slow = solve_loads(FAST, EXAMPLE, s).actuator_force_N
    assert np.max(np.abs(fast - slow)) > 0.1 * np.max(np.abs(slow))
