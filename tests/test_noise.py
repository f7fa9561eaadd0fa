"""Tests of vcb_jax.roads.noise against the definitions of docs/theory.md §6 (seed paper, Wu et al.,
Appl. Sci. 2023, 13, 12534): sigma = sqrt(10^(P/10)) N and noise power = signal power /
10^(SNR/10)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vcb_jax.roads.noise import add_signal_noise, interference_force, interference_sigma, noise_power


def test_sigma_table():
    # Reference: the seed paper's table, 20/30/40/50 dBW -> 10, 31.6, 100, 316.2 N (printed
    # to 0.1 N, hence abs=0.05).
    np.testing.assert_allclose(interference_sigma(jnp.array([20.0, 30.0, 40.0, 50.0])),
                               [10.0, 31.6, 100.0, 316.2], atol=0.05)


@pytest.mark.parametrize("power", [20.0, 40.0])
def test_interference_force_sigma(power):
    # Reference: sigma = sqrt(10^(P/10)). The sample standard deviation of n Gaussian
    # samples has relative standard error 1/sqrt(2 n) = 0.5 % for n = 20000, so 3 % is
    # 6 standard errors; the mean (standard error sigma/sqrt(n) = 0.7 % of sigma) within 4 %.
    n = 20000
    f = interference_force(jax.random.PRNGKey(int(power)), power, n)
    sigma = 10 ** (power / 20)
    assert f.shape == (n,) and f.dtype == jnp.float64
    assert float(jnp.std(f)) == pytest.approx(sigma, rel=0.03)
    assert abs(float(jnp.mean(f))) < 0.04 * sigma
    # white: lag-1 autocorrelation ~ N(0, 1/n), |rho| < 5/sqrt(n) = 0.035
    rho = float(jnp.mean(f[1:] * f[:-1]) / jnp.mean(f * f))
    assert abs(rho) < 0.035


@pytest.mark.parametrize("snr", [0.0, 10.0, 30.0])
def test_signal_noise_snr(snr):
    # Reference: realised SNR 10 log10(mean(s^2) / mean(noise^2)). The noise power
    # estimated from n samples has relative standard error sqrt(2/n) = 1 % for n = 20000,
    # i.e. 0.043 dB, so 0.3 dB is 7 standard errors. Two traces (last axis) with different
    # powers check the per-trace measurement.
    t = np.arange(20000) * 1e-3
    s = np.stack([np.sin(2 * np.pi * 3.0 * t), 5.0 * np.cos(2 * np.pi * 7.0 * t) + 1.0])
    y = add_signal_noise(jax.random.PRNGKey(1), s, snr)
    assert y.shape == s.shape and y.dtype == jnp.float64
    e = np.asarray(y) - s
    realised = 10 * np.log10(np.mean(s**2, axis=-1) / np.mean(e**2, axis=-1))
    np.testing.assert_allclose(realised, snr, atol=0.3)
    np.testing.assert_allclose(noise_power(s, snr), np.mean(s**2, -1) / 10 ** (snr / 10),
                               rtol=1e-14)
    # one SNR per trace
    y2 = add_signal_noise(jax.random.PRNGKey(2), s, jnp.array([snr, snr + 10.0]))
    e2 = np.asarray(y2) - s
    realised2 = 10 * np.log10(np.mean(s**2, axis=-1) / np.mean(e2**2, axis=-1))
    np.testing.assert_allclose(realised2, [snr, snr + 10.0], atol=0.3)


def test_vmap_over_keys_and_jit():
    # Reference: a Python loop over the same keys (identical draws; 1e-13 relative). The
    # shapes are those of the tests above, so the loop reuses their compilations.
    n = 20000
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    fv = jax.vmap(lambda k: interference_force(k, 30.0, n))(keys)
    s = jnp.stack([jnp.sin(jnp.arange(n) * 0.1), jnp.cos(jnp.arange(n) * 0.3)])
    yv = jax.vmap(lambda k: add_signal_noise(k, s, 5.0))(keys)
    for i, k in enumerate(keys):
        np.testing.assert_allclose(fv[i], interference_force(k, 30.0, n), rtol=1e-13)
        np.testing.assert_allclose(yv[i], add_signal_noise(k, s, 5.0), rtol=1e-13)
    assert not np.allclose(fv[0], fv[1])
    fj = jax.jit(lambda k, p: interference_force(k, p, n))(keys[0], 30.0)
    np.testing.assert_allclose(fj, fv[0], rtol=1e-13)
    # zero signal stays zero (zero measured power)
    assert np.all(np.asarray(add_signal_noise(keys[0], jnp.zeros((2, n)), 10.0)) == 0.0)


def test_errors():
    key = jax.random.PRNGKey(0)
    with pytest.raises(ValueError, match="n_steps = 0"):
        interference_force(key, 20.0, 0)
    with pytest.raises(ValueError, match="n_steps = 10.0"):
        interference_force(key, 20.0, 10.0)
    with pytest.raises(ValueError, match="power_dbw = nan"):
        interference_force(key, float("nan"), 10)
    with pytest.raises(ValueError, match="power_dbw must be a scalar"):
        interference_force(key, jnp.array([20.0, 30.0]), 10)
    with pytest.raises(ValueError, match="signal has shape"):
        add_signal_noise(key, 1.0, 10.0)
    with pytest.raises(ValueError, match="signal has shape"):
        add_signal_noise(key, np.zeros((3, 0)), 10.0)
    with pytest.raises(ValueError, match="finite"):
        add_signal_noise(key, np.array([1.0, np.inf]), 10.0)
    with pytest.raises(ValueError, match="snr_db = inf"):
        add_signal_noise(key, np.ones(4), float("inf"))
    with pytest.raises(ValueError, match="snr_db has shape"):
        add_signal_noise(key, np.ones((2, 4)), np.array([1.0, 2.0, 3.0]))


@pytest.mark.parametrize("snr", [40.0, 70.0])
def test_signal_noise_0dbw_reference(snr):
    # Reference: docs/theory.md §6 (MATLAB awgn(x, snr) without 'measured'): noise power
    # 1 / 10^(SNR/10), sigma = 10^(-SNR/20) in the record's unit, whatever the record. The
    # sample standard deviation of 2 x 20000 samples has relative standard error
    # 1/sqrt(2 n) = 0.35 %, so 2 % is ~6 standard errors. Two traces 1000x apart in power
    # get the same sigma (the measured reference would give them sigmas 1000x apart).
    t = np.arange(20000) * 1e-3
    s = np.stack([1e-3 * np.sin(2 * np.pi * 3.0 * t), 1.0 * np.sin(2 * np.pi * 3.0 * t)])
    e = np.asarray(add_signal_noise(jax.random.PRNGKey(5), s, snr, reference="0dBW")) - s
    np.testing.assert_allclose(np.std(e, axis=-1), 10 ** (-snr / 20), rtol=0.02)
    np.testing.assert_allclose(noise_power(s, snr, "0dBW"), [10 ** (-snr / 10)] * 2, rtol=1e-14)
    # the default stays the measured reference (existing numbers unchanged): identical draws
    np.testing.assert_array_equal(add_signal_noise(jax.random.PRNGKey(5), s, snr),
                                  add_signal_noise(jax.random.PRNGKey(5), s, snr, reference="measured"))
    # a zero record gets noise under 0 dBW (the reference does not depend on it)
    z = np.asarray(add_signal_noise(jax.random.PRNGKey(6), np.zeros((1, 20000)), snr, reference="0dBW"))
    assert np.std(z) == pytest.approx(10 ** (-snr / 20), rel=0.03)


def test_noise_reference_errors():
    with pytest.raises(ValueError, match=r"reference = 'dBW' is not known; allowed: 'measured', '0dBW'"):
        add_signal_noise(jax.random.PRNGKey(0), np.ones(4), 10.0, reference="dBW")
    with pytest.raises(ValueError, match="reference = None"):
        noise_power(np.ones(4), 10.0, None)
