"""Synthetic drive-by records: one simulated crossing, optionally on a random road, with noise."""

from __future__ import annotations

import jax
import numpy as np

from vcb_jax.inverse.road import roughness_spec
from vcb_jax.model import Bridge, Profile, Vehicle

__all__ = ["synthetic_record"]


def synthetic_record(bridge: Bridge, vehicle: Vehicle, dt: float, *, snr_db=None, roughness=None,
                     seed: int = 0, basis_modes: int | None = None, t_end=None):
    """A synthetic measurement: one crossing simulated with ``vcb.simulate`` (default: every
    mode, i.e. a finer model than the fit's truncated basis), optionally on an ISO 8608 road
    and with white signal noise.

    Args:
        bridge, vehicle: the "true" structure and the vehicle; dt: sampling interval, s.
        snr_db: signal-to-noise ratio of additive white noise, dB (None: none).
        roughness: None, a Profile, or a road class (grade letter, (grade, coefficients[,
            band]) or G_d(n0) m^3) of which a realisation is drawn from ``seed``.
        seed: PRNG seed of the road realisation (key seed) and of the noise (key seed + 1).
        basis_modes: modes of the simulation (None: all).
        t_end: record length, s (default: until the vehicle leaves the bridge).
    Returns:
        (t (n,) s, vehicle_acc (n,) m/s^2) as NumPy arrays.
    """
    from vcb_jax.crossing.simulate import simulate
    from vcb_jax.roads.noise import add_signal_noise
    from vcb_jax.roads.roughness import iso8608, road_length

    profile = roughness
    if roughness is not None and not isinstance(roughness, Profile):
        spec = roughness_spec(roughness)
        grade = roughness if not isinstance(roughness, (tuple, list, dict)) else None
        coeff = "iso"
        if isinstance(roughness, (tuple, list)):
            grade, coeff = roughness[0], (roughness[1] if len(roughness) > 1 else "iso")
        elif isinstance(roughness, dict):
            grade, coeff = roughness.get("grade"), roughness.get("coefficients", "iso")
        T = bridge.length / float(vehicle.speed) if t_end is None else float(t_end)
        profile = iso8608(jax.random.PRNGKey(seed), grade, road_length(T, dt, float(vehicle.speed)),
                          coefficients=coeff, band=spec[1])
    res = simulate(bridge, vehicle, dt, roughness=profile, n_modes=basis_modes, t_end=t_end)
    acc = res.vehicle_acc
    if snr_db is not None:
        acc = add_signal_noise(jax.random.PRNGKey(seed + 1), acc, float(snr_db))
    return np.asarray(res.t), np.asarray(acc)
