"""Measured vehicle records: CSV reading and cleaning for the identification.

A record is a table of time stamps (s) and vertical body acceleration (m/s^2 or g). The
cleaning, in this order (each step that changes the data adds a note, issued as a
``MeasuredDataWarning`` and kept in ``Record.notes``):

1. rows whose time stamp is missing are dropped;
2. time stamps must then increase strictly (a repeated or decreasing stamp is an error);
3. leading and trailing NaN accelerations are trimmed;
4. gaps: a time step longer than ``gap_factor`` x the median step is a gap; interior NaN
   runs are gaps too. A gap of at most ``max_gap`` seconds (from the last good sample before
   it to the first one after) is bridged by linear interpolation; a longer one is an error
   (cut the record there, or raise ``max_gap``);
5. non-uniform time stamps (a spread of the steps that are not gaps, (max - min) / median
   step as ``sampling.sampling`` defines it, above ``uniform_tol``) are resampled by linear
   interpolation onto a uniform grid at the median step;
6. plausibility (``ImplausibleRecordWarning``, in the notes too): a sampling interval that
   looks like ms, a constant signal, outliers, a gravity offset of the other unit;
7. "g" is converted with g = 9.81 m/s^2, and the mean is removed (a constant gravity offset
   and any sensor bias; the spectrum is detrended anyway, the note reports the offset).

Errors are ``ValueError`` with a one-line message naming the file, line or column.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np

from vcb_jax.crossing.simulate import GRAVITY
from vcb_jax.identification.sampling import sampling

__all__ = ["Record", "MeasuredDataWarning", "ImplausibleRecordWarning", "read_csv", "clean", "resample", "UNITS"]

UNITS = ("m/s2", "g")
_NAN_TOKENS = {"", "nan", "na", "n/a", "null", "none", "-"}


class MeasuredDataWarning(UserWarning):
    """A measured record was altered (resampled, interpolated, trimmed, offset removed)."""


class ImplausibleRecordWarning(MeasuredDataWarning):
    """A measured record looks wrong for a vehicle's body acceleration: a sampling interval
    that looks like milliseconds, a zero or constant signal, outliers, a gravity offset that
    says the units are g (or m/s^2 read as g)."""


MS_LIKE_DT = 0.5
"""A sampling interval >= this, s, looks like time stamps in ms (vehicle records: 100-1000 Hz)."""
OUTLIER_SIGMAS = 20.0
"""Samples further than this many robust standard deviations (1.4826 MAD) from the median are
outliers (a Gaussian record has none beyond 6; the presets' simulated crossings, smooth or
rough, stay within 8)."""


def _plausibility(notes, source, dt, acc, units):
    """Warn (``ImplausibleRecordWarning``, kept in ``notes``) about a record in ``units`` that
    looks wrong: ms time stamps, constant signal, outliers, a gravity offset of the other unit."""
    def warn(msg):
        notes.append(msg)
        warnings.warn(msg, ImplausibleRecordWarning, stacklevel=4)

    if dt >= MS_LIKE_DT:
        warn(f"{source}: sampling interval {dt:g} s looks like milliseconds (vehicle records are "
             "sampled at 100-1000 Hz); give the time column in s")
    med = float(np.median(acc))
    dev = np.abs(acc - med)
    scale = 1.4826 * float(np.median(dev))
    if float(np.max(dev)) <= 1e-12 * max(1.0, abs(med)):
        warn(f"{source}: the acceleration is constant ({med:g} {units}): no vibration to identify")
    elif np.any(dev > OUTLIER_SIGMAS * scale):
        n, worst = int(np.sum(dev > OUTLIER_SIGMAS * scale)), float(acc[np.argmax(dev)])
        warn(f"{source}: {n} outlier sample(s) beyond {OUTLIER_SIGMAS:g} robust standard deviations "
             f"of the median (worst {worst:.4g} {units}); remove them before identifying")
    mean = float(np.mean(acc[dev <= OUTLIER_SIGMAS * scale])) if scale > 0 else med
    if units == "m/s2" and 0.8 <= abs(mean) <= 1.2:
        warn(f"{source}: a constant offset of {mean:.4g} m/s^2 is gravity in g: is the record in g? "
             "(give units = g)")
    if units == "g" and 0.8 * GRAVITY <= abs(mean) <= 1.2 * GRAVITY:
        warn(f"{source}: a constant offset of {mean:.4g} g is gravity in m/s^2: is the record in "
             "m/s^2? (give units = m/s2)")


@dataclasses.dataclass(frozen=True)
class Record:
    """A cleaned, uniformly sampled acceleration record.

    t: (n,) s, uniform from the first good stamp; acc: (n,) m/s^2 with the mean removed;
    dt: s; offset: removed mean, m/s^2; notes: what the cleaning did; source: file name;
    columns: (time column, acceleration column) as read; n_raw: rows read.
    """

    t: np.ndarray
    acc: np.ndarray
    dt: float
    offset: float
    notes: tuple
    source: str = ""
    columns: tuple = ()
    n_raw: int = 0


def _note(notes, msg):
    notes.append(msg)
    warnings.warn(msg, MeasuredDataWarning, stacklevel=3)


def _parse(token: str):
    s = token.strip().strip('"').strip("'")
    if s.lower() in _NAN_TOKENS:
        return math.nan
    return float(s)


def _split(line: str, delim):
    return line.split(delim) if delim is not None else line.split()


def _pick(spec, header, n_cols, default, role, path):
    if spec is None:
        return default
    if isinstance(spec, (int, np.integer)) or (isinstance(spec, str) and spec.strip().lstrip("-").isdigit()):
        i = int(spec)
        if not (0 <= i < n_cols):
            raise ValueError(f"{path}: {role} column index {i} is out of range; allowed: 0..{n_cols - 1}")
        return i
    if header is None:
        raise ValueError(f"{path}: {role} column {spec!r} given by name but the file has no header row")
    names = [h.strip().strip('"').lower() for h in header]
    key = str(spec).strip().lower()
    if key not in names:
        raise ValueError(f"{path}: no {role} column named {spec!r}; columns: {', '.join(h.strip() for h in header)}")
    return names.index(key)


def read_csv(path, *, time_col=None, acc_col=None, units: str = "m/s2", max_gap: float = 0.05,
             gap_factor: float = 1.5, uniform_tol: float = 1e-3) -> Record:
    """Read and clean a CSV of time (s) and vertical body acceleration.

    The delimiter (comma, semicolon, tab or white space) is detected from the first data
    line; a first row that does not parse as numbers is the header; lines starting with '#'
    are comments. Missing values: empty fields, nan, NA, null.

    Args:
        path: the CSV file.
        time_col, acc_col: column name (with a header) or 0-based index; default: a column
            named "t"/"time"/"time_s" or else the first, and a column whose name contains
            "acc" or else the next one.
        units: "m/s2" or "g" (the acceleration column).
        max_gap, gap_factor, uniform_tol: see ``clean``.
    Returns:
        Record.
    Raises:
        ValueError: missing file, unknown column, non-numeric data, bad time stamps, gaps
            longer than ``max_gap``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: {'a folder, not a file' if path.is_dir() else 'no such file'}")
    if units not in UNITS:
        raise ValueError(f"units = {units!r} is not known; allowed: {', '.join(UNITS)}")
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    lines = [(i + 1, ln.rstrip("\r\n")) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: the file is empty")
    delim = None
    probe = lines[min(1, len(lines) - 1)][1]
    for d in (",", ";", "\t"):
        if d in probe:
            delim = d
            break
    first = _split(lines[0][1], delim)
    try:
        [_parse(tok) for tok in first]
        header = None
    except ValueError:
        header = first
        lines = lines[1:]
    if not lines:
        raise ValueError(f"{path}: no data rows")
    n_cols = len(header) if header is not None else len(first)
    if n_cols < 2:
        raise ValueError(f"{path}: found {n_cols} column; need time and acceleration columns "
                         "(comma, semicolon, tab or space separated)")
    names = [h.strip().strip('"').lower() for h in header] if header is not None else []
    t_default = next((i for i, h in enumerate(names) if h in ("t", "time", "time_s", "time (s)", "t_s")), 0)
    a_default = next((i for i, h in enumerate(names) if "acc" in h and i != t_default),
                     1 if t_default == 0 else 0)
    ti = _pick(time_col, header, n_cols, t_default, "time", path)
    ai = _pick(acc_col, header, n_cols, a_default, "acceleration", path)
    if ti == ai:
        raise ValueError(f"{path}: time and acceleration columns are the same (index {ti})")
    t = np.empty(len(lines))
    a = np.empty(len(lines))
    for k, (lineno, ln) in enumerate(lines):
        toks = _split(ln, delim)
        if len(toks) <= max(ti, ai):
            raise ValueError(f"{path}:{lineno}: {len(toks)} field(s), need column {max(ti, ai)}")
        try:
            t[k] = _parse(toks[ti])
            a[k] = _parse(toks[ai])
        except ValueError:
            raise ValueError(f"{path}:{lineno}: not a number in {ln.strip()!r}") from None
    cols = tuple((header[i].strip() if header is not None else i) for i in (ti, ai))
    rec = clean(t, a, units=units, max_gap=max_gap, gap_factor=gap_factor, uniform_tol=uniform_tol,
                source=str(path))
    return dataclasses.replace(rec, columns=cols, n_raw=len(lines))


def resample(t, x, dt=None):
    """Linear interpolation of x(t) onto the uniform grid t0 + k dt (dt: the median step).

    Args:
        t: (n,) increasing time stamps, s; x: (n,) values; dt: grid step, s.
    Returns:
        (t_uniform, x_uniform).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if dt is None:
        dt = float(np.median(np.diff(t)))
    n = int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    tu = t[0] + dt * np.arange(n)
    return tu, np.interp(tu, t, x)


def _check_options(units, max_gap, gap_factor, uniform_tol):
    """ValueError unless ``units`` is one of UNITS and the three tolerances are finite and > 0."""
    if units not in UNITS:
        raise ValueError(f"units = {units!r} is not known; allowed: {', '.join(UNITS)}")
    for name, v in (("max_gap", max_gap), ("gap_factor", gap_factor), ("uniform_tol", uniform_tol)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r} is out of range; allowed: 0 < {name} (finite)")


def clean(t, acc, *, units: str = "m/s2", max_gap: float = 0.05, gap_factor: float = 1.5,
          uniform_tol: float = 1e-3, source: str = "record") -> Record:
    """Clean a raw record (see the module docstring for the steps).

    Args:
        t: (n,) time stamps, s (NaN: row dropped).
        acc: (n,) vertical acceleration in ``units`` (NaN: missing sample).
        units: "m/s2" or "g".
        max_gap: longest gap bridged by linear interpolation, s (NaN runs and missing
            stamps alike); longer gaps are an error.
        gap_factor: a time step > gap_factor x the median step is a gap.
        uniform_tol: relative spread of the steps beyond which the record is resampled.
        source: name used in messages.
    Returns:
        Record (uniform, mean removed, m/s^2).
    """
    _check_options(units, max_gap, gap_factor, uniform_tol)
    t = np.asarray(t, dtype=float).ravel()
    a = np.asarray(acc, dtype=float).ravel()
    if t.shape != a.shape:
        raise ValueError(f"{source}: time ({t.size}) and acceleration ({a.size}) differ in length")
    notes: list[str] = []
    bad_t = ~np.isfinite(t)
    if bad_t.any():
        _note(notes, f"{source}: dropped {int(bad_t.sum())} row(s) without a time stamp")
        t, a = t[~bad_t], a[~bad_t]
    a = np.where(np.isfinite(a), a, np.nan)
    if t.size < 16:
        raise ValueError(f"{source}: {t.size} usable rows; need >= 16")
    sampling(t, source=source)  # ValueError unless the stamps increase strictly
    good = np.isfinite(a)
    if not good.any():
        raise ValueError(f"{source}: no acceleration values")
    first, last = int(np.argmax(good)), len(a) - 1 - int(np.argmax(good[::-1]))
    if first > 0 or last < len(a) - 1:
        _note(notes, f"{source}: trimmed {first} leading and {len(a) - 1 - last} trailing NaN sample(s)")
        t, a, good = t[first:last + 1], a[first:last + 1], good[first:last + 1]
    # the median step and the spread of the steps that are not gaps (sampling.sampling)
    base = sampling(t, gap_factor=gap_factor, source=source)
    dt0, spread = base.dt, base.spread
    # gaps: spans between consecutive good samples longer than gap_factor x the median step
    tg = t[good]
    span = np.diff(tg)
    gap = span > gap_factor * dt0
    if gap.any():
        longest = int(np.argmax(np.where(gap, span, -np.inf)))
        if span[longest] > max_gap:
            raise ValueError(f"{source}: a gap of {span[longest]:.4g} s without data from t = {tg[longest]:g} s "
                             f"(max_gap = {max_gap:g} s); cut the record there or raise max_gap")
        n_nan = int((~good).sum())
        _note(notes, f"{source}: bridged {int(gap.sum())} gap(s) up to {span[gap].max():.3g} s "
                     f"({n_nan} NaN sample(s)) by linear interpolation")
    t_good, a_good = tg, a[good]
    if spread > uniform_tol or gap.any():
        tu, au = resample(t_good, a_good, dt0)
        if spread > uniform_tol:
            _note(notes, f"{source}: non-uniform time stamps (steps {base.min_step:.4g} to "
                         f"{base.max_step:.4g} s); resampled to uniform dt = {dt0:.6g} s "
                         "by linear interpolation")
    else:
        tu, au = t_good, a_good
        tu = t[0] + dt0 * np.arange(t.size)
    with np.errstate(over="ignore", invalid="ignore"):
        raw, au = au, au * GRAVITY if units == "g" else au
        offset = float(np.mean(au))
    if not (np.all(np.isfinite(au)) and math.isfinite(offset)):
        raise ValueError(f"{source}: acceleration values too large to process (up to "
                         f"{float(np.max(np.abs(raw))):.3g} {units}); is this an acceleration record?")
    with np.errstate(over="ignore", invalid="ignore"):
        _plausibility(notes, source, dt0, raw, units)
    au = au - offset
    if abs(offset) > 0.5 * GRAVITY:
        what = "gravity" if abs(offset) < 1.5 * GRAVITY else "not gravity: check the units and outliers"
        _note(notes, f"{source}: removed a constant offset of {offset:.4g} m/s^2 "
                     f"({offset / GRAVITY:.4g} g, {what})")
    return Record(t=tu, acc=au, dt=dt0, offset=offset, notes=tuple(notes), source=source)
