"""The time base of a record: one rule for its sampling interval and its uniformity.

A record's interval is the median of its time steps rounded to 12 significant digits (time
stamps read back from text carry round-off in their last digits, and the interval is a
compile-time constant of the jitted identification and misfit: one compilation per value).
Its spread is (largest step - smallest step) / interval, over the steps that are not gaps.
``identify`` (raw arrays with ``t``) and the fit's records refuse a spread above
``UNIFORM_RTOL``; ``measured.clean`` resamples a record whose spread exceeds its ``uniform_tol``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["UNIFORM_RTOL", "Sampling", "sampling", "uniform_dt"]

UNIFORM_RTOL = 1e-6
"""Largest spread of a record taken as uniformly sampled as it is (rounding of printed stamps)."""


class Sampling(NamedTuple):
    """The time base of a record."""

    dt: float
    """The median time step rounded to 12 significant digits, s."""
    spread: float
    """(max step - min step) / dt over the steps that are not gaps (0 with no such step)."""
    min_step: float
    """The smallest time step, s."""
    max_step: float
    """The largest time step (gaps included), s."""


def sampling(t, *, gap_factor: float | None = None, source: str = "t") -> Sampling:
    """The sampling of time stamps ``t`` (s, 1-D, >= 2 finite values, strictly increasing).

    Args:
        t: the time stamps, s.
        gap_factor: a step longer than gap_factor x dt is a gap, left out of the spread
            (None: every step counts).
        source: the record's name in messages.
    Raises:
        ValueError: ``t`` not 1-D, shorter than 2, not finite or not strictly increasing (the
            message names the first step that is not).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"{source}: time stamps must be 1-D with >= 2 values, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{source}: time stamps must be finite")
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0))
        raise ValueError(f"{source}: time stamps must increase; t = {t[k + 1]:g} s follows {t[k]:g} s "
                         f"(sample {k + 1})")
    dt = float(f"{float(np.median(d)):.12g}")
    steps = d if gap_factor is None else d[d <= gap_factor * dt]
    spread = float(np.ptp(steps) / dt) if steps.size else 0.0
    return Sampling(dt=dt, spread=spread, min_step=float(d.min()), max_step=float(d.max()))


def uniform_dt(t, *, rtol: float = UNIFORM_RTOL, source: str = "t") -> float:
    """The sampling interval of uniformly sampled time stamps ``t``, s (``sampling``).

    Raises:
        ValueError: as ``sampling``, or a spread above ``rtol`` (the message names the
            resampling step that fixes it).
    """
    s = sampling(t, source=source)
    if s.spread > rtol:
        raise ValueError(f"{source} must increase uniformly (steps {s.min_step:.6g} to {s.max_step:.6g} s, "
                         f"spread {s.spread:.3g} of the step; allowed: <= {rtol:g}); resample first: "
                         "vcb_jax.identification.measured.resample")
    return s.dt
