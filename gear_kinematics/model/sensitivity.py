"""Exact first-order sensitivities of the dyad's margins to every geometry parameter.

The derivatives are complex-step derivatives of the one closed-form kernel
(:func:`gear_kinematics.model.kinematics.solve_stations`): each of the 18 parameters of
:data:`PARAMETERS` gets an infinitesimal imaginary step in its own row of a batch of
geometries, and the kernel, whose every operation is complex-safe, carries the derivative in
the imaginary part, exact to rounding (no subtraction, so no step-size trade-off).

A station is an instant of the stroke, s = s0 + rate t, so moving s0 moves the station with
it: the derivative with respect to ``s0_mm`` is dQ/ds at the station. At wheel-down (s = s0)
that is the derivative of the wheel-down state.

With the ``loads`` section of a geometry file, :func:`peak_force_sensitivity` differentiates
the peak actuator force over the stroke, max |F| (:data:`PEAK_FORCE`), the same way: the
complex step runs on through the Newton-Euler solve of :mod:`gear_kinematics.model.loads`,
whose arithmetic is complex-safe too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError, Loop
from gear_kinematics.model.dyad import d2_extremes
from gear_kinematics.model.geometry import block_offsets, BRANCH_SIGN, Geometry, SolverConstants
from gear_kinematics.model.kernel import solve_stations
from gear_kinematics.model.loads import (
    batch_load_constants,
    LoadConstants,
    Loads,
    station_actuator_force,
    stroke_loads,
)
from gear_kinematics.model.topology import BLOCK_JOINTS, DYAD_JOINT, STORAGE_ORDER

FloatArray = npt.NDArray[np.float64]

#: The parameters of a geometry that manufacturing moves, in mm and degrees.
PARAMETERS = (
    'A_x_mm', 'A_y_mm', 'C_x_mm', 'C_y_mm', 'G_x_mm', 'G_y_mm',
    'BC_mm', 'CD_mm', 'CI_mm', 'JE_mm', 'EF_mm', 'GH_mm', 'HI_mm', 'KL_mm',
    'theta_deg', 'phi_deg', 'psi_deg', 's0_mm',
)
#: The quantities differentiated at a station, in their units (mm, degrees).
QUANTITIES = (
    'd2_mm', 'mu_H_deg', 'mu_B_deg', 'stretch_margin_mm', 'fold_margin_mm',
    'H_x_mm', 'H_y_mm', 'F_x_mm', 'F_y_mm',
)
#: The critical stations reported without an explicit length, in order.
STATION_NAMES = ('wheel_down', 'd2_min', 'mu_H_max', 'mu_H_min')

_STEP = 1e-30                     # the complex step: far below rounding, never subtracted
_H_ROW = STORAGE_ORDER.index(DYAD_JOINT)
_F_ROW = STORAGE_ORDER.index('F')
_B_ROW = STORAGE_ORDER.index('B')
_FIXED = {'A_x_mm': ('A_mm', 0), 'A_y_mm': ('A_mm', 1), 'C_x_mm': ('C_mm', 0),
          'C_y_mm': ('C_mm', 1), 'G_x_mm': ('G_mm', 0), 'G_y_mm': ('G_mm', 1)}


def parameter_values(geometry: Geometry) -> dict[str, float]:
    """The value of every parameter of :data:`PARAMETERS` in ``geometry`` (mm, degrees)."""
    out = {}
    for name in PARAMETERS:
        if name in _FIXED:
            field, axis = _FIXED[name]
            out[name] = float(getattr(geometry, field)[axis])
        else:
            out[name] = float(getattr(geometry, name))
    return out


class _Block(NamedTuple):
    """The block's dimensions as arrays, in the attribute names :func:`block_offsets` reads."""

    BC_mm: Any
    CD_mm: Any
    CI_mm: Any
    JE_mm: Any
    EF_mm: Any
    KL_mm: Any
    theta_deg: Any
    phi_deg: Any
    psi_deg: Any


def batch_constants(geometry: Geometry, values: Mapping[str, npt.ArrayLike]
                    ) -> SolverConstants:
    """Solver constants of many geometries at once, one per row.

    Parameters
    ----------
    geometry : Geometry
        Supplies the assembly branches (and nothing else).
    values : mapping
        Every name of :data:`PARAMETERS` except ``s0_mm`` (which sets stations, not
        constants) -> array, real or complex, all of one shape, e.g. (geometries, 1) to
        broadcast against stations of shape (geometries, stations).

    Returns
    -------
    SolverConstants
        Whose fields are arrays of that shape, for
        :func:`gear_kinematics.model.kinematics.solve_stations`.
    """
    v = {name: np.asarray(values[name]) for name in PARAMETERS if name != 's0_mm'}
    ax, ay, cx, cy = v['A_x_mm'], v['A_y_mm'], v['C_x_mm'], v['C_y_mm']
    d0 = np.sqrt((cx - ax) ** 2 + (cy - ay) ** 2)   # Eq. (5); sqrt, not hypot: complex-safe
    block = _Block(*(v[name] for name in _Block._fields))
    offsets = block_offsets(block, np)
    shape = np.broadcast_shapes(*(a.shape for a in v.values()))

    def full(a: Any) -> Any:
        return np.broadcast_to(a, shape)

    return SolverConstants(
        ax=full(ax), ay=full(ay), cx=full(cx), cy=full(cy),
        gx=full(v['G_x_mm']), gy=full(v['G_y_mm']),
        ux=full((cx - ax) / d0), uy=full((cy - ay) / d0), d0=full(d0),
        b=full(v['BC_mm']), b2=full(v['BC_mm'] ** 2), g2=full(v['GH_mm'] ** 2),
        h2=full(v['HI_mm'] ** 2),
        sign_b=BRANCH_SIGN[geometry.branch_B], sign_h=BRANCH_SIGN[geometry.branch_H],
        delta_off_rad=full((v['theta_deg'] - v['phi_deg']) * (np.pi / 180.0)),
        delta_off_deg=full(v['theta_deg'] - v['phi_deg']),
        phi_deg=full(v['phi_deg']), psi_deg=full(v['psi_deg']),
        offsets=tuple((full(offsets[name][0]), full(offsets[name][1]))
                      for name in BLOCK_JOINTS),
    )


def station_quantities(state: Any, values: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`QUANTITIES` from a kernel state and the parameters it was solved with.

    Works for real and complex arrays alike (|g - h| is continued as (g - h) sign(Re)).
    """
    g, h = np.asarray(values['GH_mm']), np.asarray(values['HI_mm'])
    diff = g - h
    d2 = state.d2_mm
    return {
        'd2_mm': d2, 'mu_H_deg': state.mu_H_deg, 'mu_B_deg': state.mu_B_deg,
        'stretch_margin_mm': g + h - d2,
        'fold_margin_mm': d2 - np.where(np.real(diff) < 0.0, -diff, diff),
        'H_x_mm': state.position[_H_ROW, 0], 'H_y_mm': state.position[_H_ROW, 1],
        'F_x_mm': state.position[_F_ROW, 0], 'F_y_mm': state.position[_F_ROW, 1],
    }


@dataclass(frozen=True)
class Sensitivity:
    """The quantities at one station and their derivatives.

    ``value[Q]`` is in Q's unit; ``d[Q][P]`` is dQ/dP per mm or per degree of P.
    """

    s_mm: float
    value: Mapping[str, float]
    d: Mapping[str, Mapping[str, float]]

    def json_quantities(self) -> dict[str, Any]:
        """``{Q: {"value": v, "d": {PARAM: dQ/dPARAM}}}``."""
        return {q: {'value': self.value[q], 'd': dict(self.d[q])} for q in QUANTITIES}


class Station(NamedTuple):
    """A named instant of the stroke: time from wheel-down (s) and actuator length (mm)."""

    name: str
    t_s: float
    s_mm: float


def sensitivities(geometry: Geometry, s_mm: npt.ArrayLike) -> tuple[Sensitivity, ...]:
    """:func:`sensitivity` at each of the lengths ``s_mm`` (shape (K,)), in one kernel pass."""
    s = np.atleast_1d(np.asarray(s_mm, dtype=float))
    if s.ndim != 1 or not np.all(np.isfinite(s)):
        raise ValueError(f's_mm must be finite lengths of shape (K,), got {s_mm!r}')
    nominal, values = _stepped(geometry)
    stations = s[None, :] + values['s0_mm'] - nominal['s0_mm']   # the station moves with s0
    state = solve_stations(batch_constants(geometry, values), stations)
    if not state.ok.all():
        bad = int(np.argmin(state.ok.all(axis=0)))
        loop = Loop.ABC if _abc_open(geometry, float(s[bad])) else Loop.DYAD
        raise AssemblyError(bad, float(s[bad]), loop)
    quantities = {q: np.broadcast_to(a, stations.shape)
                  for q, a in station_quantities(state, values).items()}
    out = []
    for k in range(s.shape[0]):
        out.append(Sensitivity(
            s_mm=float(s[k]),
            value={q: float(a[0, k].real) for q, a in quantities.items()},
            d={q: {p: float(a[i, k].imag / _STEP) for i, p in enumerate(PARAMETERS)}
               for q, a in quantities.items()}))
    return tuple(out)


def _stepped(geometry: Geometry) -> tuple[dict[str, float], dict[str, Any]]:
    """The nominal parameters, and one complex column per parameter with its row stepped."""
    nominal = parameter_values(geometry)
    rows = len(PARAMETERS)
    values: dict[str, Any] = {}
    for i, name in enumerate(PARAMETERS):
        column = np.full((rows, 1), nominal[name], dtype=complex)
        column[i] += 1j * _STEP                      # row i differentiates parameter i
        values[name] = column
    return nominal, values


def _abc_open(geometry: Geometry, s_mm: float) -> bool:
    d0, b = geometry.AC_mm, geometry.BC_mm
    return not abs(d0 - b) < s_mm < d0 + b      # triangle ABC closes on this interval


def sensitivity(geometry: Geometry, s_mm: float) -> Sensitivity:
    """Exact first-order derivatives of the :data:`QUANTITIES` at one actuator length.

    Parameters
    ----------
    geometry : Geometry
        The nominal mechanism.
    s_mm : float
        The actuator length of the station, in mm.

    Returns
    -------
    Sensitivity
        Values and derivatives with respect to every name of :data:`PARAMETERS`; for
        ``s0_mm``, dQ/ds at the station (see the module docstring).

    Raises
    ------
    AssemblyError
        If the linkage cannot assemble at ``s_mm``.
    """
    return sensitivities(geometry, [float(s_mm)])[0]


def critical_stations(geometry: Geometry) -> tuple[Station, ...]:
    """Wheel-down, the minimum of d2 and the extremes of mu_H (:data:`STATION_NAMES`).

    mu_H grows with d2 (law of cosines), so its extremes are at the exact extremes of d2
    (:func:`gear_kinematics.model.dyad.d2_extremes`).
    """
    ext = d2_extremes(geometry)
    times = {'wheel_down': 0.0, 'd2_min': ext.t_min_s, 'mu_H_max': ext.t_max_s,
             'mu_H_min': ext.t_min_s}
    return tuple(Station(name, times[name], float(geometry.s_at(times[name])))
                 for name in STATION_NAMES)


def station_sensitivities(geometry: Geometry, stations: tuple[Station, ...] | None = None
                          ) -> tuple[tuple[Station, Sensitivity], ...]:
    """:func:`sensitivity` at each station (default: :func:`critical_stations`)."""
    chosen = critical_stations(geometry) if stations is None else stations
    found = sensitivities(geometry, [st.s_mm for st in chosen])
    return tuple(zip(chosen, found, strict=True))


def scaled_sensitivities(sens: Sensitivity, quantity: str,
                         tolerance: Mapping[str, float] | None) -> dict[str, float]:
    """dQ/dP for every parameter, times P's tolerance when tolerances are given.

    With tolerances the entries are the first-order change of Q (in Q's unit) when P moves by
    its tolerance; untoleranced parameters give 0.
    """
    d = sens.d[quantity]
    if tolerance is None:
        return dict(d)
    return {p: d[p] * tolerance.get(p, 0.0) for p in PARAMETERS}



# --- the peak actuator force (a config with loads) ---------------------------------------------

#: The stroke's load output of a config with loads: max |F| over the stroke, in N.
PEAK_FORCE = 'actuator_force_peak_N'
#: Stations of the stroke over which the peak is taken when none are given: `loads`' default.
PEAK_FORCE_STATIONS = 500


def batch_stroke_load_constants(values: Mapping[str, Any], constants: SolverConstants,
                                loads: Loads, wheel_down_B_mm: tuple[Any, Any]
                                ) -> LoadConstants:
    """Load constants of many geometries, one per row, as :func:`batch_constants` gives theirs.

    ``values`` are the parameters :func:`batch_constants` turned into ``constants`` (arrays,
    real or complex, of shape (geometries, 1)); ``wheel_down_B_mm`` is B at each geometry's
    s0, the same shape.
    """
    return batch_load_constants(
        loads, A_mm=(values['A_x_mm'], values['A_y_mm']),
        C_mm=(values['C_x_mm'], values['C_y_mm']), G_mm=(values['G_x_mm'], values['G_y_mm']),
        BC_mm=values['BC_mm'], GH_mm=values['GH_mm'], HI_mm=values['HI_mm'],
        block_offsets_mm=constants.offsets, wheel_down_B_mm=wheel_down_B_mm)


@dataclass(frozen=True)
class PeakForceSensitivity:
    """The peak actuator force over the stroke and its derivatives.

    ``value`` is max |F| (N) over ``stations`` instants evenly spaced over the stroke, as
    `gear-kinematics loads` evaluates it; ``t_s`` and ``s_mm`` are the instant where it is
    reached; ``d[P]`` is its derivative per mm or per degree of P (N/mm, N/deg).
    """

    stations: int
    t_s: float
    s_mm: float
    value: float
    d: Mapping[str, float]

    def json_dict(self) -> dict[str, Any]:
        """``{"stations", "t_s", "s_mm", "value", "d": {PARAM: dF/dPARAM}}``."""
        return {'stations': self.stations, 't_s': self.t_s, 's_mm': self.s_mm,
                'value': self.value, 'd': dict(self.d)}


def peak_force_sensitivity(geometry: Geometry, loads: Loads,
                           stations: int = PEAK_FORCE_STATIONS) -> PeakForceSensitivity:
    """Exact first-order derivatives of the peak actuator force max |F| over the stroke.

    The peak is taken over :func:`~gear_kinematics.model.loads.stroke_loads`'s ``stations``
    instants (t evenly spaced over [0, stroke_time_s], s = s0 + rate t). Its derivative is
    that of |F| at the instant where it is reached (the maximum of finitely many smooth
    functions, differentiable wherever one station holds it alone), by a complex step through
    the kernel and the Newton-Euler solve together. The masses, the centre of mass at
    wheel-down (``cg_mm``, in the file's frame) and the loads are held; as for the stations
    of :func:`sensitivity`, the instant is held, so s moves with s0.

    Raises
    ------
    AssemblyError
        If the linkage cannot assemble somewhere on the stroke.
    """
    t_s, forces = stroke_loads(geometry, loads, stations)
    magnitude = np.abs(forces.actuator_force_N)
    at = int(np.argmax(magnitude))
    _, values = _stepped(geometry)
    rate = geometry.rate_mm_s
    # Wheel-down, whose B fixes the block's frame for its centre of mass, and the peak.
    s = values['s0_mm'] + rate * np.array([[0.0, t_s[at]]])
    k = batch_constants(geometry, values)
    state = solve_stations(k, s, rate, 0.0)
    wheel_down_b = (state.position[_B_ROW, 0, :, :1], state.position[_B_ROW, 1, :, :1])
    lk = batch_stroke_load_constants(values, k, loads, wheel_down_b)
    at_peak = np.s_[..., 1:]
    force = station_actuator_force(lk, rate, state.position[at_peak],
                                   state.velocity[at_peak], state.acceleration[at_peak])[:, 0]
    sign = -1.0 if forces.actuator_force_N[at] < 0.0 else 1.0
    return PeakForceSensitivity(
        stations=stations, t_s=float(t_s[at]), s_mm=float(forces.s_mm[at]),
        value=float(magnitude[at]),
        d={p: sign * float(force[i].imag / _STEP) for i, p in enumerate(PARAMETERS)})
