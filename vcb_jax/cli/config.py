"""TOML scenario files mirroring the dataclasses.

    preset = "jiubao"            # optional starting point; other tables override it
    [bridge]        spans, elements_per_span, prestress, damping_ratio
    [bridge.section] EA1, EI1, EA2, EI2, r, ks, m
    [vehicle]       mass, stiffness, damping | damping_ratio, speed, acceleration
    [simulation]    dt, t_end, probes, integrator, theta, n_modes
    [roughness]     grade, coefficients, band, n_harmonics, dx, seed,
                    method ("harmonic" | "fft"; vcb identify defaults to harmonic, montecarlo to fft)
    [noise]         snr_db, reference ("measured" | "0dBW": what the SNR is relative to,
                    docs/theory.md §6; vcb identify's default is measured)

Unknown keys are errors that name the valid ones.
"""

from __future__ import annotations

import dataclasses
import tomllib
from types import MappingProxyType

from vcb_jax import presets
from vcb_jax.model import Bridge, Section, Vehicle

__all__ = ["load", "noise_options", "SIMULATION_KEYS", "ROUGHNESS_KEYS", "NOISE_KEYS"]

SIMULATION_KEYS = ("dt", "t_end", "probes", "integrator", "theta", "n_modes")
ROUGHNESS_KEYS = ("grade", "coefficients", "band", "n_harmonics", "dx", "seed", "method")
NOISE_KEYS = ("snr_db", "reference")
_SECTION_KEYS = tuple(f.name for f in dataclasses.fields(Section))
_BRIDGE_KEYS = ("spans", "elements_per_span", "prestress", "damping_ratio", "section")
_VEHICLE_KEYS = ("mass", "stiffness", "damping", "damping_ratio", "speed", "acceleration")
_TOP_KEYS = ("preset", "name", "description", "bridge", "vehicle", "simulation", "roughness", "noise")


def _check_keys(table: dict, valid, where: str):
    unknown = sorted(set(table) - set(valid))
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)} in [{where}]; valid keys: {', '.join(valid)}")


def noise_options(snr_db, reference, settings) -> tuple[float | None, str]:
    """(SNR dB or None, noise reference) from the command line, else the settings' [noise]
    table, else (None, "measured"); ValueError naming --noise-reference if it is unknown."""
    from vcb_jax.roads.noise import check_noise_reference

    table = settings.get("noise", {})
    snr = snr_db if snr_db is not None else table.get("snr_db")
    try:
        return snr, check_noise_reference(reference or table.get("reference", "measured"))
    except ValueError as exc:
        raise ValueError(f"--noise-reference / [noise] {exc}") from None


def load(path) -> tuple[presets.Scenario, dict]:
    """Read a scenario file.

    Returns:
        (scenario, settings) where settings = {"simulation": {...}, "roughness": {...},
        "noise": {...}}.
    """
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    return from_dict(data)


def from_dict(data: dict) -> tuple[presets.Scenario, dict]:
    _check_keys(data, _TOP_KEYS, "top level")
    base = presets.get(data["preset"]) if "preset" in data else None
    b = dict(data.get("bridge", {}))
    _check_keys(b, _BRIDGE_KEYS, "bridge")
    s = dict(b.pop("section", {}))
    _check_keys(s, _SECTION_KEYS, "bridge.section")
    if base is not None:
        section = dataclasses.replace(base.bridge.section, **s)
        fields = {k: (tuple(v) if k == "spans" else v) for k, v in b.items()}
        bridge = dataclasses.replace(base.bridge, section=section, **fields)
    else:
        missing = [k for k in _SECTION_KEYS if k not in s]
        if missing:
            raise ValueError(f"[bridge.section] lacks {', '.join(missing)} (no preset to start from)")
        if "spans" not in b:
            raise ValueError("[bridge] lacks spans (no preset to start from)")
        b["spans"] = tuple(b["spans"])
        bridge = Bridge(section=Section(**s), **b)
    v = dict(data.get("vehicle", {}))
    _check_keys(v, _VEHICLE_KEYS, "vehicle")
    if "damping" in v and "damping_ratio" in v:
        raise ValueError("[vehicle] give damping (N s/m) or damping_ratio, not both")
    ratio = v.pop("damping_ratio", None)
    if base is not None:
        vehicle = dataclasses.replace(base.vehicle, **v)
    else:
        missing = [k for k in ("mass", "stiffness") if k not in v]
        if missing:
            raise ValueError(f"[vehicle] lacks {', '.join(missing)} (no preset to start from)")
        vehicle = Vehicle(**v)
    if ratio is not None:
        vehicle = Vehicle.from_damping_ratio(vehicle.mass, vehicle.stiffness, ratio,
                                             speed=vehicle.speed, acceleration=vehicle.acceleration)
    sim = dict(data.get("simulation", {}))
    _check_keys(sim, SIMULATION_KEYS, "simulation")
    rough = dict(data.get("roughness", {}))
    _check_keys(rough, ROUGHNESS_KEYS, "roughness")
    noise = dict(data.get("noise", {}))
    _check_keys(noise, NOISE_KEYS, "noise")
    if "reference" in noise:
        from vcb_jax.roads.noise import check_noise_reference

        try:
            check_noise_reference(noise["reference"])
        except ValueError as exc:
            raise ValueError(f"[noise] {exc}") from None
    dt = float(sim.get("dt", base.dt if base else 1e-3))
    probes = tuple(sim.get("probes", base.probes if base else (bridge.length / 2,)))
    scenario = presets.Scenario(
        name=data.get("name", base.name if base else "custom"), bridge=bridge, vehicle=vehicle,
        dt=dt, probes=probes, description=data.get("description", base.description if base else "from config"),
        paper=base.paper if base else MappingProxyType({}))
    return scenario, {"simulation": sim, "roughness": rough, "noise": noise}
