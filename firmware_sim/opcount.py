"""Operation counts per control step, measured from the law's own source.

Nothing here is a typed-in table: a law is counted by *running* its pure-Python reference
implementation (``spec.step.py_func``, the very source numba compiles) on counting values.

How it works
------------
- :class:`CNum` wraps a float. Every arithmetic operator, comparison, ``abs``, negation and
  conversion on it increments the active counter; the result is a new ``CNum``. Mixing a
  ``CNum`` with a Python ``int`` also counts one int→float conversion (``fcvt``).
- :class:`CArray` is the counting stand-in for a float64 array: indexing an element counts a
  ``load`` and returns a ``CNum``, assigning counts a ``store``; a slice is a view (no count,
  like an occam abbreviation). It keeps raw float64 storage (an object array of ``CNum`` would
  count the same thing and cost ~100× more to build for the Gaussian law's 8 000 weights).
- The function's globals are swapped (``types.FunctionType(f.__code__, new_globals, ...)``):
  ``math`` → a counting ``math`` (``exp sin cos tan atan atan2 tanh log sqrt floor isfinite``,
  constants as ``CNum``; any other attribute raises), ``np``/``numpy`` → a guard that raises on
  any use, the builtins ``abs max min int float`` → counting versions, and every numba
  dispatcher the function calls → the counted rewrite of its ``py_func`` (recursively), whose
  every invocation counts one ``call``.
- Integer and control work that a float type cannot see is counted by bytecode tracing
  (``sys.settrace`` + ``frame.f_trace_opcodes``) in the rewritten functions' frames only:
  ``BINARY_OP`` / ``COMPARE_OP`` / ``UNARY_*`` opcodes minus the ones the ``CNum`` dunders
  already counted are integer operations (``iadd`` for + - & | ^ << >>, ``imul``, ``idiv`` for
  // and %); conditional jumps are ``branch_taken`` / ``branch_not_taken`` (decided by where the
  next opcode is); ``FOR_ITER`` is a ``loop_iter``; a backward jump that closes a ``for`` loop
  is part of the iteration, any other unconditional jump is a ``jump``; ``LOAD_FAST`` /
  ``STORE_FAST`` / ``LOAD_DEREF`` are ``var_load`` / ``var_store``, ``LOAD_CONST`` a
  ``const_load``. ``LOAD_GLOBAL``/``LOAD_ATTR`` (layout constants, ``math.exp``), stack
  shuffles, tuple packing for multiple returns, ``RESUME``/``PRECALL``/``CALL``/``RETURN`` are
  not counted (compile-time constants / part of ``call`` on a transputer). An opcode outside
  the known set, a call into any Python function that is not a counted rewrite, ``**``, ``@``,
  numpy, or an unknown ``math`` function raises :class:`UncountableOperation`.

What is *not* counted (documented limits): register allocation (a compiled transputer program
keeps up to three floats on the FPU stack, so ``var_load``/``var_store`` over-count memory
traffic for temporaries, while a REAL64 variable is two words and they count it as one
access); constant folding a compiler would do (``k * (N_IN + 1)`` counts an int add and an int
mul); the bool ``and``/``or`` plumbing beyond its conditional jumps.

Per tick
--------
Counts depend on the path through the law (inside/outside the boundary layer, learning on or
off, saturation...). :class:`TickCounter` counts the controller side (``control_tick``: resolver
decode with atan2 and the observer, the trajectory, the DAC encode) and the law separately,
for one tick at a time. Speed-up, exact: the count vector of a tick is a function of its
control-flow *path* only, and the path is a function of the *signature* = the ordered outcomes
of every float comparison, ``isfinite`` and truth test, plus the outcomes of every comparison
on an integer derived from a float (``floor``/``int`` return a tainted :class:`CInt` whose
arithmetic results stay tainted) and the bounds of every ``range`` over such integers. Every
other integer in a law is a constant, an array shape or a loop index fixed by those bounds, so
equal signatures mean equal paths and equal counts.
Each tick is run once with ``CNum`` counting and no tracing (cheap) to get its float counts
and signature; the traced opcode counts are taken from a cache keyed by the signature, and a
tick with a new signature is re-run traced (on a fresh copy of the pre-tick state) to fill the
cache, checking that the float counts agree.
"""

from __future__ import annotations

import builtins
import dis
import math
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from rtctl.errors import RtctlError

__all__ = [
    "COUNT_FIELDS",
    "CArray",
    "CInt",
    "CNum",
    "OpCounts",
    "TickCounter",
    "TickCounts",
    "UncountableOperation",
    "count_call",
    "count_law_step",
    "counted",
]


class UncountableOperation(RtctlError):
    """The law used an operation this counter cannot attribute (fail loudly, never guess)."""


@dataclass(frozen=True)
class OpCounts:
    """Operations executed by one call (one control step), by class."""

    fadd: int = 0  # float add and subtract
    fmul: int = 0  # float multiply
    fdiv: int = 0  # float divide
    fcmp: int = 0  # float comparisons (incl. those inside max/min)
    fneg: int = 0  # float negation
    fabs: int = 0  # float absolute value
    fsqrt: int = 0  # square root
    fcvt: int = 0  # int -> float conversions
    ffloor: int = 0  # float -> int conversions (floor, int())
    fclass: int = 0  # isfinite tests
    exp: int = 0
    sin: int = 0
    cos: int = 0
    tan: int = 0
    atan: int = 0
    atan2: int = 0
    tanh: int = 0
    log: int = 0
    iadd: int = 0  # integer add/sub/logic/shift/negate/not/abs
    imul: int = 0  # integer multiply
    idiv: int = 0  # integer floor-divide and remainder
    icmp: int = 0  # integer comparisons
    load: int = 0  # array element loads (float64 elements)
    store: int = 0  # array element stores
    var_load: int = 0  # local variable reads
    var_store: int = 0  # local variable writes
    const_load: int = 0  # literal constants
    branch_taken: int = 0  # conditional jumps taken
    branch_not_taken: int = 0  # conditional jumps falling through
    jump: int = 0  # unconditional jumps (not loop back-edges)
    loop_iter: int = 0  # for-loop iterations (incl. the exit test)
    call: int = 0  # calls of counted helper functions (sat, clamp, sigmoid, ...)

    def __add__(self, other: OpCounts) -> OpCounts:
        return OpCounts(*(a + b for a, b in zip(self.as_tuple(), other.as_tuple(), strict=True)))

    def as_tuple(self) -> tuple[int, ...]:
        return tuple(getattr(self, f) for f in COUNT_FIELDS)

    def as_dict(self) -> dict[str, int]:
        return {f: getattr(self, f) for f in COUNT_FIELDS}

    def nonzero(self) -> dict[str, int]:
        return {k: v for k, v in self.as_dict().items() if v}

    @property
    def float_ops(self) -> int:
        """Floating-point arithmetic operations (add, mul, div, sqrt, compare, neg, abs)."""
        return self.fadd + self.fmul + self.fdiv + self.fsqrt + self.fcmp + self.fneg + self.fabs

    @property
    def transcendentals(self) -> int:
        return (
            self.exp
            + self.sin
            + self.cos
            + self.tan
            + self.atan
            + self.atan2
            + self.tanh
            + self.log
        )

    @classmethod
    def from_list(cls, v: list[int]) -> OpCounts:
        return cls(*v)


COUNT_FIELDS = tuple(f.name for f in fields(OpCounts))
_IDX = {name: i for i, name in enumerate(COUNT_FIELDS)}
N_FIELDS = len(COUNT_FIELDS)
FADD, FMUL, FDIV, FCMP, FNEG, FABS, FSQRT, FCVT, FFLOOR, FCLASS = (
    _IDX[n]
    for n in ("fadd", "fmul", "fdiv", "fcmp", "fneg", "fabs", "fsqrt", "fcvt", "ffloor", "fclass")
)
IADD, IMUL, IDIV, ICMP, LOAD, STORE, CALL = (
    _IDX[n] for n in ("iadd", "imul", "idiv", "icmp", "load", "store", "call")
)

# ---------------------------------------------------------------- the active counter
# Module state, set only for the duration of a counted call (single-threaded by design).
_cnt: list[int] = [0] * N_FIELDS  # the active count vector
_sig: list[Any] = []  # the active path signature
# dunder counts that correspond to opcodes (subtracted from the traced opcode totals)
_op_float = {"add": 0, "sub": 0, "mul": 0, "div": 0, "cmp": 0, "neg": 0, "bool": 0}


def _bad(what: str) -> UncountableOperation:
    return UncountableOperation(f"cannot count {what}: add it to firmware_sim.opcount first")


def _val(o: Any) -> float:
    """Raw value of a CNum/float operand; ints count one conversion; anything else raises."""
    t = type(o)
    if t is CNum:
        return o.v
    if t is float:
        return o
    if isinstance(o, int):
        _cnt[FCVT] += 1
        return float(o)
    raise _bad(f"an operation between a float and {t.__name__}")


class CNum:
    """A float that counts the operations done on it."""

    __slots__ = ("v",)

    def __init__(self, v: float) -> None:
        self.v = float(v)

    def __repr__(self) -> str:
        return f"CNum({self.v!r})"

    def __float__(self) -> float:
        return self.v

    # arithmetic
    def __add__(self, o: Any) -> CNum:
        _cnt[FADD] += 1
        _op_float["add"] += 1
        return CNum(self.v + _val(o))

    __radd__ = __add__

    def __sub__(self, o: Any) -> CNum:
        _cnt[FADD] += 1
        _op_float["sub"] += 1
        return CNum(self.v - _val(o))

    def __rsub__(self, o: Any) -> CNum:
        _cnt[FADD] += 1
        _op_float["sub"] += 1
        return CNum(_val(o) - self.v)

    def __mul__(self, o: Any) -> CNum:
        _cnt[FMUL] += 1
        _op_float["mul"] += 1
        return CNum(self.v * _val(o))

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> CNum:
        _cnt[FDIV] += 1
        _op_float["div"] += 1
        return CNum(self.v / _val(o))

    def __rtruediv__(self, o: Any) -> CNum:
        _cnt[FDIV] += 1
        _op_float["div"] += 1
        return CNum(_val(o) / self.v)

    def __neg__(self) -> CNum:
        _cnt[FNEG] += 1
        _op_float["neg"] += 1
        return CNum(-self.v)

    def __pos__(self) -> CNum:
        return self

    def __abs__(self) -> CNum:
        _cnt[FABS] += 1
        return CNum(abs(self.v))

    # comparisons (each outcome is part of the path signature)
    def _cmp(self, r: bool) -> bool:
        _cnt[FCMP] += 1
        _op_float["cmp"] += 1
        _sig.append(r)
        return r

    def __lt__(self, o: Any) -> bool:
        return self._cmp(self.v < _val(o))

    def __le__(self, o: Any) -> bool:
        return self._cmp(self.v <= _val(o))

    def __gt__(self, o: Any) -> bool:
        return self._cmp(self.v > _val(o))

    def __ge__(self, o: Any) -> bool:
        return self._cmp(self.v >= _val(o))

    def __eq__(self, o: Any) -> bool:  # type: ignore[override]
        return self._cmp(self.v == _val(o))

    def __ne__(self, o: Any) -> bool:  # type: ignore[override]
        return self._cmp(self.v != _val(o))

    def __bool__(self) -> bool:
        _cnt[FCMP] += 1
        _op_float["bool"] += 1
        r = self.v != 0.0
        _sig.append(r)
        return r

    __hash__ = None  # type: ignore[assignment]

    # operations a law must not use without a cost: fail loudly
    def _uncountable(self, *a: Any) -> Any:
        raise _bad("this operator on a float (**, //, %, @, bit ops, round, trunc, index)")

    __pow__ = __rpow__ = __floordiv__ = __rfloordiv__ = __mod__ = __rmod__ = _uncountable
    __matmul__ = __rmatmul__ = __divmod__ = __rdivmod__ = __round__ = __trunc__ = _uncountable
    __index__ = __int__ = __and__ = __or__ = __xor__ = __lshift__ = __rshift__ = _uncountable
    __invert__ = __ceil__ = __floor__ = _uncountable


class CInt(int):
    """An integer derived from a float (floor/int conversion): its comparisons are part of the
    path signature and the results of arithmetic on it stay tainted."""

    __slots__ = ()

    def __repr__(self) -> str:
        return f"CInt({int(self)})"


def _cint_arith(name: str) -> Callable[..., Any]:
    base = getattr(int, name)

    def f(self: int, *o: Any) -> Any:
        r = base(self, *o)
        if type(r) is int:
            return CInt(r)
        return r

    f.__name__ = name
    return f


def _cint_cmp(name: str) -> Callable[..., Any]:
    base = getattr(int, name)

    def f(self: int, o: Any) -> Any:
        r = base(self, o)
        if r is not NotImplemented:
            _sig.append(r)
        return r

    f.__name__ = name
    return f


for _n in (
    "__add__ __radd__ __sub__ __rsub__ __mul__ __rmul__ __floordiv__ __rfloordiv__ __mod__"
    " __rmod__ __lshift__ __rlshift__ __rshift__ __rrshift__ __and__ __rand__ __or__ __ror__"
    " __xor__ __rxor__ __neg__ __abs__ __invert__"
).split():
    setattr(CInt, _n, _cint_arith(_n))
for _n in "__lt__ __le__ __gt__ __ge__ __eq__ __ne__".split():
    setattr(CInt, _n, _cint_cmp(_n))
CInt.__hash__ = int.__hash__  # type: ignore[method-assign]


def _cint_bool(self: int) -> bool:
    r = int(self) != 0
    _sig.append(r)
    return r


CInt.__bool__ = _cint_bool  # type: ignore[method-assign]


class CArray:
    """A counting view of a float64 array: element reads/writes count ``load``/``store``."""

    __slots__ = ("a", "shape")

    def __init__(self, a: np.ndarray) -> None:
        if a.dtype != np.float64 or a.ndim != 1:
            raise _bad(f"an array of dtype {a.dtype} and ndim {a.ndim} (float64[:] only)")
        self.a = a
        self.shape = a.shape

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, int):
            _cnt[LOAD] += 1
            return CNum(self.a[i])
        if type(i) is slice:
            return CArray(self.a[i])
        raise _bad(f"array indexing with {type(i).__name__}")

    def __setitem__(self, i: Any, v: Any) -> None:
        if not isinstance(i, int):
            raise _bad(f"array assignment with index {type(i).__name__}")
        _cnt[STORE] += 1
        t = type(v)
        if t is CNum:
            self.a[i] = v.v
        elif t is float:
            self.a[i] = v
        elif isinstance(v, int):
            _cnt[FCVT] += 1
            self.a[i] = float(v)
        else:
            raise _bad(f"storing a {t.__name__} into a float array")

    def __len__(self) -> int:
        return self.a.shape[0]

    def __iter__(self) -> Any:
        raise _bad("iterating over an array (index it in a range loop)")


# ---------------------------------------------------------------- counting math / builtins
def _transcendental(name: str, fn: Callable[..., float]) -> Callable[..., CNum]:
    idx = _IDX[name]

    def f(*args: Any) -> CNum:
        _cnt[idx] += 1
        vals = [_val(a) for a in args]
        try:
            return CNum(fn(*vals))
        except OverflowError:
            return CNum(math.inf)
        except ValueError:
            return CNum(math.nan)

    f.__name__ = name
    return f


class _CountingMath:
    """The ``math`` module as the counted law sees it."""

    def __init__(self) -> None:
        for name in ("exp", "sin", "cos", "tan", "atan", "atan2", "tanh", "log"):
            setattr(self, name, _transcendental(name, getattr(math, name)))
        self.sqrt = _transcendental("fsqrt", math.sqrt)
        self.pi = CNum(math.pi)
        self.e = CNum(math.e)
        self.tau = CNum(math.tau)
        self.inf = CNum(math.inf)
        self.nan = CNum(math.nan)

    @staticmethod
    def floor(x: Any) -> int:
        if isinstance(x, int):
            return x
        _cnt[FFLOOR] += 1
        v = _val(x)
        return CInt(math.floor(v) if math.isfinite(v) else 0)

    @staticmethod
    def isfinite(x: Any) -> bool:
        _cnt[FCLASS] += 1
        r = math.isfinite(_val(x))
        _sig.append(r)
        return r

    @staticmethod
    def isnan(x: Any) -> bool:
        _cnt[FCLASS] += 1
        r = math.isnan(_val(x))
        _sig.append(r)
        return r

    def __getattr__(self, name: str) -> Any:
        raise _bad(f"math.{name}")


class _NumpyGuard:
    def __getattr__(self, name: str) -> Any:
        raise _bad(f"numpy.{name} inside a counted law")


COUNTING_MATH = _CountingMath()
_NP_GUARD = _NumpyGuard()


def _c_abs(x: Any) -> Any:
    if type(x) is CNum:
        return abs(x)
    if isinstance(x, int):
        _cnt[IADD] += 1
        r = abs(int(x))
        return CInt(r) if type(x) is CInt else r
    raise _bad(f"abs of {type(x).__name__}")


def _c_minmax(pick_max: bool) -> Callable[..., Any]:
    def f(*args: Any) -> Any:
        if len(args) < 2:
            raise _bad("max/min over an iterable")
        best = args[0]
        for a in args[1:]:
            if isinstance(a, int) and isinstance(best, int):
                _cnt[ICMP] += 1
                better = int(a) > int(best) if pick_max else int(a) < int(best)
                if type(a) is CInt or type(best) is CInt:
                    _sig.append(better)
            else:
                _cnt[FCMP] += 1
                better = _val(a) > _val(best) if pick_max else _val(a) < _val(best)
                _sig.append(better)
            if better:
                best = a
        return best

    return f


def _c_int(x: Any) -> int:
    if isinstance(x, int):
        return x
    _cnt[FFLOOR] += 1
    v = _val(x)
    return CInt(int(v) if math.isfinite(v) else 0)


def _c_range(*args: Any) -> range:
    plain = tuple(int(a) for a in args)
    if any(type(a) is CInt for a in args):
        _sig.append(plain)  # the loop bounds decide the path
    return range(*plain)


def _c_float(x: Any) -> CNum:
    if type(x) is CNum:
        return x
    if isinstance(x, int):
        _cnt[FCVT] += 1
        return CNum(float(x))
    if type(x) is float:
        return CNum(x)
    raise _bad(f"float({type(x).__name__})")


_BUILTIN_OVERRIDES = {
    "abs": _c_abs,
    "max": _c_minmax(True),
    "min": _c_minmax(False),
    "int": _c_int,
    "float": _c_float,
    "range": _c_range,
}

# ---------------------------------------------------------------- rewriting functions
_REWRITTEN: dict[Any, Callable[..., Any]] = {}  # original function -> counted wrapper
_COUNTED_CODES: set[types.CodeType] = set()


def _is_dispatcher(v: Any) -> bool:
    return hasattr(v, "py_func") and hasattr(v, "overloads")


def counted(fn: Any) -> Callable[..., Any]:
    """The counted rewrite of a numba dispatcher or plain function (memoised).

    Calling the result runs the same bytecode with counting ``math``/builtins and counted
    rewrites of every dispatcher it calls; each call counts one ``call``.
    """
    py = fn.py_func if _is_dispatcher(fn) else fn
    if py in _REWRITTEN:
        return _REWRITTEN[py]
    if not isinstance(py, types.FunctionType):
        raise _bad(f"calling {fn!r} (not a Python function)")
    g: dict[str, Any] = {}
    placeholder: list[Callable[..., Any]] = []

    def wrapper(*args: Any) -> Any:
        _cnt[CALL] += 1
        return placeholder[0](*args)

    _REWRITTEN[py] = wrapper
    for name, v in py.__globals__.items():
        if name in ("math",) and v is math:
            g[name] = COUNTING_MATH
        elif v is np:
            g[name] = _NP_GUARD
        elif _is_dispatcher(v):
            g[name] = _LazyCounted(v)
        else:
            g[name] = v
    g.update(_BUILTIN_OVERRIDES)
    g["__builtins__"] = builtins
    # resolve dispatchers now that this function is registered (recursion-safe)
    for name, v in list(g.items()):
        if isinstance(v, _LazyCounted):
            g[name] = counted(v.fn)
    new = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
    placeholder.append(new)
    _COUNTED_CODES.update(_code_objects(py.__code__))
    wrapper.__name__ = f"counted_{py.__name__}"
    wrapper.__wrapped__ = new  # type: ignore[attr-defined]
    return wrapper


class _LazyCounted:
    def __init__(self, fn: Any) -> None:
        self.fn = fn


def _code_objects(code: types.CodeType) -> list[types.CodeType]:
    out = [code]
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out.extend(_code_objects(c))
    return out


# ---------------------------------------------------------------- bytecode tracing
_NB = [name for name, _ in dis._nb_ops]  # type: ignore[attr-defined]
_FREE = {
    "RESUME",
    "NOP",
    "CACHE",
    "PRECALL",
    "CALL",
    "PUSH_NULL",
    "KW_NAMES",
    "POP_TOP",
    "COPY",
    "SWAP",
    "EXTENDED_ARG",
    "RETURN_VALUE",
    "LOAD_GLOBAL",
    "LOAD_ATTR",
    "LOAD_METHOD",
    "BUILD_TUPLE",
    "UNPACK_SEQUENCE",
    "GET_ITER",
    "BINARY_SUBSCR",  # counted by CArray
    "STORE_SUBSCR",  # counted by CArray
    "BUILD_SLICE",
    "COPY_FREE_VARS",
    "MAKE_CELL",
    "END_FOR",
}
_COND = {
    "POP_JUMP_FORWARD_IF_FALSE",
    "POP_JUMP_FORWARD_IF_TRUE",
    "POP_JUMP_BACKWARD_IF_FALSE",
    "POP_JUMP_BACKWARD_IF_TRUE",
    "POP_JUMP_FORWARD_IF_NONE",
    "POP_JUMP_FORWARD_IF_NOT_NONE",
    "POP_JUMP_BACKWARD_IF_NONE",
    "POP_JUMP_BACKWARD_IF_NOT_NONE",
    "POP_JUMP_IF_FALSE",
    "POP_JUMP_IF_TRUE",
    "POP_JUMP_IF_NONE",
    "POP_JUMP_IF_NOT_NONE",
    "JUMP_IF_FALSE_OR_POP",
    "JUMP_IF_TRUE_OR_POP",
}
# opcode classes in the per-code tables
K_FREE, K_VLOAD, K_VSTORE, K_CONST, K_BINOP, K_CMP, K_NEG, K_NOT, K_COND, K_JUMP, K_BACK, K_ITER = (
    range(12)
)
_TABLES: dict[types.CodeType, dict[int, tuple[int, Any]]] = {}


def _table(code: types.CodeType) -> dict[int, tuple[int, Any]]:
    t = _TABLES.get(code)
    if t is not None:
        return t
    ins = list(dis.get_instructions(code))
    offsets = {i.offset: i for i in ins}
    t = {}
    for n, i in enumerate(ins):
        op = i.opname
        nxt = ins[n + 1].offset if n + 1 < len(ins) else -1
        if op in _FREE:
            t[i.offset] = (K_FREE, None)
        elif op in ("LOAD_FAST", "LOAD_DEREF", "LOAD_CLOSURE", "LOAD_FAST_CHECK"):
            t[i.offset] = (K_VLOAD, None)
        elif op in ("STORE_FAST", "STORE_DEREF"):
            t[i.offset] = (K_VSTORE, None)
        elif op == "LOAD_CONST":
            # a constant tuple/None/code object is free; a number is a literal load
            t[i.offset] = (K_CONST if isinstance(i.argval, int | float) else K_FREE, None)
        elif op == "BINARY_OP":
            t[i.offset] = (K_BINOP, _NB[i.arg])
        elif op == "COMPARE_OP":
            t[i.offset] = (K_CMP, None)
        elif op == "UNARY_NEGATIVE":
            t[i.offset] = (K_NEG, None)
        elif op in ("UNARY_NOT", "UNARY_INVERT"):
            t[i.offset] = (K_NOT, None)
        elif op in _COND:
            t[i.offset] = (K_COND, nxt)
        elif op in ("JUMP_FORWARD", "JUMP_BACKWARD", "JUMP_BACKWARD_NO_INTERRUPT", "JUMP"):
            target = offsets.get(i.argval)
            back = op.startswith("JUMP_BACKWARD") and target is not None
            back = back and target.opname == "FOR_ITER"
            t[i.offset] = (K_BACK if back else K_JUMP, None)
        elif op == "FOR_ITER":
            t[i.offset] = (K_ITER, None)
        else:
            t[i.offset] = (-1, op)
    _TABLES[code] = t
    return t


class _Tracer:
    """Counts opcodes executed in counted frames; raises on uncounted Python frames."""

    def __init__(self) -> None:
        self.binop: dict[str, int] = {}
        self.n = [0] * 12
        self.taken = 0
        self.not_taken = 0
        self.error: str | None = None
        self._pending: tuple[Any, int] | None = None
        self._own = {f.__code__ for f in _INFRA_FUNCS}

    def global_trace(self, frame: types.FrameType, event: str, arg: Any) -> Any:
        if event != "call":
            return None
        code = frame.f_code
        if code in _COUNTED_CODES:
            frame.f_trace_opcodes = True
            frame.f_trace_lines = False
            return self.local_trace
        if code.co_filename == __file__ or code in self._own:
            return None
        if self.error is None:
            self.error = f"a call into uncounted Python code {code.co_name} ({code.co_filename})"
        return None

    def local_trace(self, frame: types.FrameType, event: str, arg: Any) -> Any:
        if event != "opcode":
            return self.local_trace
        off = frame.f_lasti
        p = self._pending
        if p is not None:
            if p[0] is frame:
                if off == p[1]:
                    self.not_taken += 1
                else:
                    self.taken += 1
            self._pending = None
        kind, extra = _table(frame.f_code)[off]
        if kind < 0:
            if self.error is None:
                self.error = f"opcode {extra} in {frame.f_code.co_name}"
            return self.local_trace
        self.n[kind] += 1
        if kind == K_BINOP:
            self.binop[extra] = self.binop.get(extra, 0) + 1
        elif kind == K_COND:
            self._pending = (frame, extra)
        return self.local_trace


_INFRA_FUNCS: list[Any] = []


def _opcode_counts(tr: _Tracer, opf: dict[str, int]) -> list[int]:
    """Integer/control counts from the tracer minus what the CNum dunders already counted."""
    v = [0] * N_FIELDS
    add = sub = mul = div = logic = idivn = 0
    for name, n in tr.binop.items():
        base = name.replace("INPLACE_", "")
        if base == "NB_ADD":
            add += n
        elif base == "NB_SUBTRACT":
            sub += n
        elif base == "NB_MULTIPLY":
            mul += n
        elif base == "NB_TRUE_DIVIDE":
            div += n
        elif base in ("NB_FLOOR_DIVIDE", "NB_REMAINDER"):
            idivn += n
        elif base in ("NB_AND", "NB_OR", "NB_XOR", "NB_LSHIFT", "NB_RSHIFT"):
            logic += n
        else:
            raise _bad(f"the operator {name}")
    i_add = add - opf["add"]
    i_sub = sub - opf["sub"]
    i_mul = mul - opf["mul"]
    i_div = div - opf["div"]
    i_cmp = tr.n[K_CMP] - opf["cmp"]
    i_neg = tr.n[K_NEG] - opf["neg"]
    if min(i_add, i_sub, i_mul, i_div, i_cmp, i_neg) < 0:
        raise UncountableOperation(
            "float operators were invoked outside the bytecode (e.g. from a builtin);"
            " the integer/float split would be wrong"
        )
    if i_div:
        raise _bad("true division of integers")
    v[IADD] = i_add + i_sub + i_neg + logic + tr.n[K_NOT]
    v[IMUL] = i_mul
    v[IDIV] = idivn
    v[ICMP] = i_cmp
    v[_IDX["var_load"]] = tr.n[K_VLOAD]
    v[_IDX["var_store"]] = tr.n[K_VSTORE]
    v[_IDX["const_load"]] = tr.n[K_CONST]
    v[_IDX["branch_taken"]] = tr.taken
    v[_IDX["branch_not_taken"]] = tr.not_taken
    v[_IDX["jump"]] = tr.n[K_JUMP]
    v[_IDX["loop_iter"]] = tr.n[K_ITER]
    return v


# ---------------------------------------------------------------- running a counted call
def _reset_active() -> None:
    global _cnt, _sig
    _cnt = [0] * N_FIELDS
    _sig = []
    for k in _op_float:
        _op_float[k] = 0


def _wrap_arg(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        return CArray(a)
    if type(a) is float or isinstance(a, np.floating):
        return CNum(float(a))
    return a


def _run(
    fn: Callable[..., Any], args: tuple[Any, ...], trace: bool
) -> tuple[Any, list[int], list[int], tuple]:
    """Run ``fn(*args)`` counting; returns (result, float counts, opcode counts, signature)."""
    _reset_active()
    tr = _Tracer() if trace else None
    if tr is not None:
        old = sys.gettrace()
        sys.settrace(tr.global_trace)
        try:
            res = fn(*args)
        finally:
            sys.settrace(old)
        if tr.error is not None:
            raise UncountableOperation(f"cannot count {tr.error}")
        ops = _opcode_counts(tr, _op_float)
    else:
        res = fn(*args)
        ops = [0] * N_FIELDS
    return res, list(_cnt), ops, tuple(_sig)


def count_call(fn: Any, *args: Any) -> tuple[Any, OpCounts]:
    """Run the counted rewrite of ``fn`` on ``args`` (float64 arrays become counting arrays and
    are updated in place, floats become CNum) with full tracing. Returns (result, counts)."""
    c = counted(fn)
    res, fl, ops, _ = _run(c, tuple(_wrap_arg(a) for a in args), trace=True)
    return res, OpCounts.from_list([a + b for a, b in zip(fl, ops, strict=True)])


def count_law_step(
    step: Any, params: np.ndarray, state: np.ndarray, inp: np.ndarray, out: np.ndarray | None = None
) -> OpCounts:
    """Operation counts of one call of a law's step on copies of the given arrays.

    ``step`` is the jitted law (``spec.step``) or its ``py_func``; ``state`` is not modified.
    """
    if out is None:
        out = np.zeros(64)
    _, c = count_call(step, params.copy(), state.copy(), inp.copy(), out.copy())
    return c


@dataclass(frozen=True)
class TickCounts:
    """Counts of one control tick, split into the controller side and the law."""

    controller: OpCounts  # decode (atan2, unwrap, observer), trajectory, DAC encode
    law: OpCounts  # the law's step
    cached: bool  # opcode counts came from the signature cache

    @property
    def total(self) -> OpCounts:
        return self.controller + self.law


class TickCounter:
    """Counts whole control ticks (``rtctl.controller.control_tick``) with a path cache.

    Arrays passed to :meth:`count` are copied, never modified.
    """

    def __init__(self, law_step: Any, rec_width: int, ctrl_off: int, n_out: int) -> None:
        from rtctl.controller import control_tick

        self._tick = counted(control_tick)
        self._law = counted(law_step)
        self.rec_width = rec_width
        self.ctrl_off = ctrl_off
        self.n_out = n_out
        self._rec = np.zeros(rec_width)
        self._law_cnt: list[int] = []
        self._law_ops: dict[str, int] = {}
        self.cache: dict[tuple, tuple[list[int], list[int], list[int], list[int]]] = {}
        self.traced_runs = 0
        self.ticks = 0

        def law_scope(*args: Any) -> Any:
            # counts of the law go into their own vector
            global _cnt
            outer = _cnt
            outer_op = dict(_op_float)
            _cnt = [0] * N_FIELDS
            for k in _op_float:
                _op_float[k] = 0
            try:
                return self._law(*args)
            finally:
                self._law_cnt = _cnt
                self._law_ops = dict(_op_float)
                _cnt = outer
                for k in _op_float:
                    _op_float[k] = outer_op[k] + self._law_ops[k]

        self._law_scope = law_scope

    def _once(self, arrays: tuple[np.ndarray, ...], scalars: tuple[float, ...], trace: bool):
        lp, ls, cp, cs = (CArray(a.copy()) for a in arrays)
        sin_code, cos_code, t, learn = (CNum(float(x)) for x in scalars)
        self._rec[:] = 0.0
        rec = CArray(self._rec)
        args = (self._law_scope, lp, ls, cp, cs, sin_code, cos_code, t, learn, rec)
        args += (self.ctrl_off, self.n_out)
        if not trace:
            _, fl, _, sig = _run(self._tick, args, trace=False)
            return fl, self._law_cnt, None, sig
        # traced: separate the law's opcodes by tracing the law alone in a second scope
        tr_all = _Tracer()
        law_tr = _LawTraceSplit(tr_all, self._law)
        _reset_active()
        old = sys.gettrace()
        sys.settrace(tr_all.global_trace)
        try:
            self._tick(*args)
        finally:
            sys.settrace(old)
        if tr_all.error is not None:
            raise UncountableOperation(f"cannot count {tr_all.error}")
        fl = list(_cnt)
        sig = tuple(_sig)
        law_fl = self._law_cnt
        ops_all = _opcode_counts(tr_all, _op_float)
        ops_law = law_tr.law_ops(self._law_ops)
        ops_ctrl = [a - b for a, b in zip(ops_all, ops_law, strict=True)]
        return fl, law_fl, (ops_ctrl, ops_law), sig

    def count(
        self,
        lp: np.ndarray,
        ls: np.ndarray,
        cp: np.ndarray,
        cs: np.ndarray,
        sin_code: float,
        cos_code: float,
        t: float,
        learn: float,
    ) -> TickCounts:
        """Counts of one ``control_tick`` from the given pre-tick arrays and inputs."""
        self.ticks += 1
        arrays = (lp, ls, cp, cs)
        scalars = (sin_code, cos_code, t, learn)
        fl, law_fl, _, sig = self._once(arrays, scalars, trace=False)
        hit = sig in self.cache
        if not hit:
            self.traced_runs += 1
            fl2, law_fl2, ops, sig2 = self._once(arrays, scalars, trace=True)
            if sig2 != sig or fl2 != fl or law_fl2 != law_fl:
                raise UncountableOperation("a traced and an untraced run of the same tick differ")
            assert ops is not None
            self.cache[sig] = (fl, law_fl, ops[0], ops[1])
        _, _, ops_ctrl, ops_law = self.cache[sig]
        # the law's float counts went to their own vector: ``fl`` is the controller's alone
        ctrl = OpCounts.from_list([a + b for a, b in zip(fl, ops_ctrl, strict=True)])
        law = OpCounts.from_list([a + b for a, b in zip(law_fl, ops_law, strict=True)])
        return TickCounts(controller=ctrl, law=law, cached=hit)


class _LawTraceSplit:
    """Attributes the traced opcodes of the law's frames (and its callees) to the law.

    Installs itself around the tracer: frames entered while the law is running are traced by a
    second tracer as well, so the law's share can be subtracted from the whole tick's.
    """

    def __init__(self, outer: _Tracer, law_wrapper: Callable[..., Any]) -> None:
        self.outer = outer
        self.inner = _Tracer()
        self.depth = 0
        law_codes = {law_wrapper.__wrapped__.__code__}  # type: ignore[attr-defined]
        self.law_codes = law_codes
        orig_global = outer.global_trace

        def global_trace(frame: types.FrameType, event: str, arg: Any) -> Any:
            local = orig_global(frame, event, arg)
            if local is None:
                return None
            if self.depth == 0 and frame.f_code not in self.law_codes:
                return local
            self.depth += 1
            inner_local = self.inner.global_trace(frame, event, arg)

            def both(fr: types.FrameType, ev: str, a: Any) -> Any:
                if ev == "return":
                    self.depth -= 1
                    return None
                local(fr, ev, a)
                if inner_local is not None:
                    inner_local(fr, ev, a)
                return both

            return both

        outer.global_trace = global_trace  # type: ignore[method-assign]

    def law_ops(self, law_opf: dict[str, int]) -> list[int]:
        return _opcode_counts(self.inner, law_opf)


_INFRA_FUNCS.extend([_val, _c_abs, _c_int, _c_float, _wrap_arg, _run])
