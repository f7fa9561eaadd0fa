"""ISO 8608 road roughness by harmonic superposition (docs/theory.md §5).

The displacement PSD is one-sided, in spatial frequency n (cycles/m, not rad/m),

    G_d(n) = G_d(n0) (n / n0)^-2,   n0 = 0.1 cycle/m          (ISO 8608:2016, waviness w = 2)

and a realisation is the sum of N harmonics over the band [n_min, n_max],

    r(x) = sum_i sqrt(2 G_d(n_i) dn) cos(2 pi n_i x + theta_i),   theta_i ~ U[0, 2 pi),

with uniform bins of width dn = (n_max - n_min) / N and each n_i drawn uniformly inside its
bin. The jitter does two things: the profile is not periodic with period 1/dn (a uniform
comb of frequencies would be), and the expected variance is exactly the band integral
E[sum_i G_d(n_i) dn] = integral of G_d over the band = G_d(n0) n0^2 (1/n_min - 1/n_max)
(see ``variance``), with no quadrature bias from the steep low-frequency end.

Coefficient sets (G_d(n0) in 1e-6 m^3) are those of ISO 8608 (class geometric means, grades
A-H) and the two other sets the seed paper compares (Wu et al., Appl. Sci. 2023, 13, 12534:
"Model 1" Yang et al., "Model 2" Pan, "Model 3" ISO/Chen), see ``COEFFICIENTS``.

Evaluation. The harmonic sum on the uniform grid x = start + (b B + k) dx is computed as a
matrix product: exp(i 2 pi n_i x) = exp(i 2 pi n_i x_b) exp(i 2 pi n_i k dx), so with
P[b, i] = a_i exp(i (2 pi n_i x_b + theta_i)) and E[i, k] = exp(i 2 pi n_i k dx) the profile
is Re(P E) and its slope Re(P diag(i 2 pi n) E) = -Im(P diag(2 pi n) E): two real GEMMs of
shape (n_blocks, 2 N) x (2 N, B) with B ~ sqrt(n_points). This is exact (no FFT resampling),
needs only N (B + n_blocks) trigonometric evaluations instead of N n_points, and its memory
is O(N sqrt(n_points)) instead of the N n_points of a dense outer product (3000 harmonics x
7000 points: ~15 MB of factors instead of 21e6 entries = 168 MB per trigonometric matrix).

FFT synthesis (``method="fft"``). The same sum over a uniform comb instead of jittered bins:
n_m = m / (N_fft dx), m = 1 .. N_fft/2 - 1, with N_fft the smallest power of two >= the
number of grid points (>= 4), keeping the bins [n_m - dn/2, n_m + dn/2] (dn = 1/(N_fft dx))
that overlap the band, and

    a_m = sqrt(2 integral of G_d over (bin m intersected with the band))
        = sqrt(2 G_d(n0) n0^2 (1/lo_m - 1/hi_m)),

so that sum_m a_m^2 / 2 is the band integral exactly (the expected variance of ``variance``,
as for the jittered method; where the band reaches into the DC bin (n_min < dn/2) or the
Nyquist bin (n_max > 1/(2 dx) - dn/2), which a real FFT cannot carry with a phase and a
slope, that part of the integral is added to the neighbouring bin). The phases theta_m ~
U[0, 2 pi) come from the key; r and the exact slope dr/dx (the derivative of the same
trigonometric sum: coefficients times i 2 pi n_m) are two inverse real FFTs of N_fft points,
truncated to the grid: O(N_fft log N_fft) per profile instead of the 8 N n_points of the
GEMMs. Differences from the jittered harmonic method:
- the comb spacing is 1 / (N_fft dx), fixed by the record (between 1/(2 L) and 1/L for a
  record of length L), not (n_max - n_min) / N: for 325 m at 0.05 m, dn = 1/409.6 m =
  0.0024 cycle/m against 0.0017 for 3000 harmonics over 0.01-5 cycle/m, so the steep
  low-frequency end, which carries most of the variance (sum over 0.01-0.05 cycle/m: 80 %), is
  resolved by fewer, coarser harmonics (17 against 24 there; on a short record the first
  kept bin can hold a large share: 26 m at 0.05 m, N_fft = 1024, puts 0.01-0.029 cycle/m,
  66 % of the variance, in one harmonic of 0.0195 cycle/m); the number of harmonics
  (about n_max N_fft dx, 2045 here) follows from the record, ``n_harmonics`` and ``jitter``
  are not used;
- the profile repeats with period N_fft dx >= the record length (n_points dx), so it is not
  periodic within the record, but the frequencies sit on the record's own Fourier comb and
  are not jittered;
- the comb (and hence the road drawn from a key) depends on N_fft, i.e. on length and dx:
  records whose point counts round up to the same power of two draw the same road from the
  same key (the function of x, sampled from ``start``); others draw another road;
- it costs two FFTs of N_fft points instead of N x n_points trigonometric evaluations, far
  less for Monte-Carlo records (docs/performance.md).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from vcb_jax import sizing
from vcb_jax.model import Profile, concrete_float

__all__ = ["iso8608", "harmonics", "variance", "psd", "reference_psd", "COEFFICIENTS", "N0",
           "METHODS", "check_band", "check_dx", "check_method", "fft_comb", "profile_grid", "road_length"]

N0 = 0.1
"""Reference spatial frequency of ISO 8608, cycle/m."""

METHODS = ("harmonic", "fft")
"""Synthesis methods of ``iso8608``: jittered harmonics by blocked GEMMs, or an FFT comb."""

COEFFICIENTS = {
    # ISO 8608 class geometric means (each class spans a factor 2 either side), 1e-6 m^3.
    "iso": {"A": 16.0, "B": 64.0, "C": 256.0, "D": 1024.0, "E": 4096.0, "F": 16384.0,
            "G": 65536.0, "H": 262144.0},
    # Yang et al. as printed in Wu et al. (2023) ("Model 1"; A = 0.001 looks like a misprint
    # but is kept as printed), 1e-6 m^3.
    "yang": {"A": 0.001, "B": 8.0, "C": 16.0},
    # Pan as printed in Wu et al. (2023) ("Model 2"), 1e-6 m^3.
    "pan": {"A": 0.62, "B": 2.5, "C": 10.0},
}
"""G_d(n0) in 1e-6 m^3 per coefficient set and grade (multiply by 1e-6 for m^3)."""


def _is_tracer(v):
    return isinstance(v, jax.core.Tracer)


def reference_psd(grade, coefficients="iso"):
    """G_d(n0), the PSD at n0 = 0.1 cycle/m, in m^3.

    Args:
        grade: a grade letter of ``coefficients`` ("A".."H" for "iso", "A".."C" for "yang" and
            "pan"; case-insensitive), or G_d(n0) itself in m^3 as a number (> 0; may be a
            traced scalar, e.g. to differentiate with respect to it). With a number
            ``coefficients`` is not used.
        coefficients: "iso" (ISO 8608 class geometric means), "yang" or "pan" (the other two
            sets of Wu et al. 2023).
    Returns:
        G_d(n0), m^3 (a Python float for a letter or a concrete number).
    Raises:
        ValueError: unknown coefficient set or grade, or a number that is not finite and > 0.
    """
    if isinstance(grade, str):
        if not isinstance(coefficients, str) or coefficients.lower() not in COEFFICIENTS:
            raise ValueError(f"coefficients = {coefficients!r} is not known; allowed: "
                             + ", ".join(repr(c) for c in COEFFICIENTS))
        table = COEFFICIENTS[coefficients.lower()]
        g = grade.upper()
        if g not in table:
            raise ValueError(f"grade = {grade!r} is not defined for coefficients = "
                             f"{coefficients!r}; allowed: {', '.join(table)} or G_d(n0) in m^3 "
                             "as a number > 0")
        return table[g] * 1e-6
    if isinstance(grade, (bool, np.bool_)):
        raise ValueError(f"grade = {grade!r} is not a grade; allowed: a grade letter or "
                         "G_d(n0) in m^3 as a number > 0")
    if _is_tracer(grade):
        return grade
    v = concrete_float(grade)
    if v is None or not (math.isfinite(v) and v > 0):
        raise ValueError(f"grade = {grade!r} is out of range; allowed: a grade letter or "
                         "G_d(n0) in m^3 as a finite number, 0 < G_d(n0)")
    return v


def check_band(band):
    """The band (n_min, n_max), cycle/m, as two floats, validated (concrete, finite,
    0 < n_min < n_max); else ValueError naming ``band``."""
    try:
        lo, hi = band
        lo, hi = concrete_float(lo), concrete_float(hi)
    except (TypeError, ValueError):
        lo = hi = None
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"band = {band!r} is out of range; allowed: (n_min, n_max) in cycle/m, "
                         "concrete and finite, 0 < n_min < n_max")
    return lo, hi


def variance(grade, coefficients="iso", band=(0.01, 5.0)):
    """Variance of the profile over a band, G_d(n0) n0^2 (1/n_min - 1/n_max), m^2.

    This is the integral of G_d(n) = G_d(n0) (n/n0)^-2 over the band (docs/theory.md §5), and
    the exact expected variance of ``iso8608`` (jittered bins).

    Args:
        grade, coefficients: see ``reference_psd``.
        band: (n_min, n_max), cycle/m, 0 < n_min < n_max.
    Returns:
        Variance, m^2.
    """
    g0 = reference_psd(grade, coefficients)
    lo, hi = check_band(band)
    return g0 * N0**2 * (1.0 / lo - 1.0 / hi)


def psd(grade, coefficients, n):
    """ISO 8608 one-sided displacement PSD G_d(n) = G_d(n0) (n/n0)^-2, m^3.

    Args:
        grade, coefficients: see ``reference_psd``.
        n: spatial frequency, cycle/m (> 0), any shape.
    Returns:
        G_d(n), m^3 (= m^2 per cycle/m), float64 array of the shape of n.
    """
    g0 = reference_psd(grade, coefficients)
    if not _is_tracer(n):
        na = np.asarray(n, dtype=float)
        if not np.all(np.isfinite(na) & (na > 0)):
            raise ValueError(f"n = {n!r} is out of range; allowed: spatial frequencies "
                             "0 < n (cycle/m, finite)")
    n = jnp.asarray(n, dtype=jnp.float64)
    return g0 * (n / N0) ** -2


def _harmonics(key, g0, n_min, n_max, n_harmonics, jitter):
    # one draw of (2, N) uniforms (one threefry call compiles in half the time of two):
    # row 0 the position of n_i in its bin, row 1 the phase / 2 pi (the same phases with
    # jitter=False)
    u = jax.random.uniform(key, (2, n_harmonics), dtype=jnp.float64)
    dn = (n_max - n_min) / n_harmonics
    n = n_min + (jnp.arange(n_harmonics, dtype=jnp.float64) + (u[0] if jitter else 0.5)) * dn
    amp = jnp.sqrt(2.0 * g0 * (n / N0) ** -2 * dn)
    theta = 2.0 * jnp.pi * u[1]
    return n, amp, theta


@functools.partial(jax.jit, static_argnames=("n_harmonics", "jitter"))
def _harmonics_jit(key, g0, n_min, n_max, *, n_harmonics, jitter):
    return _harmonics(key, g0, n_min, n_max, n_harmonics, jitter)


@functools.partial(jax.jit, static_argnames=("n_points", "block", "n_harmonics", "jitter"))
def _synthesise(key, g0, n_min, n_max, start, dx, *, n_points, block, n_harmonics, jitter):
    """(r, slope) of the harmonic sum at x = start + arange(n_points) dx (m, m/m)."""
    n, amp, theta = _harmonics(key, g0, n_min, n_max, n_harmonics, jitter)
    n_blocks = -(-n_points // block)
    w = 2.0 * jnp.pi * n                                              # rad/m
    x_b = start + jnp.arange(n_blocks, dtype=jnp.float64) * (block * dx)  # block origins, m
    phase_b = w[None, :] * x_b[:, None] + theta[None, :]                # (n_blocks, N)
    p_re, p_im = amp * jnp.cos(phase_b), amp * jnp.sin(phase_b)
    q_re, q_im = w * p_re, w * p_im                                     # d/dx factor i w
    phase_k = w[:, None] * (jnp.arange(block, dtype=jnp.float64) * dx)[None, :]  # (N, B)
    rhs = jnp.concatenate([jnp.cos(phase_k), jnp.sin(phase_k)], axis=0)  # (2N, B)
    # r = Re(P E) = Pr Er - Pi Ei;  dr/dx = Re(i w P E) = -(Qr Ei + Qi Er)
    # two products rather than one stacked one, so that a caller using only r (under jit)
    # lets XLA drop the slope product
    hi = jax.lax.Precision.HIGHEST
    r = jnp.matmul(jnp.concatenate([p_re, -p_im], axis=1), rhs, precision=hi)
    slope = jnp.matmul(jnp.concatenate([-q_im, -q_re], axis=1), rhs, precision=hi)
    return r.reshape(-1)[:n_points], slope.reshape(-1)[:n_points]


@functools.lru_cache(maxsize=64)
def fft_comb(n_points, dx, n_min, n_max):
    """The static comb of the fft method for n_points grid points of spacing dx (m).

    Returns (n_fft, m_lo, n, c): N_fft; the first kept bin index; the kept frequencies
    n_m = m / (N_fft dx), m = m_lo .. m_lo + len(n) - 1 (cycle/m, a contiguous range inside
    1 .. N_fft/2 - 1); c_m = sqrt(2 n0^2 (1/lo_m - 1/hi_m)) over bin m intersected with the
    band, so that a_m = sqrt(G_d(n0)) c_m and sum a_m^2 / 2 = the band integral (the DC and
    Nyquist bins' parts folded into their neighbours). NumPy arrays, read-only.
    """
    n_fft = max(4, 1 << (int(n_points) - 1).bit_length())
    half = n_fft // 2
    dn = 1.0 / (n_fft * dx)
    m = np.arange(half + 1)
    lo = np.maximum((m - 0.5) * dn, n_min)
    hi = np.minimum((m + 0.5) * dn, min(n_max, half * dn))
    w = np.where(hi > lo, (hi - lo) / (lo * hi), 0.0)   # 1/lo - 1/hi (lo >= n_min > 0)
    w[1] += w[0]            # DC: no phase, no slope
    w[half - 1] += w[half]  # Nyquist: no slope at the grid points
    w[0] = w[half] = 0.0
    keep = np.flatnonzero(w > 0)
    m_lo, m_hi = int(keep[0]), int(keep[-1])
    idx = np.arange(m_lo, m_hi + 1)
    n = idx * dn
    c = np.sqrt(2.0 * N0**2 * w[idx])
    n.setflags(write=False)
    c.setflags(write=False)
    return n_fft, m_lo, n, c


def _fft_harmonics(key, g0, comb):
    n_fft, m_lo, n, c = comb
    theta = 2.0 * jnp.pi * jax.random.uniform(key, (len(n),), dtype=jnp.float64)
    amp = jnp.sqrt(g0) * jnp.asarray(c)
    return jnp.asarray(n), amp, theta


@functools.partial(jax.jit, static_argnames=("n_points", "dx", "n_min", "n_max"))
def _fft_harmonics_jit(key, g0, *, n_points, dx, n_min, n_max):
    return _fft_harmonics(key, g0, fft_comb(n_points, dx, n_min, n_max))


@functools.partial(jax.jit, static_argnames=("n_points", "dx", "n_min", "n_max"))
def _synthesise_fft(key, g0, start, *, n_points, dx, n_min, n_max):
    """(r, slope) of the fft comb at x = start + arange(n_points) dx (m, m/m); ``start`` is
    reduced modulo the period N_fft dx by the caller."""
    comb = fft_comb(n_points, dx, n_min, n_max)
    n_fft, m_lo = comb[0], comb[1]
    n, amp, theta = _fft_harmonics(key, g0, comb)
    w = 2.0 * jnp.pi * n                                            # rad/m
    # X_m = (N_fft / 2) a_m exp(i (theta_m + w_m start)): irfft gives
    # sum_m a_m cos(w_m (start + k dx) + theta_m) at k = 0 .. N_fft - 1
    z = (0.5 * n_fft) * amp * jnp.exp(1j * (theta + w * start))
    pad = (m_lo, n_fft // 2 + 1 - m_lo - len(n))
    spec = jnp.stack([jnp.pad(z, pad), jnp.pad(1j * w * z, pad)])   # r, d/dx = i w
    out = jnp.fft.irfft(spec, n=n_fft, axis=-1)
    return out[0, :n_points], out[1, :n_points]


def check_method(method, name="method"):
    """``method`` if it is one of ``METHODS``, else ValueError naming ``name`` and the value."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{name} = {method!r} is not known; allowed: "
                         + ", ".join(repr(m) for m in METHODS))
    return method


def _check_positive(name, value, unit):
    v = concrete_float(value)
    if v is None:
        raise ValueError(f"{name} = {value!r} must be a concrete number ({unit}); it fixes shapes "
                         "or is checked against the band")
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: 0 < {name} ({unit}, finite)")
    return v


def _check_harmonics(n_harmonics):
    if (isinstance(n_harmonics, (bool, np.bool_)) or not isinstance(n_harmonics, (int, np.integer))
            or n_harmonics < 1):
        raise ValueError(f"n_harmonics = {n_harmonics!r} is out of range; allowed: integer >= 1")
    return int(n_harmonics)


def harmonics(key, grade, *, coefficients="iso", band=(0.01, 5.0), n_harmonics=3000,
              jitter=True, method="harmonic", length=None, dx=0.05):
    """The harmonics of the realisation ``iso8608`` draws from ``key`` (same arguments).

    Args:
        key: JAX PRNG key (raw uint32 or typed); traced keys (vmap) are fine.
        grade, coefficients: see ``reference_psd``.
        band: (n_min, n_max), cycle/m, 0 < n_min < n_max.
        n_harmonics: number N of harmonics (uniform bins of width (n_max - n_min)/N), >= 1
            (method "harmonic").
        jitter: draw each n_i uniformly inside its bin (True) or use the bin centres (False;
            then the profile repeats, up to a common phase shift, with period 1/dn)
            (method "harmonic").
        method: "harmonic" (jittered bins) or "fft" (the comb of ``iso8608(method="fft")``,
            which depends on the record: ``length`` and ``dx`` are then required as for
            ``iso8608``; ``n_harmonics`` and ``jitter`` are not used).
        length, dx: the record of ``iso8608`` (m), method "fft" only.
    Returns:
        (n, amplitude, phase): (N,) spatial frequencies n_i, cycle/m; amplitudes
        sqrt(2 G_d(n_i) dn) (fft: sqrt(2 x the integral of G_d over the bin)), m; phases
        theta_i in [0, 2 pi), rad. The profile is sum_i amplitude_i cos(2 pi n_i x + phase_i)
        at absolute x (whatever ``start`` ``iso8608`` samples it from).
    """
    check_method(method)
    g0 = reference_psd(grade, coefficients)
    n_min, n_max = check_band(band)
    n_h = _check_harmonics(n_harmonics)
    if method == "fft":
        if length is None:
            raise ValueError("length = None: method = 'fft' needs the record's length (m) and "
                             "dx, as passed to iso8608, because its comb depends on them")
        n_points, h = profile_grid(length, dx, n_max)
        return _fft_harmonics_jit(key, jnp.asarray(g0, jnp.float64), n_points=n_points, dx=h,
                                  n_min=n_min, n_max=n_max)
    return _harmonics_jit(key, jnp.asarray(g0, jnp.float64), n_min, n_max, n_harmonics=n_h,
                          jitter=bool(jitter))


def check_dx(dx, n_max):
    """The grid spacing dx (m), validated against the band's n_max (no aliasing)."""
    h = _check_positive("dx", dx, "m")
    if h > (1.0 / (2.0 * n_max)) * (1.0 + 1e-12):
        raise ValueError(f"dx = {dx!r} m is out of range for band n_max = {n_max:g} cycle/m; "
                         f"allowed: 0 < dx <= 1/(2 n_max) = {1.0 / (2.0 * n_max):g} m (aliasing)")
    return h


def profile_grid(length, dx, n_max):
    """(n_points, dx) of a profile of ``length`` m on a grid of spacing ``dx`` m, validated
    (length > 0, dx as ``check_dx``); the grid covers the length: n_points = ceil(L/dx) + 1."""
    L = _check_positive("length", length, "m")
    h = check_dx(dx, n_max)
    return int(math.ceil(L / h - 1e-9)) + 1, h


def road_length(t_end, dt, speed, acceleration=0.0) -> float:
    """The length of road profile a crossing of ``t_end`` s at step ``dt`` reads, m: the
    distance covered by t_end + 2 dt (the collocation point of the last step lies beyond
    t_end) at ``speed`` m/s and constant ``acceleration`` m/s^2, plus a 1 m margin."""
    t = t_end + 2 * dt
    return speed * t + 0.5 * acceleration * t**2 + 1.0


def iso8608(key, grade, length, *, coefficients="iso", band=(0.01, 5.0), n_harmonics=3000,
            dx=0.05, start=0.0, jitter=True, method="harmonic") -> Profile:
    """An ISO 8608 road profile by harmonic superposition (docs/theory.md §5).

    Long mostly in this docstring: the two synthesis methods and their contracts are stated
    here, where a user choosing between them reads.

    r(x) = sum_i sqrt(2 G_d(n_i) dn) cos(2 pi n_i x + theta_i) with G_d(n) = G_d(n0)
    (n/n0)^-2, n0 = 0.1 cycle/m, one-sided (ISO 8608); N = ``n_harmonics`` uniform bins of
    width dn over ``band``, n_i uniform inside bin i and theta_i ~ U[0, 2 pi), both from
    ``key``. The slope dr/dx = -sum_i 2 pi n_i a_i sin(2 pi n_i x + theta_i) is evaluated
    exactly and passed to the Profile (the contact damper sees v dr/dx). The defaults are the
    seed paper's (Wu et al., Appl. Sci. 2023, 13, 12534): band 0.01-5 cycle/m, N_r = 3000.

    ``vcb.simulate`` needs the profile to start at x <= 0 and to reach the farthest contact
    position of the run, v (t_end + dt) for a run of t_end seconds at constant speed v (the
    vehicle leaves the bridge at t_end = bridge length / v by default): pass
    ``length = bridge.length + margin`` with a margin of at least v dt (e.g. 1 m), or more when
    ``t_end`` outlasts the crossing.

    The output shapes depend only on ``length``, ``dx`` and ``n_harmonics``, so the function
    can be called inside ``jax.jit`` (those arguments and ``grade``, ``coefficients``,
    ``band``, ``start`` static) and ``jax.vmap`` over keys. The grid ``x`` is a NumPy array,
    the same for every key; ``r`` and ``slope`` are float64 JAX arrays. (A function that
    *returns* the Profile from ``vmap`` fails in ``Profile.__post_init__``, which requires a 1-D
    x; vmap functions that consume the profile, e.g. ``simulate``, or return ``.r``/``.slope``.)

    Cost: two real matrix products of (n_blocks, 2 N) x (2 N, B), B ~ sqrt(n_points), i.e.
    8 N n_points flops (half of it when only r is used under jit), and O(N sqrt(n_points))
    memory, no dense N x n_points outer product: 3000 harmonics x 7000 points take ~15 MB of
    factors and some tens of ms on a CPU. ``method="fft"`` synthesises the same kind of sum
    on the uniform comb n_m = m / (N_fft dx) (N_fft the power of two >= n_points; see the
    module docstring for how it differs) with two inverse real FFTs of N_fft points, under a
    millisecond for the same record.

    Args:
        key: JAX PRNG key (raw uint32 or typed).
        grade: grade letter ("A".."H" for "iso", "A".."C" for "yang"/"pan") or G_d(n0) in m^3
            as a number > 0 (then ``coefficients`` is ignored; may be traced).
        length: length of the profile from ``start``, m (> 0); the grid ends at or just past
            start + length.
        coefficients: "iso" (ISO 8608 class geometric means 16 ... 262144 x 1e-6 m^3), "yang"
            (A 0.001, B 8, C 16 x 1e-6 m^3, as printed in Wu et al. 2023) or "pan" (A 0.62,
            B 2.5, C 10 x 1e-6 m^3).
        band: (n_min, n_max), cycle/m, 0 < n_min < n_max.
        n_harmonics: number of harmonics N, >= 1.
        dx: grid spacing, m, 0 < dx <= 1/(2 n_max) (Nyquist). ``simulate`` interpolates r and
            slope linearly between grid points, which flattens waves a few dx long (the
            default 0.05 m is 4 points per shortest wave of a 5 cycle/m band); use
            dx <~ 1/(10 n_max) where the short waves matter (they dominate the slope).
        start: first grid position, m (x = 0 is the bridge entry; ``simulate`` needs <= 0).
        jitter: jitter n_i inside its bin (default True; False gives bin centres and a
            profile that repeats with period 1/dn up to a common phase shift, kept for tests
            and comparisons).
        method: "harmonic" (default: the N jittered harmonics above, by blocked GEMMs) or
            "fft" (the comb of spacing 1/(N_fft dx), N_fft = the power of two >= n_points,
            amplitudes from the integral of G_d over each bin, phases from ``key``, r and the
            exact slope by inverse real FFTs; ``n_harmonics`` and ``jitter`` are not used,
            the expected variance is the band integral as well). Both are jittable,
            vmappable over keys and differentiable in a traced G_d(n0).
    Returns:
        vcb.Profile with x = start + arange(n_points) dx (m), r (m) and slope (m/m), where
        n_points = ceil(length/dx) + 1.
    Raises:
        ValueError: naming the argument, its value and the allowed range: unknown grade or
            coefficients, band not 0 < n_min < n_max, dx > 1/(2 n_max), length <= 0,
            n_harmonics < 1, non-concrete length/dx/start/band, unknown method; or a
            profile over the memory budget (``vcb_jax.sizing``).
    """
    check_method(method)
    g0 = reference_psd(grade, coefficients)
    n_min, n_max = check_band(band)
    n_h = _check_harmonics(n_harmonics)
    n_points, h = profile_grid(length, dx, n_max)
    sizing.require(sizing.estimate(profile_points=n_points, n_harmonics=n_h, road_method=method),
                   "the road profile", hint=f"{n_points} points of dx = {h:g} m"
                   + (f" x n_harmonics = {n_h}" if method == "harmonic" else "")
                   + ": fewer harmonics, a larger dx or the fft method lower it")
    x0 = concrete_float(start)
    if x0 is None or not math.isfinite(x0):
        raise ValueError(f"start = {start!r} is out of range; allowed: a concrete finite "
                         "position, m")
    x = x0 + np.arange(n_points) * h
    if method == "fft":
        period = fft_comb(n_points, h, n_min, n_max)[0] * h
        # the comb repeats exactly with period N_fft dx: reduce start for the phases
        r, slope = _synthesise_fft(key, jnp.asarray(g0, jnp.float64), math.fmod(x0, period),
                                   n_points=n_points, dx=h, n_min=n_min, n_max=n_max)
        return Profile(x=x, r=r, slope=slope)
    block = max(8, int(math.ceil(math.sqrt(n_points) / 8.0)) * 8)
    block = min(block, n_points) if n_points >= 8 else n_points
    r, slope = _synthesise(key, jnp.asarray(g0, jnp.float64), n_min, n_max, x0, h,
                           n_points=n_points, block=block, n_harmonics=n_h, jitter=bool(jitter))
    return Profile(x=x, r=r, slope=slope)
