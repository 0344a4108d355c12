"""Straight-line compilation of a float function: trace it once, then run generated code.

The node solves the same closed form thousands of times a second for one geometry. Run as
written, each sample pays for the interpreter's generality: attribute lookups of the
constants, calls through an ``ops`` object, lists of tuples built and taken apart again.
:func:`compile_traced` runs a function once on :class:`Traced` stand-ins for its arguments,
which record every operation; the result is one Python function of straight-line code, with
the constants written in as literals and each value that is used once written into the
expression that uses it.

The generated code performs the traced function's operations, on the same operands, in the
same order: every float operation of Python rounds to the nearest, so the results are the
same to the bit. Only what the function computes from constants alone is done once, at
trace time (the same operations on the same floats, so the same bits).

What a traced function may do with its arguments: ``+ - * /``, unary minus, ``abs``, the
comparisons ``> < >= <=`` (not ``==``, which raises) and ``&`` of comparisons,
``math.ceil``, and the functions of :data:`MATH` (``sqrt``, ``atan2``, ``copysign``,
``isfinite`` and ``pi``, as the :mod:`math` module has them). :func:`require` records a
check that raises at run time, :func:`call` a call made for its effect (e.g. packing the
values into a message buffer). Branching on a traced value (``if x > 0``) cannot be
recorded and raises :class:`TypeError` at trace time. The result may nest tuples, lists and
named tuples of traced values and constants.

Standard library only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import itertools
import linecache
import math
from types import SimpleNamespace
from typing import Any

__all__ = ['MATH', 'Traced', 'call', 'compile_traced', 'require']


class _Tape:
    """The operations recorded by one trace, in the order they ran."""

    def __init__(self) -> None:
        self.nodes: list[Traced] = []
        self.env: dict[str, Any] = {}

    def add(self, template: str, args: tuple[Any, ...], statement: bool = False) -> Traced:
        node = Traced(self, template, args, statement)
        self.nodes.append(node)
        for arg in args:
            if isinstance(arg, Traced):
                arg.uses += 1
        return node

    def constant(self, value: Any) -> str:
        """A name in the generated code's namespace bound to ``value``."""
        name = f'_k{len(self.env)}'
        self.env[name] = value
        return name


def _binary(op: str, reflected: bool = False) -> Callable[[Traced, Any], Any]:
    def method(self: Traced, other: Any) -> Any:
        if not isinstance(other, (Traced, int, float)):
            return NotImplemented
        a, b = (other, self) if reflected else (self, other)
        return self.tape.add('({} ' + op + ' {})', (a, b))
    return method


class Traced:
    """A value of the function being traced: it records what is done with it."""

    __slots__ = ('tape', 'template', 'args', 'statement', 'uses', 'name')

    def __init__(self, tape: _Tape, template: str, args: tuple[Any, ...],
                 statement: bool = False) -> None:
        self.tape = tape
        self.template = template     # str.format template over the args' code
        self.args = args
        self.statement = statement   # a check, emitted where it was recorded
        self.uses = 0
        self.name: str | None = None  # set once the value is held in a local

    __add__ = _binary('+')
    __radd__ = _binary('+', reflected=True)
    __sub__ = _binary('-')
    __rsub__ = _binary('-', reflected=True)
    __mul__ = _binary('*')
    __rmul__ = _binary('*', reflected=True)
    __truediv__ = _binary('/')
    __rtruediv__ = _binary('/', reflected=True)
    __gt__ = _binary('>')
    __lt__ = _binary('<')
    __ge__ = _binary('>=')
    __le__ = _binary('<=')
    __and__ = _binary('&')
    __rand__ = _binary('&', reflected=True)

    def __neg__(self) -> Traced:
        return self.tape.add('(-{})', (self,))

    def __abs__(self) -> Traced:
        return self.tape.add('abs({})', (self,))

    def __ceil__(self) -> Traced:
        return self.tape.add(_function(self.tape, 'ceil', math.ceil) + '({})', (self,))

    def __bool__(self) -> bool:
        raise TypeError('a traced value has no truth value at trace time: the function '
                        'branches on its input, which straight-line code cannot record')

    def __eq__(self, other: object) -> bool:
        # Not recorded: == on a traced value would compare the stand-ins, not the numbers.
        raise TypeError('== and != on a traced value cannot be recorded; use < > <= >=')

    __ne__ = __eq__
    __hash__ = None  # type: ignore[assignment]


def _function(tape: _Tape, name: str, function: Callable[..., Any]) -> str:
    key = f'_m_{name}'
    tape.env[key] = function
    return key


def _traced_call(name: str, function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` on constants; recorded when an argument is traced."""
    def call(*args: Any) -> Any:
        tape = next((a.tape for a in args if isinstance(a, Traced)), None)
        if tape is None:
            return function(*args)
        template = _function(tape, name, function) + '(' + ', '.join(['{}'] * len(args)) + ')'
        return tape.add(template, args)
    call.__name__ = name
    return call


#: The :mod:`math` functions a traced function may call, recorded when given a traced value
#: (pass it where the function would take the :mod:`math` module, as ``xp=MATH``).
MATH = SimpleNamespace(pi=math.pi, sqrt=_traced_call('sqrt', math.sqrt),
                       atan2=_traced_call('atan2', math.atan2),
                       copysign=_traced_call('copysign', math.copysign),
                       isfinite=_traced_call('isfinite', math.isfinite),
                       ceil=math.ceil)


def require(ok: Any, error: Callable[..., BaseException], *args: Any) -> None:
    """Raise ``error(*args)`` unless ``ok``: now for a constant, at run time for a traced one.

    Values computed after the check are not computed before it: the generated code checks
    in the place where the check was recorded, and a value used once may only move later.
    """
    if not isinstance(ok, Traced):
        if not ok:
            raise error(*args)
        return
    tape = ok.tape
    raiser = tape.constant(error)
    tape.add('if not {}: raise ' + raiser + '(' + ', '.join(['{}'] * len(args)) + ')',
             (ok, *args), statement=True)


def call(function: Callable[..., Any], *args: Any) -> None:
    """Call ``function(*args)`` for its effect: now if no argument is traced, else at run time.

    The generated code makes the call where it was recorded, with the traced arguments'
    values; the other arguments (a buffer, an offset) are the objects given here.
    """
    tape = next((a.tape for a in args if isinstance(a, Traced)), None)
    if tape is None:
        function(*args)
        return
    name = tape.constant(function)
    tape.add(name + '(' + ', '.join(['{}'] * len(args)) + ')', args, statement=True)


def _code(value: Any, tape: _Tape) -> str:
    """The expression for ``value``: a local, an inlined expression or a literal."""
    if isinstance(value, Traced):
        if value.name is not None:
            return value.name
        return value.template.format(*(_code(a, tape) for a in value.args))
    if isinstance(value, (bool, int)) or (isinstance(value, float) and math.isfinite(value)):
        return repr(value)                  # repr of a finite float reads back to the bit
    return tape.constant(value)


def _count_uses(value: Any) -> None:
    """Count the result's references: a value both used and returned is computed once."""
    if isinstance(value, Traced):
        value.uses += 1
    elif isinstance(value, (tuple, list)):
        for item in value:
            _count_uses(item)


def _structure(value: Any, tape: _Tape) -> str:
    """The expression that rebuilds the traced function's result."""
    if isinstance(value, tuple) and hasattr(value, '_fields'):     # a named tuple
        # tuple.__new__ is what a named tuple's own __new__ calls, without its Python frame.
        new, cls = tape.constant(tuple.__new__), tape.constant(type(value))
        return f'{new}({cls}, {_structure(tuple(value), tape)})'
    if isinstance(value, tuple):
        return '(' + ''.join(_structure(v, tape) + ', ' for v in value) + ')'
    if isinstance(value, list):
        return '[' + ', '.join(_structure(v, tape) for v in value) + ']'
    return _code(value, tape)


def compile_traced(function: Callable[..., Any], arg_names: Sequence[str], *,
                   name: str = 'traced') -> Callable[..., Any]:
    """Trace ``function`` on stand-ins for its arguments and compile the straight-line code.

    Parameters
    ----------
    function : callable
        Called once with one :class:`Traced` per name of ``arg_names``, positionally.
    arg_names : sequence of str
        The generated function's parameters (Python identifiers).
    name : str
        The generated function's name (in tracebacks and profiles).

    Returns
    -------
    callable
        A function of the same arguments (floats) that returns what ``function`` returns.
    """
    tape = _Tape()
    args = []
    for arg in arg_names:
        if not arg.isidentifier() or arg.startswith('_'):
            raise ValueError(f'argument names must be identifiers without a leading _: '
                             f'{arg!r}')
        node = tape.add(arg, ())
        node.name = arg
        args.append(node)
    result = function(*args)
    _count_uses(result)
    lines = []
    for i, node in enumerate(tape.nodes):
        if node.name is not None:
            continue
        if node.statement:
            lines.append(_code(node, tape))
        elif node.uses > 1:               # used once: written into the expression using it
            lines.append(f'_t{i} = {_code(node, tape)}')
            node.name = f'_t{i}'
    lines.append(f'return {_structure(result, tape)}')
    source = f'def {name}({", ".join(arg_names)}):\n' + ''.join(f'    {line}\n' for line in lines)
    namespace = dict(tape.env)
    # The code is registered with linecache, so that tracebacks show its lines and
    # inspect.getsource() returns it.
    filename = f'<traced {name} #{next(_COMPILED)}>'
    linecache.cache[filename] = (len(source), None, source.splitlines(keepends=True), filename)
    exec(compile(source, filename, 'exec'), namespace)   # our own generated code
    compiled: Callable[..., Any] = namespace[name]
    compiled.__doc__ = f'Straight-line code traced from {function.__qualname__}.'
    return compiled


_COMPILED = itertools.count(1)
