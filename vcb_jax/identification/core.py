"""The jitted identification core: one record -> bridge frequencies, fixed shapes, vmappable.

``identify_core`` is a pure function of (signal, speed, vehicle numbers) with the sampling
interval, spans, mode count and a hashable ``Settings`` static. The record kind (``source``)
and the pairing mode are passed to the compiled function as traced codes, so one compilation
serves every kind and mode for a given record length and settings. Steps: contact-point
recovery (source "contact"), amplitude spectrum, peaks in the band outside the body
frequency, bifurcation pairs or single lines, and the choice of n_modes of the candidates.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp

from vcb_jax.identification.contact import contact_filter
from vcb_jax.identification.pairing import Pairs, line_scores, pair_peaks, select_lines, unpaired_mask
from vcb_jax.identification.peaks import Peaks, find_peaks
from vcb_jax.identification.settings import PAIRINGS, Settings
from vcb_jax.identification.spans import band_limits, pair_spacing
from vcb_jax.identification.spectrum import Spectrum, bin_count, fft_length, spectrum_of, window_lobe

__all__ = ["Identification", "identify_core", "cache_size"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Identification:
    """Result of ``identify_core``.

    frequencies: (n_modes,) Hz ascending, NaN where a mode was not found;
    spectrum: the amplitude spectrum searched (0..f_max); peaks: the picked peaks;
    pairs: the selected pairs (NaN entries when the single-line path was used);
    lines: (2 n_candidates,) Hz, every candidate kept (pair means, best first, then
    unpaired lines; or single lines), NaN-padded;
    unpaired: (n_candidates,) Hz, strong lines outside every pair kept as modes (paired
    path), NaN-padded;
    paired: bool, whether pairing was used; band: (f_lo, f_hi) Hz searched;
    spacing: (s_lo, s_hi) Hz, the pair spacing allowed; vehicle_frequency: Hz masked (NaN:
    none).
    """

    frequencies: jax.Array
    spectrum: Spectrum
    peaks: Peaks
    pairs: Pairs
    lines: jax.Array
    unpaired: jax.Array
    paired: jax.Array
    band: jax.Array
    spacing: jax.Array
    vehicle_frequency: jax.Array


def _choose(lines, ok, n_modes, select):
    """n_modes of the candidates (best first within each group), ascending, NaN padded: the
    lowest valid ones (select "lowest") or the first n_modes valid ones (select
    "strongest": the best pairs, then the best single lines)."""
    m = lines.shape[0]
    if select == "strongest":
        order = jnp.argsort(jnp.where(ok, 0, 1), stable=True)
        lines, ok = lines[order], ok[order]
        ok = ok & (jnp.arange(m) < n_modes)
    vals = jnp.sort(jnp.where(ok, lines, jnp.inf))
    if m >= n_modes:
        out = vals[:n_modes]
    else:
        out = jnp.concatenate([vals, jnp.full((n_modes - m,), jnp.inf)])
    return jnp.where(jnp.isfinite(out), out, jnp.nan)


_SOURCES = ("vehicle", "contact", "bridge", "recovered")
"""Record kinds of ``identify_core``; the index into this tuple is the traced source code.
"recovered": a contact-point or residual record already recovered from the vehicle's
channels (``identification.residual``): no conversion, nothing masked, paired as from the
vehicle."""


_DEFAULT_SETTINGS = Settings()
"""The default ``settings`` of ``identify_core`` (one frozen instance)."""


def identify_core(signal, speed, vehicle_mass=math.nan, vehicle_stiffness=math.nan,
                  vehicle_damping=0.0, *, dt: float, spans: tuple, n_modes: int = 4,
                  settings: Settings = _DEFAULT_SETTINGS, source: str = "vehicle") -> Identification:
    """Identify bridge frequencies from one record: the pure, jitted, vmappable core.

    Fixed shapes throughout; vmap over ``signal`` (and any of the traced numbers) to
    identify a batch of crossings, e.g.
    ``jax.vmap(lambda s, v: identify_core(s, v, m, k, c, dt=dt, spans=spans))(signals, speeds)``.
    Memory per record: a few arrays of n_fft (= pad * n rounded up to a power of two)
    complex numbers for the FFT, then K x (bins up to f_max).

    Args:
        signal: (n,) record, sampled every dt (m/s^2 for accelerations).
        speed: vehicle speed, m/s (traced).
        vehicle_mass, vehicle_stiffness, vehicle_damping: kg, N/m, N s/m (traced); the body
            frequency sqrt(k/m)/2 pi is masked (NaN mass or stiffness: nothing masked; they
            are required for source "contact").
        dt: sampling interval, s (static: it fixes the frequency grid).
        spans: span lengths crossed, m (static tuple).
        n_modes: number of frequencies returned (static).
        settings: Settings (static).
        source: "vehicle" (body acceleration), "contact" (the body acceleration, converted to
            the contact point by ``contact_acceleration`` first), "bridge" (a bridge
            record: single lines, no pairing under pairing="auto") or "recovered" (a
            contact-point or residual record of any vehicle, already recovered).
    Returns:
        Identification (frequencies: (n_modes,) Hz ascending, NaN where not found).
    """
    if source not in _SOURCES:
        raise ValueError(f"source = {source!r} is not known; allowed: {', '.join(map(repr, _SOURCES))}")
    f64 = functools.partial(jnp.asarray, dtype=jnp.float64)  # one signature for floats and arrays
    # the source and the pairing mode are traced codes, so that one compiled function serves
    # every record kind and pairing mode of a given length and settings
    codes = jnp.asarray([_SOURCES.index(source), PAIRINGS.index(settings.pairing)], jnp.int32)
    return _identify_core(f64(signal), f64(speed), f64(vehicle_mass), f64(vehicle_stiffness),
                          f64(vehicle_damping), codes, dt=float(dt),
                          spans=tuple(float(x) for x in spans), n_modes=int(n_modes),
                          settings=settings.replace(pairing="auto"))


@functools.partial(jax.jit, static_argnames=("dt", "spans", "n_modes", "settings"))
def _identify_core(signal, speed, vehicle_mass, vehicle_stiffness, vehicle_damping, codes, *, dt,
                   spans, n_modes, settings):
    st = settings
    source, pairing = codes[0], codes[1]
    is_vehicle, is_contact, is_bridge = source == 0, source == 1, source == 2
    x = signal
    n = x.shape[-1]
    lp = st.lowpass_hz if st.lowpass_hz is not None else 2.0 * st.f_max
    # a real conditional unless vmapped over records of different kinds
    x = jax.lax.cond(is_contact, lambda y: contact_filter(y, dt, vehicle_mass, vehicle_stiffness,
                                                          vehicle_damping, lowpass_hz=lp),
                     lambda y: y, x)
    nf = fft_length(n, st.pad, st.n_fft)
    spec = spectrum_of(x, dt, detrend=st.detrend, window=st.window, n_fft=nf,
                       n_bins=bin_count(nf, dt, st.f_max))
    band = band_limits(spans, speed, st)
    f_v = jnp.sqrt(vehicle_stiffness / vehicle_mass) / (2.0 * jnp.pi)
    # the body resonance is in the body record only: the contact response and the bridge
    # have none (a bridge mode near f_v stays visible there); a NaN centre masks nothing
    f_mask = jnp.where(is_vehicle, f_v, jnp.nan)
    peaks = find_peaks(spec, n_peaks=st.n_peaks, f_lo=band[0], f_hi=band[1],
                       exclude=(f_mask, st.vehicle_notch * f_v),
                       rel_height=st.rel_height, rel_prominence=st.rel_prominence)
    n_sel = st.n_candidates if st.n_candidates is not None else 2 * n_modes
    T = n * dt
    lobe = window_lobe(st.window) / T
    spacing = pair_spacing(spans, speed, max_order=st.max_order, spacing_tol=st.spacing_tol,
                           main_span_ratio=st.main_span_ratio)
    pairs = pair_peaks(peaks, spec, spacing, lobe=lobe, n_select=n_sel, rel_score=st.rel_score,
                       symmetry_power=st.symmetry_power, n_symmetry=st.n_symmetry)
    auto = ~is_bridge & (T * spacing[0] >= st.resolve)
    paired = jnp.where(pairing == 1, True, jnp.where(pairing == 2, False, auto))
    # single lines: all valid peaks (the peak thresholds already apply); beside pairs: the
    # strong lines outside every pair (a mode whose side lines are not split)
    lscore = line_scores(peaks, spec, lobe=lobe, symmetry_power=st.symmetry_power,
                         n_symmetry=st.n_symmetry)
    lmask = jnp.where(paired, unpaired_mask(peaks, pairs, lscore, lobe=lobe,
                                            rel_single=st.rel_single), peaks.valid)
    single, _, single_ok = select_lines(peaks, lscore, lmask, lobe=lobe, n_select=n_sel)
    lines = jnp.where(paired, jnp.concatenate([pairs.centre, single]),
                      jnp.concatenate([single, jnp.full((n_sel,), jnp.nan)]))
    ok = jnp.where(paired, jnp.concatenate([pairs.valid, single_ok]),
                   jnp.concatenate([single_ok, jnp.zeros(n_sel, bool)]))
    lone = jnp.where(paired & single_ok, single, jnp.nan)
    if st.select == "auto":
        freqs = jnp.where(paired, _choose(lines, ok, n_modes, "lowest"),
                          _choose(lines, ok, n_modes, "strongest"))
    else:
        freqs = _choose(lines, ok, n_modes, st.select)
    return Identification(frequencies=freqs, spectrum=spec, peaks=peaks, pairs=pairs,
                          lines=jnp.where(ok, lines, jnp.nan), unpaired=lone, paired=paired,
                          band=band, spacing=spacing, vehicle_frequency=f_mask)


def cache_size() -> int:
    """Number of compiled variants of the jitted core held in its cache (a diagnostics and
    testing hook: new values of the traced arguments must not add one)."""
    return _identify_core._cache_size()
