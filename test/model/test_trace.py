"""The straight-line compiler (model/trace.py) and the compiled scalar solve (Section 2.1).

The compiled code must be the traced function itself, faster: the same bits for every input
(Python rounds each float operation to the nearest, and the trace keeps the operations and
their order), the same errors, the same result structure. The compiled solve is held to the
interpreted kernel (``scalar_state`` on ScalarOps) over Table 2 and perturbed geometries on
both assembly branches, at random stations, rates and accelerations.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import random
import struct
from typing import NamedTuple

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.errors import AssemblyError, Loop
from gear_kinematics.model import trace
from gear_kinematics.model.kernel import ScalarOps
from gear_kinematics.model.kinematics import REASON_OVERFLOW, scalar_solver, scalar_state

TABLE2 = gk.load_geometry()


class Pair(NamedTuple):
    """A named tuple in a traced function's result."""

    low: float
    high: float


def _wrap(x, xp=math):
    return x - 2.0 * xp.pi * xp.ceil((x - xp.pi) / (2.0 * xp.pi))


def _example(a, b, xp=math):
    """Every operation the tracer records, including constants folded at trace time."""
    two_pi = 2.0 * xp.pi                    # constants only: computed once, when traced
    c = a * b - a / (b + 3.0) + 1 - (-a)
    xp_check = xp.sqrt(abs(c) + 1.0) * xp.atan2(b, a)
    trace.require((c > -1e300) & (c < 1e300), ValueError, 'c out of range', c)
    d = _wrap(c * two_pi, xp)
    return Pair(xp.copysign(1.0, d) * c, xp_check), [d, d * d], (xp.isfinite(d), 7)


def _same_bits(x, y) -> bool:
    if isinstance(x, float) and isinstance(y, float):
        return struct.pack('<d', x) == struct.pack('<d', y)
    if isinstance(x, (tuple, list)):
        return type(x) is type(y) and len(x) == len(y) and all(map(_same_bits, x, y))
    return type(x) is type(y) and x == y


def test_compiled_function_gives_the_same_bits_and_structure():
    compiled = trace.compile_traced(lambda a, b: _example(a, b, trace.MATH), ('a', 'b'),
                                    name='example')
    rng = random.Random(7)
    for _ in range(2000):
        a, b = rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3)
        if b + 3.0 == 0.0:
            continue
        expected, got = _example(a, b), compiled(a, b)
        assert _same_bits(got, expected), (a, b, got, expected)
    assert isinstance(compiled(1.0, 2.0)[0], Pair)


def test_constants_are_folded_and_single_uses_inlined():
    source = inspect.getsource(trace.compile_traced(
        lambda a, b: _example(a, b, trace.MATH), ('a', 'b'), name='example'))
    assert repr(2.0 * math.pi) in source           # folded: 2.0 * pi is not in the code
    assert '3.141592653589793 * 2.0' not in source and '(2.0 * 3.14' not in source
    # d is used four times (the sign, the list twice, isfinite): computed once, in a local;
    # a * b is used once: written into its expression, with no local of its own.
    assert source.count('_m_ceil(') == 1
    assert '(a * b)' in source and not any(line.strip().endswith('= (a * b)')
                                           for line in source.splitlines())


def test_checks_raise_at_run_time_and_constant_checks_at_trace_time():
    compiled = trace.compile_traced(lambda a, b: _example(a, b, trace.MATH), ('a', 'b'))
    with pytest.raises(ValueError, match='c out of range'):
        compiled(1e200, 1e200)
    with pytest.raises(ValueError, match='at once'):
        trace.require(False, ValueError, 'at once')
    trace.require(True, ValueError, 'never')


def test_calls_for_effect_run_in_order_with_the_values():
    seen: list[tuple] = []
    out = bytearray(16)

    def traced(a, b):
        trace.call(struct.Struct('<dd').pack_into, out, 0, a * 2.0, b)
        trace.call(seen.append, (1, 2))               # no traced argument: called now
        return a + b

    compiled = trace.compile_traced(traced, ('a', 'b'))
    assert seen == [(1, 2)]
    assert compiled(1.5, -4.0) == -2.5
    assert struct.unpack('<dd', out) == (3.0, -4.0)
    assert seen == [(1, 2)]


def test_branching_on_a_traced_value_is_refused():
    def branchy(a):
        return a if a > 0.0 else -a

    with pytest.raises(TypeError, match='branches on its input'):
        trace.compile_traced(branchy, ('a',))
    with pytest.raises(ValueError, match='identifiers'):
        trace.compile_traced(lambda x: x, ('_x',))


def _geometries():
    """Table 2, and Table 2 perturbed on both branches (the dyad scaled where B is left)."""
    rng = np.random.default_rng(11)
    out = [TABLE2]
    for branch_b in ('right', 'left'):
        for branch_h in ('left', 'right'):
            for _ in range(3):
                dyad = 1.0 if branch_b == 'right' else 1.6
                out.append(dataclasses.replace(
                    TABLE2, BC_mm=TABLE2.BC_mm * (1 + rng.uniform(-0.03, 0.03)),
                    CI_mm=TABLE2.CI_mm * (1 + rng.uniform(-0.03, 0.03)),
                    GH_mm=TABLE2.GH_mm * dyad, HI_mm=TABLE2.HI_mm * dyad,
                    theta_deg=TABLE2.theta_deg + rng.uniform(-3, 3),
                    A_mm=(TABLE2.A_mm[0] + rng.uniform(-10, 10), TABLE2.A_mm[1]),
                    branch_B=branch_b, branch_H=branch_h))
    return out


@pytest.mark.parametrize('geometry', _geometries(), ids=lambda g: f'{g.branch_B}-{g.branch_H}')
def test_compiled_solve_equals_the_interpreted_kernel_to_the_bit(geometry):
    """Section 2.1's closed form, compiled per geometry: every output, every station."""
    k = geometry.solver_constants
    compiled = scalar_solver(k)
    lo, hi = abs(geometry.AC_mm - geometry.BC_mm), geometry.AC_mm + geometry.BC_mm
    rng = np.random.default_rng(3)
    checked = 0
    for s in rng.uniform(lo - 20.0, hi + 20.0, 400):
        s, sd, sdd = float(s), float(rng.uniform(-300, 300)), float(rng.uniform(-3e3, 3e3))
        try:
            expected = scalar_state(k, s, sd, sdd, ScalarOps)
        except AssemblyError as exc:
            with pytest.raises(AssemblyError) as info:
                compiled(s, sd, sdd)
            assert (str(info.value), info.value.loop) == (str(exc), exc.loop)
            continue
        assert _same_bits(tuple(compiled(s, sd, sdd)), tuple(expected))
        checked += 1
    assert checked > 50


@pytest.mark.parametrize('args, reason', [
    ((math.nan, 0.0, 0.0), 's_mm must be a finite number'),
    ((500.0, math.inf, 0.0), 's_dot_mm_s must be a finite number'),
    ((500.0, 0.0, -math.inf), 's_ddot_mm_s2 must be a finite number'),
    ((100.0, 0.0, 0.0), Loop.ABC.value),
    ((-500.0, 0.0, 0.0), Loop.ABC.value),
    ((500.0, 1e300, 1e300), REASON_OVERFLOW),
])
def test_compiled_solve_raises_what_the_kernel_raises(args, reason):
    k = TABLE2.solver_constants
    with pytest.raises(AssemblyError) as interpreted:
        scalar_state(k, *args, ScalarOps)
    with pytest.raises(AssemblyError) as compiled:
        gk.model.kinematics.solve_scalar(TABLE2, *args)
    assert reason in str(compiled.value)
    assert str(compiled.value) == str(interpreted.value)


def test_dyad_that_cannot_close_is_the_dyad_loop():
    """A dyad too short for I's whole path: the loop named is the dyad's (Eqs. 13-14)."""
    short = dataclasses.replace(TABLE2, GH_mm=60.0, HI_mm=60.0)
    with pytest.raises(AssemblyError) as info:
        gk.model.kinematics.solve_scalar(short, TABLE2.s0_mm)
    assert info.value.loop is Loop.DYAD


def test_equality_of_traced_values_is_refused():
    """== would compare the stand-ins at trace time, silently: it raises instead."""
    with pytest.raises(TypeError, match='=='):
        trace.compile_traced(lambda a, b: trace.MATH.sqrt(a) if a == b else b, ('a', 'b'))
