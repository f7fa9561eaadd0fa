"""Input validators with one message format, for the dataclasses, ``simulate`` and the TOML reader.

Every refusal is a ``ValueError`` reading ``"<where>.<field> = <value!r> <what is wrong>;
allowed: <range>"`` (``where`` may be empty). A number is a real int/float (a bool is not a
number), a real NumPy scalar or a real array; strings, None, complex values, lists, tuples
and dicts are refused. Traced values (``jax.core.Tracer``) pass unchecked: values built inside
``jit``/``grad``/``vmap`` are validated by the kernel's validity flag instead
(``model.physically_valid``). A concrete array of any shape (a batch of values, as vmap and
tree operations rebuild the dataclasses) is checked element by element. Objects of any other
type pass: JAX rebuilds pytrees with placeholder leaves of its own.
"""

from __future__ import annotations

import math
import numbers

import jax
import numpy as np

__all__ = ["concrete_float", "number", "integer", "string", "real_sequence", "is_traced"]

_REFUSED = (bool, np.bool_, str, bytes, complex, np.complexfloating, list, tuple, dict, set, type(None))


def is_traced(value) -> bool:
    """True for a JAX tracer (a value inside jit/grad/vmap)."""
    return isinstance(value, jax.core.Tracer)


def concrete_float(value):
    """The value as a Python float when it is a concrete real scalar, else None (tracer, array,
    bool, anything else)."""
    if is_traced(value) or isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    if isinstance(value, (np.ndarray, jax.Array)):
        if value.ndim == 0 and value.dtype.kind in "fiu":
            return float(value)
    return None


def _name(where, field):
    return f"{where}.{field}" if where else field


def _range_text(name, low, low_inclusive, high, high_inclusive):
    lo = "" if low is None else (f"{low:g} <= " if low_inclusive else f"{low:g} < ")
    hi = "" if high is None else (f" <= {high:g}" if high_inclusive else f" < {high:g}")
    return f"{lo}{name}{hi}" if (lo or hi) else "a finite number"


def number(where, field, value, *, low=None, low_inclusive=False, high=None, high_inclusive=False,
           allowed=None, unit=""):
    """Check a real number (or a concrete real array, elementwise); returns ``value`` unchanged.

    Args:
        where: owner of the field in messages ("Section", "simulation", ""), field: its name.
        low, high: bounds (None: none); ``*_inclusive`` makes a bound allowed.
        allowed: the allowed range as the message states it (default: from the bounds).
        unit: unit shown in the message, e.g. "s".
    Raises:
        ValueError: not a real number, not finite, or out of the bounds.
    """
    name = _name(where, field)
    rng = allowed or _range_text(field, low, low_inclusive, high, high_inclusive)
    tail = f" ({unit + ', ' if unit else ''}finite)"
    if is_traced(value):
        return value
    if isinstance(value, _REFUSED):
        raise ValueError(f"{name} = {value!r} is not a number ({type(value).__name__}); allowed: {rng}{tail}")
    if isinstance(value, (np.ndarray, jax.Array)):
        if value.dtype.kind not in "fiu":
            raise ValueError(f"{name} = {value!r} is not a real number (dtype {value.dtype}); "
                             f"allowed: {rng}{tail}")
        arr = np.asarray(value, dtype=float)
    elif isinstance(value, (numbers.Real, np.integer, np.floating)):
        try:
            arr = np.asarray(float(value))
        except OverflowError:  # an int beyond the float range
            arr = np.asarray(math.inf if value > 0 else -math.inf)
    else:
        return value  # a JAX placeholder leaf (tree ops, vmap axis specs)
    if arr.size == 0:
        return value
    ok = bool(np.all(np.isfinite(arr)))
    if ok and low is not None:
        ok = bool(np.all(arr >= low) if low_inclusive else np.all(arr > low))
    if ok and high is not None:
        ok = bool(np.all(arr <= high) if high_inclusive else np.all(arr < high))
    if not ok:
        raise ValueError(f"{name} = {value!r} is out of range; allowed: {rng}{tail}")
    return value


def integer(where, field, value, *, low=None, high=None) -> int:
    """Check an integer (a bool, a float such as 5.0 or a string is refused); returns it as int."""
    name = _name(where, field)
    rng = f">= {low}" if high is None and low is not None else _range_text(field, low, True, high, True)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} = {value!r} is not an integer ({type(value).__name__}); allowed: "
                         f"integer {rng}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: integer {rng}")
    return int(value)


def string(where, field, value, allowed=None) -> str:
    """Check a string, one of ``allowed`` when given; returns it."""
    name = _name(where, field)
    choices = "" if allowed is None else ", ".join(repr(a) for a in allowed)
    if not isinstance(value, str):
        raise ValueError(f"{name} = {value!r} is not a string ({type(value).__name__}); allowed: "
                         + (choices or "a string"))
    if allowed is not None and value not in allowed:
        raise ValueError(f"{name} = {value!r} is not known; allowed: {choices}")
    return value


def real_sequence(where, field, value, *, min_len=1, max_len=None, low=None, low_inclusive=False,
                  unit="", values=True) -> tuple:
    """Check a list/tuple/1-D array of real numbers (each checked by ``number``; ``values=False``:
    their types only, the caller checks the values); returns a tuple of floats. A bare number
    or a string is refused."""
    name = _name(where, field)
    size = f"{min_len}" if max_len == min_len else f">= {min_len}" if max_len is None else f"{min_len}..{max_len}"
    each = "" if low is None else f", each {'>=' if low_inclusive else '>'} {low:g}"
    allowed = f"a list of {size} number(s){each}"
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{name} = {value!r} is not a list ({type(value).__name__}); allowed: {allowed}")
    if len(value) == 0 < min_len:
        raise ValueError(f"{name} = {value!r} is empty; allowed: {allowed}")
    if len(value) < min_len or (max_len is not None and len(value) > max_len):
        raise ValueError(f"{name} = {value!r} has {len(value)} element(s); allowed: {allowed}")
    for v in value:
        if is_traced(v) or isinstance(v, _REFUSED) or not isinstance(v, (numbers.Real, np.integer, np.floating)):
            raise ValueError(f"{name} = {value!r} contains {v!r}, not a number; allowed: {allowed}")
        if values:
            try:
                number(where, field, v, low=low, low_inclusive=low_inclusive, allowed=allowed, unit=unit)
            except ValueError:
                raise ValueError(f"{name} contains {v!r}, out of range; allowed: {allowed}") from None
    try:
        return tuple(float(v) for v in value)
    except OverflowError:  # an int beyond the float range
        raise ValueError(f"{name} = {value!r} is out of range; allowed: {allowed}") from None
