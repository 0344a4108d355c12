"""The guiding dyad GH-HI: dead centres, transmission angle and design domain (Section 3.4).

d2 = |GI| depends on the driving loop and the block only (Eq. 22), so the dyad is a passive
follower of d2(t) and its analysis is one-dimensional. With R = |CG| and zeta the direction
of G->C, d2^2 = R^2 + d^2 + 2 d R cos(delta - zeta), and delta turns monotonically with the
stroke: the extremes of d2 over the stroke are at its ends or where delta = zeta (mod pi),
which this module finds exactly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any, Callable, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import beta_rad, d2_mm

FloatArray = npt.NDArray[np.float64]

_GRID_STATIONS = 4001
_BISECTIONS = 60

# The keys of `gear-kinematics dyad --json`, in order.
JSON_KEYS = ('d2_max_mm', 'd2_min_mm', 't_d2_min_s', 'stretch_margin_mm', 'fold_margin_mm',
             'mu_H_max_deg', 'mu_H_min_deg', 'gamma_min_deg', 'criterion_met',
             'violation_fraction', 'corrective_g_mm', 'corrective_h_mm', 'min_span_mm')


@dataclass(frozen=True)
class D2Extremes:
    """Largest and smallest d2 over the stroke (mm) and when they occur (s)."""

    max_mm: float
    t_max_s: float
    min_mm: float
    t_min_s: float


@dataclass(frozen=True)
class DyadReport:
    """The Section 3.4 analysis of one (g, h) pair over the stroke."""

    g_mm: float
    h_mm: float
    d2_max_mm: float
    t_d2_max_s: float
    d2_min_mm: float
    t_d2_min_s: float
    stretch_margin_mm: float     # (g + h) - max d2: distance to the stretch dead centre
    fold_margin_mm: float        # min d2 - |g - h|: distance to the fold dead centre
    mu_H_max_deg: float
    mu_H_min_deg: float
    gamma_min_deg: float
    criterion_met: bool          # gamma_min <= mu_H <= 180 - gamma_min over the whole stroke
    violation_time_s: float
    violation_fraction: float    # of the stroke time
    violation_intervals_s: tuple[tuple[float, float], ...]
    corrective_g_mm: float       # Eq. (38) with g - h held fixed
    corrective_h_mm: float
    min_span_mm: float

    def json_dict(self) -> dict[str, Any]:
        """The object `gear-kinematics dyad --json` prints, with exactly :data:`JSON_KEYS`."""
        values = asdict(self)
        return {key: values[key] for key in JSON_KEYS}


def interior_angle_deg(d2: npt.ArrayLike, g_mm: float, h_mm: float) -> FloatArray:
    """Interior angle at H between H->G and H->I from d2 by the law of cosines, in degrees."""
    d2_arr = np.asarray(d2, dtype=float)
    cos_mu = (g_mm * g_mm + h_mm * h_mm - d2_arr * d2_arr) / (2.0 * g_mm * h_mm)
    return np.asarray(np.degrees(np.arccos(np.clip(cos_mu, -1.0, 1.0))), dtype=float)


def reach_for_angle_mm(g_mm: Any, h_mm: Any, mu_deg: float) -> Any:
    """The d2 at which the interior angle at H equals ``mu_deg`` (law of cosines), in mm.

    g_mm and h_mm may be arrays (one pair per sampled mechanism).
    """
    return np.sqrt(g_mm * g_mm + h_mm * h_mm
                   - 2.0 * g_mm * h_mm * math.cos(math.radians(mu_deg)))


def min_span_mm(d2_max_mm: float, difference_mm: float, gamma_min_deg: float) -> float:
    """Eq. (38): the least g + h meeting Eq. (36) at equality, with g - h held fixed."""
    return float(_span_at_equality(d2_max_mm, difference_mm,
                                   math.cos(math.radians(gamma_min_deg))))


def _span_at_equality(d2_mm: Any, difference_mm: Any, c: float) -> Any:
    """The span g + h at which g^2 + h^2 + 2 g h c = d2^2, for a given g - h.

    With g^2 + h^2 + 2 g h c = (1 + c)/2 (g + h)^2 + (1 - c)/2 (g - h)^2, c = cos(gamma_min)
    is Eq. (36) at equality (Eq. 38) and c = -cos(gamma_min) is Eq. (37). NaN where no span
    reaches d2 (Eq. 37 then never holds; Eq. 36 always does).
    """
    with np.errstate(invalid='ignore'):
        return np.sqrt((2.0 * d2_mm * d2_mm - difference_mm * difference_mm * (1.0 - c))
                       / (1.0 + c))


def admissible_spans_mm(d2_max_mm: Any, d2_min_mm: Any, g_dev_mm: Any, h_dev_mm: Any,
                        difference_mm: float, gamma_min_deg: float) -> tuple[Any, Any]:
    """The nominal spans S = g + h meeting Eqs. (34)-(37) on manufactured pairs, with g - h held.

    A pair designed as g = (S + D)/2, h = (S - D)/2 (D = ``difference_mm``, the g - h of
    Eq. 38) is made as g + g_dev, h + h_dev on a mechanism whose d2 spans
    [d2_min, d2_max]. It meets the transmission-angle criterion, and so misses both dead
    centres, exactly when low <= S <= high. Arrays broadcast (one entry per sampled
    mechanism); low = inf (never) where no span can meet Eq. (37).

    Returns
    -------
    low, high : arrays, mm
    """
    c = math.cos(math.radians(gamma_min_deg))
    shift = g_dev_mm + h_dev_mm                      # made span - nominal span
    made_difference = difference_mm + g_dev_mm - h_dev_mm
    stretch = _span_at_equality(d2_max_mm, made_difference, c)       # Eq. (36)
    fold = _span_at_equality(d2_min_mm, made_difference, -c)         # Eq. (37)
    low = np.where(np.isnan(stretch), np.abs(made_difference), stretch) - shift
    high = fold - shift
    low = np.where(np.isnan(high) | (high < low), np.inf, low)
    return low, np.where(np.isnan(high), -np.inf, high)


def least_span_for_yield_mm(low_mm: FloatArray, high_mm: FloatArray, yield_target: float
                            ) -> tuple[float, float]:
    """The least span S met by at least ``yield_target`` of the samples (low <= S <= high).

    Exact over the samples given: the fraction met can only rise at a sample's ``low``, so
    the candidates are the sorted lows. Returns the span (mm) and the fraction met there;
    NaN and the best fraction reachable if no span reaches the target.
    """
    n = low_mm.shape[0]
    possible = np.isfinite(low_mm)                   # and then high >= low
    candidates = np.sort(low_mm[possible])
    if candidates.size == 0:
        return math.nan, 0.0
    met_low = np.searchsorted(candidates, candidates, side='right')             # low <= S
    above = np.searchsorted(np.sort(high_mm[possible]), candidates, side='left')  # high < S
    fraction = (met_low - above) / n
    reached = np.flatnonzero(fraction >= yield_target)
    if reached.size == 0:
        return math.nan, float(fraction.max())
    i = int(reached[0])
    return float(candidates[i]), float(fraction[i])


class DeltaSweep(NamedTuple):
    """How the direction delta of C->I turns over the stroke, for one geometry or many.

    Each field is a float, or an array with one value per geometry (all of one shape).
    Angles in rad, lengths in mm, times in s; R_mm = |GC| and zeta_rad the direction of G->C.
    """

    delta0_rad: Any        # delta at wheel-down
    sweep_rad: Any         # the signed turn of delta over the stroke, |sweep| < pi
    zeta_rad: Any
    R_mm: Any
    CI_mm: Any
    delta_off_rad: Any     # delta = beta + delta_off (Eq. 11)
    A_x_mm: Any
    A_y_mm: Any
    C_x_mm: Any
    C_y_mm: Any
    BC_mm: Any
    s0_mm: Any
    rate_mm_s: Any
    stroke_time_s: Any


def delta_sweep(geometry: Geometry) -> DeltaSweep:
    """The :class:`DeltaSweep` of one geometry (floats)."""
    k = geometry.solver_constants
    betas = beta_rad(geometry, np.array([geometry.s0_mm, geometry.s_end_mm]))
    return DeltaSweep(
        delta0_rad=float(betas[0]) + k.delta_off_rad,
        sweep_rad=math.remainder(float(betas[1] - betas[0]), 2.0 * math.pi),
        zeta_rad=math.atan2(k.cy - k.gy, k.cx - k.gx),
        R_mm=math.hypot(k.cx - k.gx, k.cy - k.gy), CI_mm=geometry.CI_mm,
        delta_off_rad=k.delta_off_rad, A_x_mm=k.ax, A_y_mm=k.ay, C_x_mm=k.cx, C_y_mm=k.cy,
        BC_mm=geometry.BC_mm, s0_mm=geometry.s0_mm, rate_mm_s=geometry.rate_mm_s,
        stroke_time_s=geometry.stroke_time_s)


def times_at_delta_s(sweep: DeltaSweep, target_rad: Any) -> Any:
    """When delta reaches ``target_rad`` (mod 2 pi) within the stroke, in s; NaN if never.

    beta turns monotonically with s on one assembly branch of triangle ABC, so each target is
    reached at most once (|sweep| < pi); the length there is |C + BC u(beta) - A|.
    """
    sense = np.copysign(1.0, sweep.sweep_rad)
    # The turn from delta0 to the target, in the sense the block turns.
    turn = sense * np.mod(sense * (target_rad - sweep.delta0_rad), 2.0 * np.pi)
    beta = sweep.delta0_rad + turn - sweep.delta_off_rad
    s = np.hypot(sweep.C_x_mm + sweep.BC_mm * np.cos(beta) - sweep.A_x_mm,
                 sweep.C_y_mm + sweep.BC_mm * np.sin(beta) - sweep.A_y_mm)
    with np.errstate(over='ignore'):  # a tiny rate: a time past the stroke, clipped to its end
        t = np.clip((s - sweep.s0_mm) / sweep.rate_mm_s, 0.0, sweep.stroke_time_s)
    return np.where(np.abs(turn) < np.abs(sweep.sweep_rad), t, np.nan)


def d2_stationary_times_s(sweep: DeltaSweep) -> tuple[Any, Any]:
    """Times (s) of the interior maximum and minimum of d2, where delta = zeta, zeta + pi.

    NaN where the stroke does not reach them; the extremes are then at its ends.
    """
    return (times_at_delta_s(sweep, sweep.zeta_rad),
            times_at_delta_s(sweep, sweep.zeta_rad + np.pi))


def reach_times_s(sweep: DeltaSweep, d2_mm: Any) -> tuple[Any, Any]:
    """The (at most two) times (s) at which d2 equals ``d2_mm`` over the stroke; NaN if not.

    From d2^2 = R^2 + CI^2 + 2 CI R cos(delta - zeta) (module docstring).
    """
    c = (d2_mm * d2_mm - sweep.R_mm ** 2 - sweep.CI_mm ** 2) / (2.0 * sweep.CI_mm * sweep.R_mm)
    with np.errstate(invalid='ignore'):
        half = np.arccos(c)                  # NaN where |c| > 1: d2 never takes that value
    return (times_at_delta_s(sweep, sweep.zeta_rad + half),
            times_at_delta_s(sweep, sweep.zeta_rad - half))


def d2_extremes(geometry: Geometry) -> D2Extremes:
    """The exact extremes of d2 over the stroke and their times (see the module docstring)."""
    stationary = d2_stationary_times_s(delta_sweep(geometry))
    times = [0.0, geometry.stroke_time_s, *(float(t) for t in stationary if np.isfinite(t))]
    t = np.array(times)
    d2 = d2_mm(geometry, geometry.s_at(t))
    i_max, i_min = int(np.argmax(d2)), int(np.argmin(d2))
    return D2Extremes(float(d2[i_max]), float(t[i_max]), float(d2[i_min]), float(t[i_min]))


def _bisect(fun: Callable[[FloatArray], FloatArray], lo: FloatArray, hi: FloatArray
            ) -> FloatArray:
    """Vectorised bisection of sign changes of ``fun`` bracketed by [lo, hi]."""
    f_lo = fun(lo)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        f_mid = fun(mid)
        same = np.sign(f_mid) == np.sign(f_lo)
        lo = np.where(same, mid, lo)
        f_lo = np.where(same, f_mid, f_lo)
        hi = np.where(same, hi, mid)
    return 0.5 * (lo + hi)


def violation_intervals_s(geometry: Geometry, g_mm: float, h_mm: float,
                          gamma_min_deg: float) -> tuple[tuple[float, float], ...]:
    """The time intervals (s) of the stroke in which mu_H leaves [gamma, 180 - gamma]."""
    d_hi = float(reach_for_angle_mm(g_mm, h_mm, 180.0 - gamma_min_deg))  # Eq. (36) boundary
    d_lo = float(reach_for_angle_mm(g_mm, h_mm, gamma_min_deg))          # Eq. (37) boundary

    def margin(t_s: FloatArray) -> FloatArray:
        d2 = d2_mm(geometry, geometry.s_at(t_s))
        return np.minimum(d_hi - d2, d2 - d_lo)

    ext = d2_extremes(geometry)
    t = np.unique(np.concatenate([np.linspace(0.0, geometry.stroke_time_s, _GRID_STATIONS),
                                  [ext.t_max_s, ext.t_min_s]]))
    m = margin(t)
    change = np.flatnonzero(np.signbit(m[:-1]) != np.signbit(m[1:]))
    edges = np.concatenate([[t[0]], _bisect(margin, t[change], t[change + 1]), [t[-1]]])
    mids = 0.5 * (edges[:-1] + edges[1:])
    bad = margin(mids) < 0.0
    return tuple((float(a), float(b))
                 for a, b, v in zip(edges[:-1], edges[1:], bad, strict=True) if v)


def analyse_dyad(geometry: Geometry, gamma_min_deg: float | None = None,
                 g_mm: float | None = None, h_mm: float | None = None) -> DyadReport:
    """Analyse the guiding dyad over the stroke (Section 3.4, Eqs. 34-38).

    Parameters
    ----------
    geometry : Geometry
        The mechanism; its GH and HI are the pair analysed unless g_mm / h_mm are given.
    gamma_min_deg : float, optional
        The minimum transmission angle; default the geometry's dyad.gamma_min_deg.
    """
    gamma = geometry.gamma_min_deg if gamma_min_deg is None else float(gamma_min_deg)
    g = geometry.GH_mm if g_mm is None else float(g_mm)
    h = geometry.HI_mm if h_mm is None else float(h_mm)
    ext = d2_extremes(geometry)
    mu = interior_angle_deg([ext.max_mm, ext.min_mm], g, h)
    intervals = violation_intervals_s(geometry, g, h, gamma)
    violation = sum(b - a for a, b in intervals)
    span = min_span_mm(ext.max_mm, g - h, gamma)
    return DyadReport(
        g_mm=g, h_mm=h,
        d2_max_mm=ext.max_mm, t_d2_max_s=ext.t_max_s,
        d2_min_mm=ext.min_mm, t_d2_min_s=ext.t_min_s,
        stretch_margin_mm=g + h - ext.max_mm, fold_margin_mm=ext.min_mm - abs(g - h),
        mu_H_max_deg=float(mu[0]), mu_H_min_deg=float(mu[1]), gamma_min_deg=gamma,
        criterion_met=not intervals,
        violation_time_s=violation, violation_fraction=violation / geometry.stroke_time_s,
        violation_intervals_s=intervals,
        corrective_g_mm=(span + (g - h)) / 2.0, corrective_h_mm=(span - (g - h)) / 2.0,
        min_span_mm=span)


def admissible(g_mm: npt.ArrayLike, h_mm: npt.ArrayLike, d2_max_mm: float, d2_min_mm: float,
               gamma_min_deg: float) -> npt.NDArray[np.bool_]:
    """Mask of the (g, h) pairs meeting Eqs. (34)-(37): no dead centre and mu_H in range."""
    g = np.asarray(g_mm, dtype=float)
    h = np.asarray(h_mm, dtype=float)
    c = math.cos(math.radians(gamma_min_deg))
    return np.asarray((g + h > d2_max_mm) & (np.abs(g - h) < d2_min_mm)
                      & (g * g + h * h + 2 * g * h * c >= d2_max_mm ** 2)
                      & (g * g + h * h - 2 * g * h * c <= d2_min_mm ** 2))
