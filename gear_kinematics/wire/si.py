"""The one place where the library's mm, degrees and ns become ROS's SI units (REP 103).

Also defines the seven lower pairs the node reports in sensor_msgs/JointState. Plain floats
and :mod:`math` on the node's per-sample path (:func:`state_si`); no ROS import, so the
conversion is tested without a ROS graph.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from gear_kinematics.model.kinematics import FloatArray, ScalarSolution, Solution
from gear_kinematics.model.topology import ANGLES, JOINT_NAMES, MOBILE_JOINTS, STORAGE_ORDER

M_PER_MM = 1e-3
RAD_PER_DEG = math.pi / 180.0
NS_PER_S = 1_000_000_000

__all__ = ['JOINT_NAMES', 'M_PER_MM', 'NS_PER_S', 'RAD_PER_DEG', 'StateSI', 'lower_pairs',
           'split_stamp', 'state_si']

# Rows of the solver's joint arrays in MOBILE_JOINTS order (B, D, E, F, H, I, J, K, L).
_ROWS = tuple(STORAGE_ORDER.index(name) for name in MOBILE_JOINTS)
# The five Table 2 directions the lower pairs are built from, in the solver's angle order.
_PICKS = tuple(ANGLES.index(name) for name in ('alpha', 'beta', 'delta', 'nu', 'lambda'))


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of builtin_interfaces/Time for a time in ns (floor, as rclpy's Time)."""
    return divmod(stamp_ns, NS_PER_S)


def _pairs(flat: list[float]) -> list[list[float]]:
    return [flat[i:i + 2] for i in range(0, len(flat), 2)]


class StateSI(NamedTuple):
    """One station of the solution in SI units, ready to copy into messages.

    Joint vectors are flat lists x0, y0, x1, y1, ... in MOBILE_JOINTS order, in m, m/s and
    m/s^2 (``*_xy_*``); :attr:`position_m` and its kin give them as [x, y] pairs.
    """

    s_m: float
    joint_position: list[float]      # JOINT_NAMES order: m for actuator_ab, rad otherwise
    joint_velocity: list[float]      # m/s, rad/s
    position_xy_m: list[float]
    velocity_xy_m_s: list[float]
    acceleration_xy_m_s2: list[float]
    d2_m: float
    mu_H_rad: float
    mu_B_rad: float

    @property
    def position_m(self) -> list[list[float]]:
        """[x, y] of each mobile joint, m."""
        return _pairs(self.position_xy_m)

    @property
    def velocity_m_s(self) -> list[list[float]]:
        """[x, y] velocity of each mobile joint, m/s."""
        return _pairs(self.velocity_xy_m_s)

    @property
    def acceleration_m_s2(self) -> list[list[float]]:
        """[x, y] acceleration of each mobile joint, m/s^2."""
        return _pairs(self.acceleration_xy_m_s2)


def _wrap_rad(angle: float) -> float:
    """Wrap an angle in rad to (-pi, pi]."""
    return angle - 2.0 * math.pi * math.ceil((angle - math.pi) / (2.0 * math.pi))


def _interior(from_rad: float, to_rad: float, from_rate: float, to_rate: float
              ) -> tuple[float, float]:
    """Unsigned angle between two directions and its rate, in rad and rad/s."""
    signed = _wrap_rad(to_rad - from_rad)
    return abs(signed), math.copysign(1.0, signed) * (to_rate - from_rate)


def lower_pairs(alpha: float, beta: float, delta: float, nu: float, lam: float,
                rates: tuple[float, float, float, float, float], s_m: float, s_dot_m_s: float
                ) -> tuple[list[float], list[float]]:
    """Positions and velocities of :data:`JOINT_NAMES` from the Table 2 directions (rad).

    alpha is B->A, beta C->B, delta C->I, nu H->G and lambda I->H; ``rates`` holds their
    time derivatives in the same order (rad/s).
    """
    a_dot, b_dot, d_dot, n_dot, l_dot = rates
    pi = math.pi
    joint_b = _interior(alpha, beta + pi, a_dot, b_dot)      # B->A to B->C
    joint_i = _interior(delta + pi, lam, d_dot, l_dot)       # I->C to I->H
    joint_h = _interior(nu, lam + pi, n_dot, l_dot)          # H->G to H->I
    positions = [s_m, _wrap_rad(alpha + pi), _wrap_rad(beta), _wrap_rad(nu + pi),
                 joint_b[0], joint_i[0], joint_h[0]]
    velocities = [s_dot_m_s, a_dot, b_dot, n_dot, joint_b[1], joint_i[1], joint_h[1]]
    return positions, velocities


def _flat_si(rows: list[tuple[float, float]] | list[list[float]]) -> list[float]:
    m = M_PER_MM
    out: list[float] = []
    for r in _ROWS:
        x, y = rows[r]
        out += (x * m, y * m)
    return out


def state_si(solution: ScalarSolution | Solution) -> StateSI:
    """Convert one station to SI units.

    ``solution`` is :func:`~gear_kinematics.model.kinematics.solve_scalar`'s result (the
    node's path, plain floats) or a scalar :class:`Solution`.
    """
    if isinstance(solution, Solution):
        solution = ScalarSolution(
            float(solution.s_mm), float(solution.s_dot_mm_s), float(solution.s_ddot_mm_s2),
            solution.position.data.tolist(), solution.velocity.data.tolist(),
            solution.acceleration.data.tolist(), solution.angle_deg.data.tolist(),
            solution.angle_rate_deg_s.data.tolist(), float(solution.d2_mm),
            float(solution.d2_rate_mm_s), float(solution.mu_H_deg), float(solution.mu_B_deg))
    angle = solution.angle_deg
    rate = solution.angle_rate_deg_s
    k = RAD_PER_DEG
    i_a, i_b, i_d, i_n, i_l = _PICKS
    s_m = solution.s_mm * M_PER_MM
    positions, velocities = lower_pairs(
        angle[i_a] * k, angle[i_b] * k, angle[i_d] * k, angle[i_n] * k, angle[i_l] * k,
        (rate[i_a] * k, rate[i_b] * k, rate[i_d] * k, rate[i_n] * k, rate[i_l] * k),
        s_m, solution.s_dot_mm_s * M_PER_MM)
    return StateSI(
        s_m, positions, velocities, _flat_si(solution.position), _flat_si(solution.velocity),
        _flat_si(solution.acceleration), solution.d2_mm * M_PER_MM,
        solution.mu_H_deg * RAD_PER_DEG, solution.mu_B_deg * RAD_PER_DEG)


def joint_states_si(solution: Solution) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities of :data:`JOINT_NAMES` at N stations, each shape (N, 7).

    The vectorised :func:`lower_pairs`, read off the topology's table
    (:data:`~gear_kinematics.model.topology.LOWER_PAIRS` and ``DIRECTIONS``) with the same
    operations in the same order: m and m/s for actuator_ab; rad and rad/s for the angles,
    in (-pi, pi] for a direction and [0, pi] for an interior angle. The offline analysis and
    the benchmarks use it; the node uses the scalar path.
    """
    import numpy as np

    from gear_kinematics.model import topology

    pi = math.pi
    angle = {d.angle: np.asarray(solution.angle_deg[d.angle]) * RAD_PER_DEG
             for d in topology.DIRECTIONS}
    rate = {d.angle: np.asarray(solution.angle_rate_deg_s[d.angle]) * RAD_PER_DEG
            for d in topology.DIRECTIONS}

    def direction(tail: str, head: str) -> tuple[FloatArray, FloatArray]:
        for d in topology.DIRECTIONS:
            if (d.tail, d.head) == (tail, head):
                return angle[d.angle], rate[d.angle]
            if (d.head, d.tail) == (tail, head):
                return angle[d.angle] + pi, rate[d.angle]
        raise KeyError(f'no Table 2 direction {tail}->{head}')

    def wrap(value: FloatArray) -> FloatArray:
        return np.asarray(value - 2.0 * pi * np.ceil((value - pi) / (2.0 * pi)))

    s_mm = np.asarray(solution.s_mm, dtype=float)
    positions: list[FloatArray] = []
    velocities: list[FloatArray] = []
    for pair in topology.LOWER_PAIRS:
        if pair.kind == 'prismatic':
            positions.append(s_mm * M_PER_MM)
            velocities.append(np.broadcast_to(np.asarray(solution.s_dot_mm_s, dtype=float),
                                              s_mm.shape) * M_PER_MM)
        elif pair.kind == 'absolute':
            heading, heading_rate = direction(pair.at, pair.first)
            positions.append(wrap(heading))
            velocities.append(heading_rate)
        else:
            first, first_rate = direction(pair.at, pair.first)
            second, second_rate = direction(pair.at, pair.second)
            signed = wrap(second - first)
            positions.append(np.abs(signed))
            velocities.append(np.copysign(1.0, signed) * (second_rate - first_rate))
    return np.stack(positions, axis=1), np.stack(velocities, axis=1)
