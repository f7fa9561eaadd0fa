"""Disturbances of a drive-by measurement (docs/theory.md §6).

Two kinds, as in the seed paper (Wu et al., Appl. Sci. 2023, 13, 12534):

* interference force: a Gaussian white body force on the vehicle of power P dBW, i.e.
  standard deviation sigma = sqrt(10^(P/10)) N (the convention of MATLAB's ``wgn`` with a
  1 ohm load): 20, 30, 40, 50 dBW give 10, 31.6, 100, 316.2 N. Pass it to
  ``vcb.simulate(..., interference_force=...)`` with one value per sample.
* interference signal: additive white Gaussian noise on a recorded signal at a given SNR dB,
  with one of two references (``NOISE_REFERENCES``):
  ``"measured"``: noise power = mean(signal^2) / 10^(SNR/10), the signal's own power
  (MATLAB ``awgn(x, snr, 'measured')``; the API's default);
  ``"0dBW"``: noise power = 1 / 10^(SNR/10), i.e. sigma = 10^(-SNR/20) in the signal's unit
  (MATLAB ``awgn(x, snr)`` without 'measured'; the seed paper's Fig. 27 fits this one).

Both are pure functions of a JAX PRNG key (vmap over keys for independent draws), float64.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["interference_force", "interference_sigma", "add_signal_noise", "noise_power",
           "NOISE_REFERENCES", "check_noise_reference"]

NOISE_REFERENCES = ("measured", "0dBW")
"""What an SNR is relative to: the record's measured power, or 1 (unit of the record)^2."""


def _check_x64():
    if not jax.config.jax_enable_x64:
        raise RuntimeError("vcb_jax.roads.noise needs float64: enable jax_enable_x64 (importing "
                           "vcb_jax does this)")


def _check_finite_scalar(name, value, unit):
    if isinstance(value, jax.core.Tracer):
        return
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu" or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: a finite number ({unit})")


def interference_sigma(power_dbw):
    """Standard deviation of white noise of power ``power_dbw``: sqrt(10^(P/10)), N.

    Args:
        power_dbw: noise power P, dBW (finite; may be traced).
    Returns:
        sigma, N (float64).
    """
    _check_finite_scalar("power_dbw", power_dbw, "dBW")
    return jnp.sqrt(10.0 ** (jnp.asarray(power_dbw, jnp.float64) / 10.0))


@functools.partial(jax.jit, static_argnames=("n_steps",))
def _force(key, power_dbw, *, n_steps):
    sigma = jnp.sqrt(10.0 ** (power_dbw / 10.0))
    return sigma * jax.random.normal(key, (n_steps,), dtype=jnp.float64)


def interference_force(key, power_dbw, n_steps):
    """Gaussian white interference force on the vehicle body (docs/theory.md §6).

    Independent N(0, sigma^2) samples with sigma = sqrt(10^(P/10)) N, one per time sample
    (the seed paper uses 20-50 dBW, i.e. 10-316 N).

    Args:
        key: JAX PRNG key (raw uint32 or typed; may be traced, e.g. under vmap).
        power_dbw: noise power P, dBW (finite; may be traced, e.g. to vmap over powers).
        n_steps: number of samples (static integer >= 1), e.g.
            ``vcb_jax.crossing.simulate.n_steps_for(t_end, dt)`` for ``simulate``.
    Returns:
        (n_steps,) float64 force, N (up-positive, on the body).
    Raises:
        ValueError: n_steps not an integer >= 1, or a concrete power that is not finite.
    """
    _check_x64()
    if (isinstance(n_steps, (bool, np.bool_)) or not isinstance(n_steps, (int, np.integer))
            or n_steps < 1):
        raise ValueError(f"n_steps = {n_steps!r} is out of range; allowed: integer >= 1")
    _check_finite_scalar("power_dbw", power_dbw, "dBW")
    if np.ndim(power_dbw) != 0:
        raise ValueError(f"power_dbw must be a scalar (dBW), got shape {np.shape(power_dbw)}")
    return _force(key, jnp.asarray(power_dbw, jnp.float64), n_steps=int(n_steps))


def check_noise_reference(reference) -> str:
    """``reference`` if it is one of ``NOISE_REFERENCES``; ValueError naming it otherwise."""
    if not isinstance(reference, str) or reference not in NOISE_REFERENCES:
        raise ValueError(f"reference = {reference!r} is not known; allowed: "
                         + ", ".join(repr(r) for r in NOISE_REFERENCES))
    return reference


def noise_power(signal, snr_db, reference="measured"):
    """Power of the noise that gives ``snr_db`` (docs/theory.md §6).

    Args:
        signal: (..., n) signal, any unit u.
        snr_db: signal-to-noise ratio, dB, scalar or broadcastable to signal.shape[:-1].
        reference: ``"measured"``: mean(signal^2, last axis) / 10^(SNR/10);
            ``"0dBW"``: 1 u^2 / 10^(SNR/10), whatever the signal.
    Returns:
        (...,) noise power (variance), u^2.
    """
    check_noise_reference(reference)
    s = jnp.asarray(signal, jnp.float64)
    ref = jnp.mean(s**2, axis=-1) if reference == "measured" else jnp.ones(s.shape[:-1], jnp.float64)
    return ref / 10.0 ** (jnp.asarray(snr_db, jnp.float64) / 10.0)


@functools.partial(jax.jit, static_argnames=("reference",))
def _add_noise(key, signal, snr_db, reference):
    p_noise = noise_power(signal, snr_db, reference)
    return signal + jnp.sqrt(p_noise)[..., None] * jax.random.normal(key, signal.shape,
                                                                     dtype=jnp.float64)


def add_signal_noise(key, signal, snr_db, reference="measured"):
    """Add white Gaussian noise to a recorded signal at a given SNR (docs/theory.md §6).

    ``reference="measured"`` (default): the noise power of each trace (the last axis) is
    mean(signal^2) / 10^(SNR/10), the signal power being measured on that trace, as in
    ``awgn(x, snr, 'measured')``; an all-zero trace stays zero. ``reference="0dBW"``: the
    noise power is 1 / 10^(SNR/10) in the signal's unit squared (sigma = 10^(-SNR/20)), as in
    ``awgn(x, snr)``, the seed paper's convention.

    Args:
        key: JAX PRNG key (raw uint32 or typed; may be traced, e.g. under vmap).
        signal: (..., n) recorded signal (e.g. body acceleration, m/s^2), n >= 1, finite.
        snr_db: signal-to-noise ratio, dB (finite), scalar or broadcastable to
            signal.shape[:-1] (one SNR per trace).
        reference: ``"measured"`` or ``"0dBW"`` (``NOISE_REFERENCES``).
    Returns:
        float64 array of the shape of ``signal``: signal + noise, in the signal's unit.
    Raises:
        ValueError: a 0-d or empty signal, non-finite concrete signal or SNR, an SNR
            shape that does not broadcast against signal.shape[:-1], or an unknown reference.
    """
    _check_x64()
    check_noise_reference(reference)
    shape = np.shape(signal)
    if len(shape) < 1 or shape[-1] < 1:
        raise ValueError(f"signal has shape {shape}; allowed: (..., n) with n >= 1 samples on "
                         "the last axis")
    if not isinstance(signal, jax.core.Tracer):
        arr = np.asarray(signal)
        if arr.dtype.kind not in "fiu" or not np.all(np.isfinite(arr)):
            raise ValueError("signal must be real and finite (found NaN, inf or a non-real "
                             "dtype)")
    _check_finite_scalar("snr_db", snr_db, "dB")
    try:
        ok = np.broadcast_shapes(np.shape(snr_db), shape[:-1]) == tuple(shape[:-1])
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"snr_db has shape {np.shape(snr_db)}; allowed: a scalar or a shape "
                         f"broadcastable to signal.shape[:-1] = {shape[:-1]}")
    return _add_noise(key, jnp.asarray(signal, jnp.float64), jnp.asarray(snr_db, jnp.float64), reference)
