"""The one place where the library's mm and degrees become ROS's SI units (REP 103).

Also defines the seven lower pairs the node reports in sensor_msgs/JointState. Pure Python
and numpy: no ROS import, so the conversion is tested without a ROS graph.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from gear_kinematics.model.kinematics import Solution
from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS, STORAGE_ORDER

M_PER_MM = 1e-3
RAD_PER_DEG = math.pi / 180.0

__all__ = ['JOINT_NAMES', 'M_PER_MM', 'RAD_PER_DEG', 'StateSI', 'lower_pairs', 'state_si']

# Rows of the solver's joint arrays in MOBILE_JOINTS order (B, D, E, F, H, I, J, K, L).
_ROWS = tuple(STORAGE_ORDER.index(name) for name in MOBILE_JOINTS)


class StateSI(NamedTuple):
    """One station of the solution in SI units, ready to copy into messages.

    Joint vectors are lists of (x, y) in MOBILE_JOINTS order, in m, m/s and m/s^2.
    """

    s_m: float
    joint_position: list[float]      # JOINT_NAMES order: m for actuator_ab, rad otherwise
    joint_velocity: list[float]      # m/s, rad/s
    position_m: list[list[float]]
    velocity_m_s: list[list[float]]
    acceleration_m_s2: list[list[float]]
    d2_m: float
    mu_H_rad: float
    mu_B_rad: float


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


def state_si(solution: Solution) -> StateSI:
    """Convert a scalar :class:`Solution` (one station) to SI units."""
    angle = solution.angle_deg.data.tolist()
    rate = solution.angle_rate_deg_s.data.tolist()
    # ANGLES order: alpha, beta, delta, epsilon, nu, lambda, gamma, tau, sigma.
    picks = (0, 1, 2, 4, 5)
    alpha, beta, delta, nu, lam = (angle[i] * RAD_PER_DEG for i in picks)
    rates = tuple(rate[i] * RAD_PER_DEG for i in picks)
    s_m = float(solution.s_mm) * M_PER_MM
    positions, velocities = lower_pairs(alpha, beta, delta, nu, lam, rates,
                                        s_m, float(solution.s_dot_mm_s) * M_PER_MM)
    pos = (solution.position.data * M_PER_MM).tolist()
    vel = (solution.velocity.data * M_PER_MM).tolist()
    acc = (solution.acceleration.data * M_PER_MM).tolist()
    return StateSI(
        s_m=s_m, joint_position=positions, joint_velocity=velocities,
        position_m=[pos[r] for r in _ROWS], velocity_m_s=[vel[r] for r in _ROWS],
        acceleration_m_s2=[acc[r] for r in _ROWS],
        d2_m=float(solution.d2_mm) * M_PER_MM,
        mu_H_rad=float(solution.mu_H_deg) * RAD_PER_DEG,
        mu_B_rad=float(solution.mu_B_deg) * RAD_PER_DEG)
