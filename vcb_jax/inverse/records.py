"""The measured record a fit reads: checks and normalisation."""

from __future__ import annotations

import numpy as np

from vcb_jax.crossing.simulate import Response
from vcb_jax.identification.sampling import uniform_dt

__all__ = ["as_record"]


def as_record(measured, dt=None):
    """The record as (t, acc, dt): time from 0 and acceleration as NumPy arrays.

    Args:
        measured: a ``vcb.Response`` (its t and vehicle_acc) or a (t, vehicle_acc) pair of
            arrays (s, m/s^2), 1-D, of equal length, >= 64 samples, finite, t increasing
            uniformly.
        dt: the expected sampling interval, s (None: not checked).
    Returns:
        (t (n,) s with t[0] = 0, acc (n,) m/s^2, dt s): dt as ``identification.sampling``
        defines it (the median step rounded to 12 significant digits).
    Raises:
        ValueError: a malformed record (names the cleaning or resampling step that fixes it),
            or ``dt`` disagreeing with the record's interval.
    """
    if isinstance(measured, Response):
        t = np.asarray(measured.t, dtype=float)
        acc = np.asarray(measured.vehicle_acc, dtype=float)
    else:
        try:
            t, acc = measured
        except (TypeError, ValueError):
            raise ValueError("measured must be a vcb.Response or a (t, vehicle_acc) pair of arrays") from None
        t = np.asarray(t, dtype=float)
        acc = np.asarray(acc, dtype=float)
    if t.ndim != 1 or acc.shape != t.shape:
        raise ValueError(f"measured t and vehicle_acc must be 1-D of equal length, got shapes "
                         f"{t.shape} and {acc.shape}")
    if t.size < 64:
        raise ValueError(f"measured record has {t.size} samples; allowed: >= 64")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(acc))):
        raise ValueError("measured t and vehicle_acc must be finite (clean the record first: "
                         "vcb_jax.identification.measured.clean)")
    step = uniform_dt(t, source="measured t")
    if dt is not None and abs(float(dt) - step) > 1e-9 * step:
        raise ValueError(f"dt = {dt!r} disagrees with the record's sampling interval {step:g} s")
    return t - t[0], acc, step
