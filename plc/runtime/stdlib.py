"""IEC 61131-3 standard functions, type conversions and standard function blocks.

Functions are described by ``StdFunc``: parameter names as the standard spells them, a typing
rule (argument types -> result type) used by the checker, a code emitter used by the compiler and
a folder for compile-time constants. Run-time helpers are plain Python functions collected in
``HELPERS``; the generated module gets them as globals.

The standard function blocks (SR RS R_TRIG F_TRIG CTU CTD CTUD TP TON TOF and the typed variants of
the counters and timers) are ST files in ``std/``, one per FB, written from IEC 61131-3:2013
6.6.3.5 and compiled like user code; the timers read the task's clock through the internal
function ``__NOW()``.
"""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from . import types as T

# ------------------------------------------------------------------ run-time helpers

_F32 = struct.Struct("f")


def f32(x: float) -> float:
    """Round to IEC REAL (IEEE 754 binary32), overflow to +-inf."""
    try:
        return _F32.unpack(_F32.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


class PlcFault(Exception):
    """A run-time error of the PLC program (becomes a Fault of the resource)."""


def idiv(a: int, b: int) -> int:
    """Integer division truncating toward zero (IEC 61131-3 2.5.1.5.2; C semantics)."""
    if b == 0:
        raise PlcFault("division by zero")
    q = abs(a) // abs(b)
    return q if (a < 0) == (b < 0) else -q


def imod(a: int, b: int) -> int:
    """IN1 MOD IN2 = IN1 - (IN1 / IN2) * IN2, so the result has the dividend's sign.

    IEC 61131-3 2nd ed. Table 24 feature 16, footnote: IF IN2 = 0 THEN OUT := 0.
    """
    if b == 0:
        return 0
    q = abs(a) // abs(b)
    q = q if (a < 0) == (b < 0) else -q
    return a - b * q


def rdiv(a: float, b: float) -> float:
    if b == 0:
        raise PlcFault("division by zero")
    return a / b


def oob(i: int, lo: int, hi: int) -> int:
    raise PlcFault(f"array index {i} out of range {lo}..{hi}")


def subrange_fault(v: int, lo: int, hi: int) -> int:
    raise PlcFault(f"value {v} outside subrange {lo}..{hi}")


def r2i(x: float, bits: int, signed: bool) -> int:
    """REAL_TO_<int>: round to nearest, ties to even.

    IEC 61131-3 3rd ed. Table 22 says real-to-integer conversions round to the nearest integer
    (2.6 -> 3, -2.6 -> -3) and leaves ties to IEC 60559, whose default rounding mode is
    round-half-to-even (2.5 -> 2, 3.5 -> 4); Python's round() implements exactly that. The result
    wraps to the destination width like every integer conversion here.
    """
    if x != x or x in (math.inf, -math.inf):
        raise PlcFault(f"conversion of {x} to an integer")
    return wrap(round(x), bits, signed)


def trunc(x: float) -> int:
    if x != x or x in (math.inf, -math.inf):
        raise PlcFault(f"TRUNC of {x}")
    return wrap(int(x), 32, True)


def wrap(v: int, bits: int, signed: bool) -> int:
    m = (1 << bits) - 1
    v &= m
    if signed and v >> (bits - 1):
        v -= 1 << bits
    return v


def sqrt_(x: float) -> float:
    return math.sqrt(x) if x >= 0 else math.nan


def ln_(x: float) -> float:
    if x > 0:
        return math.log(x)
    return -math.inf if x == 0 else math.nan


def log_(x: float) -> float:
    if x > 0:
        return math.log10(x)
    return -math.inf if x == 0 else math.nan


def exp_(x: float) -> float:
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def asin_(x: float) -> float:
    return math.asin(x) if -1 <= x <= 1 else math.nan


def acos_(x: float) -> float:
    return math.acos(x) if -1 <= x <= 1 else math.nan


def trig(fn: Callable[[float], float]) -> Callable[[float], float]:
    def f(x: float) -> float:
        try:
            return fn(x)
        except ValueError:
            return math.nan

    return f


sin_, cos_, tan_ = trig(math.sin), trig(math.cos), trig(math.tan)


def expt(a: float, b: float) -> float:
    try:
        r = float(a) ** b
    except ZeroDivisionError:
        return math.inf
    except OverflowError:
        return math.inf
    if isinstance(r, complex):
        return math.nan
    return r


def iexpt(a: int, b: int) -> int:
    if b < 0:
        if a == 0:
            raise PlcFault("division by zero (0 ** negative)")
        return 1 if a == 1 else (-1 if a == -1 and b % 2 else (1 if a == -1 else 0))
    if b > 4096 and abs(a) > 1:
        return pow(a, b, 1 << 64)
    return a**b


def shl(v: int, n: int, bits: int) -> int:
    if n < 0 or n >= bits:
        return 0
    return (v << n) & ((1 << bits) - 1)


def shr(v: int, n: int, bits: int) -> int:
    if n < 0 or n >= bits:
        return 0
    return (v & ((1 << bits) - 1)) >> n


def rol(v: int, n: int, bits: int) -> int:
    m = (1 << bits) - 1
    v &= m
    n %= bits
    return ((v << n) | (v >> (bits - n))) & m


def ror(v: int, n: int, bits: int) -> int:
    m = (1 << bits) - 1
    v &= m
    n %= bits
    return ((v >> n) | (v << (bits - n))) & m


def mux(k: int, *vals: Any) -> Any:
    if not 0 <= k < len(vals):
        raise PlcFault(f"MUX selector {k} out of range 0..{len(vals) - 1}")
    return vals[k]


def limit(mn: Any, x: Any, mx: Any) -> Any:
    return mn if x < mn else (mx if x > mx else x)


# strings: positions are 1-based (IEC 61131-3 Table 29)
def s_left(s: str, n: int) -> str:
    return s[: max(0, n)]


def s_right(s: str, n: int) -> str:
    return s[len(s) - n :] if 0 < n else ""


def s_mid(s: str, n: int, p: int) -> str:
    if p < 1 or n <= 0:
        return ""
    return s[p - 1 : p - 1 + n]


def s_insert(a: str, b: str, p: int) -> str:
    p = max(0, min(p, len(a)))
    return a[:p] + b + a[p:]


def s_delete(s: str, n: int, p: int) -> str:
    if p < 1 or n <= 0:
        return s
    return s[: p - 1] + s[p - 1 + n :]


def s_replace(a: str, b: str, n: int, p: int) -> str:
    if p < 1:
        p = 1
    n = max(0, n)
    return a[: p - 1] + b + a[p - 1 + n :]


def s_find(a: str, b: str) -> int:
    if not b:
        return 0
    return a.find(b) + 1


def fmt_time(us: int, prefix: str = "T#", unit_ns: int = 1000) -> str:
    ns = us * unit_ns
    if ns == 0:
        return prefix + "0s"
    sign = "-" if ns < 0 else ""
    ns = abs(ns)
    parts = []
    for name, size in (
        ("d", 86_400 * 10**9),
        ("h", 3600 * 10**9),
        ("m", 60 * 10**9),
        ("s", 10**9),
        ("ms", 10**6),
        ("us", 10**3),
        ("ns", 1),
    ):
        q, ns = divmod(ns, size)
        if q:
            parts.append(f"{q}{name}")
    return prefix + sign + "".join(parts)


def fmt_real(x: float, single: bool) -> str:
    if x != x:
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    s = format(x, ".7g" if single else ".15g")
    if "e" not in s and "." not in s:
        s += ".0"
    return s.replace("e", "E")


def fmt_date(us: int) -> str:
    import datetime as _dt

    d = _dt.date(1970, 1, 1) + _dt.timedelta(microseconds=us)
    return f"D#{d.isoformat()}"


def fmt_tod(us: int, prefix: str = "TOD#") -> str:
    us %= 86_400_000_000
    h, rem = divmod(us, 3_600_000_000)
    m, rem = divmod(rem, 60_000_000)
    s, frac = divmod(rem, 1_000_000)
    out = f"{prefix}{h:02d}:{m:02d}:{s:02d}"
    if frac:
        out += f".{frac:06d}".rstrip("0")
    return out


def fmt_dt(us: int) -> str:
    day = us - us % 86_400_000_000
    return "DT#" + fmt_date(day)[2:] + "-" + fmt_tod(us, "")


def s2i(s: str) -> int:
    t = s.strip().replace("_", "")
    try:
        if "#" in t:
            b, d = t.split("#", 1)
            return int(d, int(b))
        return int(t)
    except ValueError:
        try:
            return int(float(t))
        except ValueError:
            return 0


def s2f(s: str) -> float:
    try:
        return float(s.strip().replace("_", ""))
    except ValueError:
        return 0.0


def s2b(s: str) -> bool:
    return s.strip().upper() in ("TRUE", "1")


def s2time(s: str) -> int:
    from .parser import parse_duration_ns

    t = s.strip()
    if "#" in t:
        t = t.split("#", 1)[1]
    try:
        return parse_duration_ns(t) // 1000
    except ValueError:
        return 0


def tdiv(a: int, b: Any) -> int:
    """TIME / number: truncated toward zero, division by zero is a fault."""
    if b == 0:
        raise PlcFault("division by zero")
    if isinstance(b, float):
        return int(a / b)
    return idiv(a, b)


_U32 = struct.Struct(">I")
_U64 = struct.Struct(">Q")
_F32BE = struct.Struct(">f")
_F64BE = struct.Struct(">d")


def u2f(u: int) -> float:
    return _F32BE.unpack(_U32.pack(u & 0xFFFFFFFF))[0]


def f2u(x: float) -> int:
    return _U32.unpack(_F32BE.pack(f32(float(x))))[0]


def u2d(u: int) -> float:
    return _F64BE.unpack(_U64.pack(u & 0xFFFFFFFFFFFFFFFF))[0]


def d2u(x: float) -> int:
    return _U64.unpack(_F64BE.pack(float(x)))[0]


def chk(v: int, lo: int, hi: int) -> int:
    if lo <= v <= hi:
        return v
    raise PlcFault(f"value {v} outside subrange {lo}..{hi}")


HELPERS: dict[str, Any] = {
    "_u2f": u2f,
    "_f2u": f2u,
    "_u2d": u2d,
    "_d2u": d2u,
    "_chk": chk,
    "_f32": f32,
    "_idiv": idiv,
    "_imod": imod,
    "_rdiv": rdiv,
    "_oob": oob,
    "_subrange": subrange_fault,
    "_r2i": r2i,
    "_trunc": trunc,
    "_wrap": wrap,
    "_sqrt": sqrt_,
    "_ln": ln_,
    "_log": log_,
    "_exp": exp_,
    "_sin": sin_,
    "_cos": cos_,
    "_tan": tan_,
    "_asin": asin_,
    "_acos": acos_,
    "_atan": math.atan,
    "_atan2": math.atan2,
    "_expt": expt,
    "_iexpt": iexpt,
    "_shl": shl,
    "_shr": shr,
    "_rol": rol,
    "_ror": ror,
    "_mux": mux,
    "_limit": limit,
    "_left": s_left,
    "_right": s_right,
    "_mid": s_mid,
    "_insert": s_insert,
    "_delete": s_delete,
    "_replace": s_replace,
    "_find": s_find,
    "_fmt_time": fmt_time,
    "_fmt_real": fmt_real,
    "_fmt_date": fmt_date,
    "_fmt_tod": fmt_tod,
    "_fmt_dt": fmt_dt,
    "_s2i": s2i,
    "_s2f": s2f,
    "_s2b": s2b,
    "_s2time": s2time,
    "_tdiv": tdiv,
    "PlcFault": PlcFault,
}


# ------------------------------------------------------------------ conversions (code)


def wrap_code(code: str, t: T.Type) -> str:
    """Code that brings an integer expression back into the range of ``t`` (two's complement)."""
    b = T.base_of(t)
    if not (isinstance(b, T.ElemType) and b.kind in ("int", "bit")):
        return code
    m = (1 << b.bits) - 1
    if b.signed:
        h = 1 << (b.bits - 1)
        return f"((({code}) + {h}) & {m}) - {h}"
    return f"(({code}) & {m})"


def _fits_in(s: T.ElemType, d: T.ElemType) -> bool:
    return s.lo >= d.lo and s.hi <= d.hi


def conv_code(code: str, src: T.Type, dst: T.Type) -> str:
    """Python code converting a value of type ``src`` to ``dst`` (explicit *_TO_* semantics).

    Between a duration or date type and a number or bit string, IEC 61131-3:2013 defines no
    conversion (its type conversion functions, 6.6.2.5, convert TIME only to and from LTIME, and
    DT only to DATE and TOD): TIME_TO_<int>, <int>_TO_TIME, TIME_TO_REAL and the like are each
    implementation's own. The soft PLC counts them in milliseconds as CODESYS and TwinCAT do;
    MatIEC counts seconds (docs/softplc.md, "Conversions"). Portable ST does not use them.
    """
    s, d = T.base_of(src), T.base_of(dst)
    if s is d or (isinstance(s, T.StringType) and isinstance(d, T.StringType)):
        return code
    sk = s.kind
    dk = d.kind
    if isinstance(s, T.EnumType):
        sk = "int"
        s = T.INT
    if s is T.ANY_INT_LIT:
        sk = "int"
    if s is T.ANY_REAL_LIT:
        sk = "real"
    if dk in ("int", "bit"):
        assert isinstance(d, T.ElemType)
        if sk in ("int", "bit"):
            if isinstance(s, T.ElemType) and _fits_in(s, d):
                return code
            return wrap_code(code, d)
        if sk == "bool":
            return f"int({code})"
        if sk == "real":
            return f"_r2i({code}, {d.bits}, {d.signed})"
        if sk == "time":  # TIME_TO_<int>: milliseconds (as CODESYS/TwinCAT; MatIEC: seconds)
            return wrap_code(f"_idiv({code}, 1000)", d)
        if sk == "ltime":  # LTIME_TO_<int>: nanoseconds
            return wrap_code(code, d)
        if sk in ("date", "dt"):  # seconds since 1970
            return wrap_code(f"(({code}) // 1000000)", d)
        if sk == "tod":  # milliseconds since midnight
            return wrap_code(f"(({code}) // 1000)", d)
        if sk == "string":
            return wrap_code(f"_s2i({code})", d)
    if dk == "bool":
        if sk == "string":
            return f"_s2b({code})"
        return f"(({code}) != 0)"
    if dk == "real":
        single = d is T.REAL
        if sk in ("int", "bit", "bool"):
            inner = f"float({code})"
            if single and not (isinstance(s, T.ElemType) and s.bits <= 16):
                inner = f"_f32({inner})"
            return inner
        if sk == "real":
            return f"_f32({code})" if single else f"float({code})"
        if sk == "time":
            return (f"_f32(({code}) / 1000.0)") if single else f"(({code}) / 1000.0)"
        if sk == "ltime":
            return (f"_f32(float({code}))") if single else f"float({code})"
        if sk == "string":
            return f"_f32(_s2f({code}))" if single else f"_s2f({code})"
    if dk == "time":
        if sk in ("int", "bit"):
            return f"(({code}) * 1000)"
        if sk == "real":
            return f"int(({code}) * 1000.0)"
        if sk == "ltime":
            return f"_idiv({code}, 1000)"
        if sk == "string":
            return f"_s2time({code})"
        if sk == "bool":
            return f"(int({code}) * 1000)"
    if dk == "ltime":
        if sk in ("int", "bit"):
            return code
        if sk == "real":
            return f"int({code})"
        if sk == "time":
            return f"(({code}) * 1000)"
    if dk == "date":
        if sk == "dt":
            return f"(({code}) - ({code}) % 86400000000)"
        if sk in ("int", "bit"):
            return f"((({code}) * 1000000) - (({code}) * 1000000) % 86400000000)"
    if dk == "tod":
        if sk == "dt":
            return f"(({code}) % 86400000000)"
        if sk in ("int", "bit"):
            return f"((({code}) * 1000) % 86400000000)"
    if dk == "dt":
        if sk == "date":
            return code
        if sk in ("int", "bit"):
            return f"(({code}) * 1000000)"
    if isinstance(d, T.StringType):
        if sk in ("int", "bit"):
            return f"str({code})"
        if sk == "bool":
            return f"('TRUE' if {code} else 'FALSE')"
        if sk == "real":
            return f"_fmt_real({code}, {s is T.REAL})"
        if sk == "time":
            return f"_fmt_time({code})"
        if sk == "ltime":
            return f"_fmt_time({code}, 'LTIME#', 1)"
        if sk == "date":
            return f"_fmt_date({code})"
        if sk == "tod":
            return f"_fmt_tod({code})"
        if sk == "dt":
            return f"_fmt_dt({code})"
    raise TypeError(f"no conversion from {src} to {dst}")


def implicit_code(code: str, src: T.Type, dst: T.Type) -> str:
    """Code for an implicit (widening) conversion; a no-op for most pairs."""
    s, d = T.base_of(src), T.base_of(dst)
    if s is d:
        return code
    if d.kind == "real" and s.kind != "real":
        if s is T.ANY_INT_LIT:
            return f"float({code})"
        return conv_code(code, s, d)
    if d.kind == "real" and s is T.REAL and d is T.LREAL:
        return code
    if d.kind == "real" and s is T.ANY_REAL_LIT and d is T.REAL:
        return f"_f32({code})"
    if d is T.LTIME and s is T.TIME:
        return f"(({code}) * 1000)"
    return code


# ------------------------------------------------------------------ function table


@dataclass
class StdFunc:
    name: str
    params: list[str]
    typing: Callable[[list[Any], T.Type | None], tuple[T.Type, list[T.Type | None]]]
    emit: Callable[[list[str], list[T.Type], T.Type], str]
    fold: Callable[[list[Any], T.Type, list[Any]], Any] | None = None
    extensible: bool = False
    min_args: int | None = None


def _ty(x: Any) -> T.Type:
    return x.ty


def _common(args: list[Any], what: str) -> T.Type:
    t = T.base_of(_ty(args[0]))
    for a in args[1:]:
        c = T.common_type(t, T.base_of(_ty(a)))
        if c is None:
            raise TypeError(f"no common type for {what} ({', '.join(str(_ty(x)) for x in args)})")
        t = c
    return t


def _settle(t: T.Type, expected: T.Type | None) -> T.Type:
    """A literal-only result adopts the expected type when it can."""
    if t in (T.ANY_INT_LIT, T.ANY_REAL_LIT) and expected is not None and T.widens_to(t, expected):
        return T.base_of(expected)
    return t


def _num_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(_common(args, "arguments"), expected)
    if not T.is_num(t):
        raise TypeError(f"expected numbers, got {t}")
    return t, [t] * len(args)


def _int_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t, at = _num_typing(args, expected)
    if not T.is_int(t):
        raise TypeError(f"expected integers, got {t}")
    return t, at


def _real1_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = T.base_of(_ty(args[0]))
    if t is T.ANY_INT_LIT or t is T.ANY_REAL_LIT:
        t = _settle(T.ANY_REAL_LIT, expected)
        if t is T.ANY_REAL_LIT:
            t = T.LREAL
    elif not T.is_real(t):
        if T.is_int(t) and T.widens_to(t, T.LREAL):
            t = T.REAL if T.widens_to(t, T.REAL) else T.LREAL
        else:
            raise TypeError(f"expected REAL or LREAL, got {t}")
    return t, [t]


def _abs_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(T.base_of(_ty(args[0])), expected)
    if not T.is_num(t):
        raise TypeError(f"expected a number, got {t}")
    return t, [t]


def _cmp_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _common(args, "comparison")
    if isinstance(t, (T.ArrayType, T.StructType, T.FBType)):
        raise TypeError(f"{t} values cannot be compared")
    return T.BOOL, [t] * len(args)


def _any_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(T.base_of(_ty(args[0])), expected)
    if isinstance(_ty(args[0]), (T.EnumType, T.ArrayType, T.StructType)):
        t = _ty(args[0])
    return t, [t]


def _sel_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    if T.base_of(_ty(args[0])) is not T.BOOL:
        raise TypeError(f"G must be BOOL, got {_ty(args[0])}")
    t = _settle(_common(args[1:], "IN0 and IN1"), expected)
    return t, [T.BOOL, t, t]


def _minmax_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(_common(args, "arguments"), expected)
    if isinstance(t, (T.ArrayType, T.StructType, T.FBType)) or t is T.BOOL:
        raise TypeError(f"{t} values have no order")
    return t, [t] * len(args)


def _mux_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    if not T.is_anyint_or_bit(_ty(args[0])):
        raise TypeError(f"K must be an integer, got {_ty(args[0])}")
    t = _settle(_common(args[1:], "inputs"), expected)
    return t, [None, *([t] * (len(args) - 1))]


def _bitwise_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(_common(args, "arguments"), expected)
    if not (t is T.BOOL or t.kind == "bit" or t is T.ANY_INT_LIT):
        raise TypeError(f"expected BOOL or bit strings, got {t}")
    return t, [t] * len(args)


def _shift_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _settle(T.base_of(_ty(args[0])), expected)
    if not T.is_anyint_or_bit(t) or t is T.ANY_INT_LIT:
        if t is T.ANY_INT_LIT:
            t = T.DWORD
        else:
            raise TypeError(f"IN must be a bit string or integer, got {_ty(args[0])}")
    if not T.is_anyint_or_bit(_ty(args[1])):
        raise TypeError(f"N must be an integer, got {_ty(args[1])}")
    return t, [t, None]


def _string_arg(a: Any, what: str) -> T.Type:
    t = _ty(a)
    if not isinstance(t, T.StringType):
        raise TypeError(f"{what} must be a STRING, got {t}")
    return t


def _int_arg(a: Any, what: str) -> None:
    if not T.is_anyint_or_bit(_ty(a)):
        raise TypeError(f"{what} must be an integer, got {_ty(a)}")


def _str_typing(
    pattern: str,
) -> Callable[[list[Any], T.Type | None], tuple[T.Type, list[T.Type | None]]]:
    # pattern letters: S string, I integer; result: first char of name selects
    def typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
        at: list[T.Type | None] = []
        for i, a in enumerate(args):
            k = pattern[min(i, len(pattern) - 1)]
            if k == "S":
                at.append(_string_arg(a, f"argument {i + 1}"))
            else:
                _int_arg(a, f"argument {i + 1}")
                at.append(None)
        first = at[0] if at and isinstance(at[0], T.StringType) else None
        return (T.WSTRING if first is not None and first.wide else T.STRING), at

    return typing


def _len_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    return T.INT, [_string_arg(args[0], "IN")]


def _find_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    return T.INT, [_string_arg(args[0], "IN1"), _string_arg(args[1], "IN2")]


def _trunc_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = T.base_of(_ty(args[0]))
    if not T.is_real(t):
        raise TypeError(f"expected REAL or LREAL, got {t}")
    return T.DINT, [T.LREAL if t is T.ANY_REAL_LIT else t]


def _expt_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t, _ = _real1_typing(args[:1], expected)
    if not T.is_num(_ty(args[1])):
        raise TypeError(f"IN2 must be a number, got {_ty(args[1])}")
    return t, [t, None]


def _atan2_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    t = _common(args, "Y and X")
    t, _ = _real1_typing([_Typed(t)], expected)
    return t, [t, t]


class _Typed:
    def __init__(self, t: T.Type) -> None:
        self.ty = t


def _fixed_typing(
    params: list[T.Type], result: T.Type
) -> Callable[[list[Any], T.Type | None], tuple[T.Type, list[T.Type | None]]]:
    def typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
        return result, list(params)

    return typing


def _time_num_typing(
    args: list[Any], expected: T.Type | None
) -> tuple[T.Type, list[T.Type | None]]:
    if not T.is_num(_ty(args[1])):
        raise TypeError(f"IN2 must be a number, got {_ty(args[1])}")
    return T.TIME, [T.TIME, None]


def _fold_fmt(fmt: str) -> Callable[[list[Any], T.Type, list[Any]], Any]:
    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        return eval(fmt.format(*(repr(x) for x in v)))  # noqa: S307 - our own format strings

    return fold


def _now_typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
    return T.TIME, []


def _real_wrap(t: T.Type, code: str) -> str:
    return f"_f32({code})" if T.base_of(t) is T.REAL else code


def _emit_arith(op: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        b = T.base_of(rt)
        if op in ("+", "*"):
            code = f" {op} ".join(f"({x})" for x in a)
        elif op == "-":
            code = f"({a[0]}) - ({a[1]})"
        elif op == "/":
            if b.kind == "real" or b is T.ANY_REAL_LIT:
                return _real_wrap(rt, f"_rdiv({a[0]}, {a[1]})")
            return wrap_code(f"_idiv({a[0]}, {a[1]})", rt)
        else:
            return f"_imod({a[0]}, {a[1]})"
        if b.kind == "real":
            return _real_wrap(rt, code)
        return wrap_code(code, rt)

    return emit


def _fold_arith(op: str) -> Callable[[list[Any], T.Type, list[Any]], Any]:
    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        from .checker import fold_arith

        r = v[0]
        for x in v[1:]:
            r = fold_arith(op, r, x, rt)
        return r

    return fold


_CMP_OPS = {"GT": ">", "GE": ">=", "EQ": "==", "LE": "<=", "LT": "<", "NE": "!="}


def _emit_cmp(op: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        if len(a) == 2:
            return f"(({a[0]}) {op} ({a[1]}))"
        return "(" + " and ".join(f"(({a[i]}) {op} ({a[i + 1]}))" for i in range(len(a) - 1)) + ")"

    return emit


def _fold_cmp(op: str) -> Callable[[list[Any], T.Type, list[Any]], Any]:
    import operator

    f = {
        ">": operator.gt,
        ">=": operator.ge,
        "==": operator.eq,
        "<=": operator.le,
        "<": operator.lt,
        "!=": operator.ne,
    }[op]

    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        return all(f(v[i], v[i + 1]) for i in range(len(v) - 1))

    return fold


def _emit_math(helper: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        return _real_wrap(rt, f"{helper}({a[0]})")

    return emit


def _fold_math(fn: Callable[[float], float]) -> Callable[[list[Any], T.Type, list[Any]], Any]:
    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        r = fn(float(v[0]))
        return f32(r) if T.base_of(rt) is T.REAL else r

    return fold


def _emit_abs(a: list[str], at: list[T.Type], rt: T.Type) -> str:
    b = T.base_of(rt)
    if b.kind == "real":
        return f"abs({a[0]})"
    return wrap_code(f"abs({a[0]})", rt)


def _emit_bitwise(op: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        if T.base_of(rt) is T.BOOL:
            pyop = {"&": "and", "|": "or", "^": "!="}[op]
            if pyop == "!=":
                code = f"(({a[0]}) != ({a[1]}))"
                for x in a[2:]:
                    code = f"({code} != ({x}))"
                return code
            return "(" + f" {pyop} ".join(f"({x})" for x in a) + ")"
        return "(" + f" {op} ".join(f"({x})" for x in a) + ")"

    return emit


def _bits_of(t: T.Type) -> int:
    b = T.base_of(t)
    return b.bits if isinstance(b, T.ElemType) else 32


def _simple_code(c: str) -> bool:
    """A name, a member or a literal (\x00n\x00 is the compiler's placeholder of a variable)."""
    return (
        c.replace("_", "a").replace(".", "a").replace("\x00", "a").isalnum()
        or c.lstrip("-").isdigit()
    )


_SHIFT_TMP = itertools.count(1)  # unique names for the inline SHL's shift count


def _emit_shift(helper: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        bits = _bits_of(rt)
        b = T.base_of(rt)
        if helper == "_shl" and _simple_code(a[1]) and isinstance(b, T.ElemType) and not b.signed:
            # inline SHL of an unsigned value: (IN << N) masked; N outside 0..bits-1 gives 0
            m = (1 << bits) - 1
            if "." in a[1]:
                # a member (list[i].lane): read once, in the range test (evaluated first)
                n = f"_sn{next(_SHIFT_TMP)}"
                return f"((({a[0]}) << {n}) & {m} if 0 <= ({n} := {a[1]}) < {bits} else 0)"
            return f"((({a[0]}) << {a[1]}) & {m} if 0 <= {a[1]} < {bits} else 0)"
        if helper == "_shr" and _simple_code(a[1]) and isinstance(b, T.ElemType) and not b.signed:
            # inline SHR of an unsigned value: (IN masked) >> N; N outside 0..bits-1 gives 0
            m = (1 << bits) - 1
            if a[1].isdigit():
                return f"((({a[0]}) & {m}) >> {a[1]})" if int(a[1]) < bits else "0"
            if "." in a[1]:
                n = f"_sn{next(_SHIFT_TMP)}"
                return f"((({a[0]}) & {m}) >> {n} if 0 <= ({n} := {a[1]}) < {bits} else 0)"
            return f"((({a[0]}) & {m}) >> {a[1]} if 0 <= {a[1]} < {bits} else 0)"
        code = f"{helper}({a[0]}, {a[1]}, {bits})"
        b = T.base_of(rt)
        if isinstance(b, T.ElemType) and b.signed:
            return wrap_code(code, rt)
        return code

    return emit


def _e(fmt: str) -> Callable[[list[str], list[T.Type], T.Type], str]:
    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        return fmt.format(*a, args=", ".join(a))

    return emit


def _f(fn: Callable[..., Any]) -> Callable[[list[Any], T.Type, list[Any]], Any]:
    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        return fn(*v)

    return fold


def _emit_expt(a: list[str], at: list[T.Type], rt: T.Type) -> str:
    return _real_wrap(rt, f"_expt({a[0]}, {a[1]})")


def _emit_limit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
    return f"_limit({a[0]}, {a[1]}, {a[2]})"


def _build_table() -> dict[str, StdFunc]:
    t: dict[str, StdFunc] = {}

    def add(f: StdFunc) -> None:
        t[f.name] = f

    add(StdFunc("ABS", ["IN"], _abs_typing, _emit_abs, _f(abs)))
    for nm, helper, fn in (
        ("SQRT", "_sqrt", sqrt_),
        ("LN", "_ln", ln_),
        ("LOG", "_log", log_),
        ("EXP", "_exp", exp_),
        ("SIN", "_sin", sin_),
        ("COS", "_cos", cos_),
        ("TAN", "_tan", tan_),
        ("ASIN", "_asin", asin_),
        ("ACOS", "_acos", acos_),
        ("ATAN", "_atan", math.atan),
    ):
        add(StdFunc(nm, ["IN"], _real1_typing, _emit_math(helper), _fold_math(fn)))
    add(
        StdFunc(
            "ATAN2",
            ["Y", "X"],
            _atan2_typing,
            lambda a, at, rt: _real_wrap(rt, f"_atan2({a[0]}, {a[1]})"),
            _f(math.atan2),
        )
    )
    add(StdFunc("EXPT", ["IN1", "IN2"], _expt_typing, _emit_expt, None))
    add(
        StdFunc(
            "ADD",
            ["IN1", "IN2"],
            _num_typing,
            _emit_arith("+"),
            _fold_arith("+"),
            extensible=True,
            min_args=2,
        )
    )
    add(
        StdFunc(
            "MUL",
            ["IN1", "IN2"],
            _num_typing,
            _emit_arith("*"),
            _fold_arith("*"),
            extensible=True,
            min_args=2,
        )
    )
    add(StdFunc("SUB", ["IN1", "IN2"], _num_typing, _emit_arith("-"), _fold_arith("-")))
    add(StdFunc("DIV", ["IN1", "IN2"], _num_typing, _emit_arith("/"), _fold_arith("/")))
    add(StdFunc("MOD", ["IN1", "IN2"], _int_typing, _emit_arith("MOD"), _fold_arith("MOD")))
    for nm, op in _CMP_OPS.items():
        ext = nm not in ("NE",)
        add(
            StdFunc(
                nm,
                ["IN1", "IN2"],
                _cmp_typing,
                _emit_cmp(op),
                _fold_cmp(op),
                extensible=ext,
                min_args=2,
            )
        )
    add(StdFunc("MOVE", ["IN"], _any_typing, _e("{0}"), _f(lambda x: x)))
    add(StdFunc("SHL", ["IN", "N"], _shift_typing, _emit_shift("_shl"), None))
    add(StdFunc("SHR", ["IN", "N"], _shift_typing, _emit_shift("_shr"), None))
    add(StdFunc("ROL", ["IN", "N"], _shift_typing, _emit_shift("_rol"), None))
    add(StdFunc("ROR", ["IN", "N"], _shift_typing, _emit_shift("_ror"), None))
    add(
        StdFunc(
            "AND",
            ["IN1", "IN2"],
            _bitwise_typing,
            _emit_bitwise("&"),
            None,
            extensible=True,
            min_args=2,
        )
    )
    add(
        StdFunc(
            "OR",
            ["IN1", "IN2"],
            _bitwise_typing,
            _emit_bitwise("|"),
            None,
            extensible=True,
            min_args=2,
        )
    )
    add(
        StdFunc(
            "XOR",
            ["IN1", "IN2"],
            _bitwise_typing,
            _emit_bitwise("^"),
            None,
            extensible=True,
            min_args=2,
        )
    )
    add(
        StdFunc(
            "SEL",
            ["G", "IN0", "IN1"],
            _sel_typing,
            _e("(({2}) if ({0}) else ({1}))"),
            _f(lambda g, a, b: b if g else a),
        )
    )
    add(
        StdFunc(
            "MAX",
            ["IN1", "IN2"],
            _minmax_typing,
            _e("max({args})"),
            _f(max),
            extensible=True,
            min_args=1,
        )
    )
    add(
        StdFunc(
            "MIN",
            ["IN1", "IN2"],
            _minmax_typing,
            _e("min({args})"),
            _f(min),
            extensible=True,
            min_args=1,
        )
    )
    add(StdFunc("LIMIT", ["MN", "IN", "MX"], _minmax_typing, _emit_limit, _f(limit)))
    add(
        StdFunc(
            "MUX",
            ["K", "IN0", "IN1"],
            _mux_typing,
            _e("_mux({args})"),
            _f(mux),
            extensible=True,
            min_args=2,
        )
    )
    add(StdFunc("LEN", ["IN"], _len_typing, _e("len({0})"), _f(len)))
    add(StdFunc("LEFT", ["IN", "L"], _str_typing("SI"), _e("_left({0}, {1})"), _f(s_left)))
    add(StdFunc("RIGHT", ["IN", "L"], _str_typing("SI"), _e("_right({0}, {1})"), _f(s_right)))
    add(StdFunc("MID", ["IN", "L", "P"], _str_typing("SII"), _e("_mid({0}, {1}, {2})"), _f(s_mid)))
    add(
        StdFunc(
            "CONCAT",
            ["IN1", "IN2"],
            _str_typing("S"),
            _e("''.join(({args},))"),
            _f(lambda *s: "".join(s)),
            extensible=True,
            min_args=1,
        )
    )
    add(
        StdFunc(
            "INSERT",
            ["IN1", "IN2", "P"],
            _str_typing("SSI"),
            _e("_insert({0}, {1}, {2})"),
            _f(s_insert),
        )
    )
    add(
        StdFunc(
            "DELETE",
            ["IN", "L", "P"],
            _str_typing("SII"),
            _e("_delete({0}, {1}, {2})"),
            _f(s_delete),
        )
    )
    add(
        StdFunc(
            "REPLACE",
            ["IN1", "IN2", "L", "P"],
            _str_typing("SSII"),
            _e("_replace({0}, {1}, {2}, {3})"),
            _f(s_replace),
        )
    )
    add(StdFunc("FIND", ["IN1", "IN2"], _find_typing, _e("_find({0}, {1})"), _f(s_find)))
    add(StdFunc("TRUNC", ["IN"], _trunc_typing, _e("_trunc({0})"), _f(trunc)))
    add(StdFunc("__NOW", [], _now_typing, _e("_now"), None))
    # IEC 61131-3 2nd ed. Table 30: functions of time data types
    for nm, a, b, r, fmt in (
        ("ADD_TIME", T.TIME, T.TIME, T.TIME, "({0} + {1})"),
        ("ADD_TOD_TIME", T.TOD, T.TIME, T.TOD, "(({0} + {1}) % 86400000000)"),
        ("ADD_DT_TIME", T.DT, T.TIME, T.DT, "({0} + {1})"),
        ("SUB_TIME", T.TIME, T.TIME, T.TIME, "({0} - {1})"),
        ("SUB_DATE_DATE", T.DATE, T.DATE, T.TIME, "({0} - {1})"),
        ("SUB_TOD_TIME", T.TOD, T.TIME, T.TOD, "(({0} - {1}) % 86400000000)"),
        ("SUB_TOD_TOD", T.TOD, T.TOD, T.TIME, "({0} - {1})"),
        ("SUB_DT_TIME", T.DT, T.TIME, T.DT, "({0} - {1})"),
        ("SUB_DT_DT", T.DT, T.DT, T.TIME, "({0} - {1})"),
        ("CONCAT_DATE_TOD", T.DATE, T.TOD, T.DT, "({0} + {1})"),
    ):
        add(StdFunc(nm, ["IN1", "IN2"], _fixed_typing([a, b], r), _e(fmt), _fold_fmt(fmt)))
    add(
        StdFunc(
            "MUL_TIME",
            ["IN1", "IN2"],
            _time_num_typing,
            _e("int({0} * {1})"),
            _f(lambda a, b: int(a * b)),
        )
    )
    add(StdFunc("DIV_TIME", ["IN1", "IN2"], _time_num_typing, _e("_tdiv({0}, {1})"), None))
    return t


STD_FUNCTIONS: dict[str, StdFunc] = _build_table()

_CONV_NAMES = {**{k: v for k, v in T.ELEMENTARY.items()}}


@lru_cache(maxsize=512)
def conversion_spec(name: str) -> StdFunc | None:
    """``X_TO_Y`` (and the generic ``TO_Y``) conversion functions, or None."""
    k = name.upper()
    src: T.Type | None = None
    if k.startswith("TO_"):
        dst = _CONV_NAMES.get(k[3:])
    else:
        if "_TO_" not in k:
            return None
        a, _, b = k.partition("_TO_")
        # TIME_OF_DAY_TO_... and DATE_AND_TIME_TO_... contain one more '_TO_'-free part
        src = _CONV_NAMES.get(a)
        dst = _CONV_NAMES.get(b)
        if src is None or dst is None:
            return None
    if dst is None:
        return None
    fixed_src = src

    def typing(args: list[Any], expected: T.Type | None) -> tuple[T.Type, list[T.Type | None]]:
        at = T.base_of(_ty(args[0]))
        s = fixed_src
        if s is None:
            s = at
            if s is T.ANY_INT_LIT:
                s = T.LINT
            elif s is T.ANY_REAL_LIT:
                s = T.LREAL
        elif not T.widens_to(at, s) and not (
            isinstance(at, T.StringType) and isinstance(s, T.StringType)
        ):
            raise TypeError(f"argument is {_ty(args[0])}, expected {s}")
        conv_code("x", s, dst)  # raises TypeError if there is no such conversion
        return dst, [s]

    def emit(a: list[str], at: list[T.Type], rt: T.Type) -> str:
        return conv_code(a[0], at[0], dst)

    def fold(v: list[Any], rt: T.Type, at: list[Any]) -> Any:
        code = conv_code("x", at[0], dst)
        return eval(code, dict(HELPERS), {"x": v[0]})  # noqa: S307 - our own generated code

    return StdFunc(k, ["IN"], typing, emit, fold)


# ------------------------------------------------------------------ standard function blocks

# IEC 61131-3:2013 (ed. 3) 6.6.3.5: one ST file per standard FB in ``std/`` (bistables Table 43,
# edge detection Table 44, counters Table 45 with their typed variants, timers Table 46 with their
# LTIME variants), each citing its clause. They are compiled like user code; the timers read the
# task clock through the internal function ``__NOW()``, latched at the start of the task's scan
# (like MatIEC's __CURRENT_TIME), so results are deterministic on the virtual clock.
# Where MatIEC and CODESYS differ from these bodies: docs/softplc.md, "Standard function blocks".
STD_FB_DIR = Path(__file__).with_name("std")

STD_FB_NAMES = tuple(sorted(p.stem for p in STD_FB_DIR.glob("*.st")))

# What a project gets when the caller does not say which FBs it names: the ten FBs of the
# 2nd edition. Every standard FB is compiled into every project that gets it (about 1 ms of load
# time each), so the typed variants come only with ``std_fb_files(files)``.
STD_FB_CLASSIC = ("SR", "RS", "R_TRIG", "F_TRIG", "CTU", "CTD", "CTUD", "TP", "TON", "TOF")


def std_fb_source(name: str) -> str:
    """The ST text of one standard FB (``std_fb_source("TON")``)."""
    return (STD_FB_DIR / f"{name.upper()}.st").read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _std_fb_pickles() -> dict[str, bytes]:
    import pickle

    from .parser import parse_text

    out: dict[str, bytes] = {}
    for name in STD_FB_NAMES:
        diags: list[Any] = []
        sf = parse_text(std_fb_source(name), f"<std>/{name}.st", diags)
        errors = [d for d in diags if d.severity == "error"]
        if errors:
            raise RuntimeError(f"standard library does not parse: {errors[0]}")
        out[name] = pickle.dumps(sf)
    return out


def _spec_names(spec: Any, out: set[str]) -> None:
    from . import ast as A

    if isinstance(spec, A.NamedTypeSpec):
        out.add(spec.name.upper())
    elif isinstance(spec, A.ArrayTypeSpec):
        _spec_names(spec.element, out)
    elif isinstance(spec, A.StructTypeSpec):
        for f in spec.fields:
            _spec_names(f.spec, out)


def std_fb_names_used(files: Any) -> set[str]:
    """The standard FBs that parsed source files declare instances of (in any VAR block, array,
    struct or type) or name a POU, type or variable after (the checker reports a POU, type or
    global of a standard FB's name only when that FB is compiled in)."""
    names: set[str] = set()
    for sf in files:
        blocks = [gb.block for gb in sf.globals]
        for pou in sf.pous:
            names.add(pou.name.upper())
            blocks.extend(pou.var_blocks)
        for cfg in sf.configurations:
            blocks.extend(cfg.var_blocks)
            for res in cfg.resources:
                blocks.extend(res.var_blocks)
        for td in sf.types:
            names.add(td.name.upper())
            _spec_names(td.spec, names)
        for vb in blocks:
            for d in vb.decls:
                _spec_names(d.spec, names)
                names.update(nm.upper() for nm, _ in d.names)
    return names & set(STD_FB_NAMES)


def std_fb_files(files: Any = None, names: Any = None) -> list[Any]:
    """The parsed standard FBs, one source file each (a fresh AST each call: the checker
    annotates it). ``files``: the project's parsed source files, to get only the standard FBs
    they name (``std_fb_names_used``); ``names``: the FBs wanted, by name. Neither: the ten
    classic FBs (``STD_FB_CLASSIC``)."""
    import pickle

    if names is not None:
        wanted = sorted({n.upper() for n in names})
    elif files is not None:
        wanted = sorted(std_fb_names_used(files))
    else:
        wanted = list(STD_FB_CLASSIC)
    pickles = _std_fb_pickles()
    unknown = [n for n in wanted if n not in pickles]
    if unknown:
        raise ValueError(
            f"not a standard FB: {', '.join(unknown)} (known: {', '.join(STD_FB_NAMES)})"
        )
    return [pickle.loads(pickles[n]) for n in wanted]  # noqa: S301 - our own bytes
