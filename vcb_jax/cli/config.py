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
from vcb_jax.checks import integer, number, real_sequence, string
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


def _table(data: dict, key: str, where: str) -> dict:
    """``data[key]`` as a dict (empty when absent); ValueError naming it when it is not a table."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{where}{key} = {value!r} is not a table; write it as [{where}{key}]")
    return dict(value)


def _check_values(top: dict, sim: dict, rough: dict) -> None:
    """Types and ranges of the values the dataclasses do not check themselves (one message
    format, ``vcb_jax.checks``): strings at the top level, [simulation] and [roughness]."""
    for key in ("preset", "name", "description"):
        if key in top:
            string("", key, top[key])
    checks = {"dt": lambda v: number("simulation", "dt", v, low=0.0, unit="s"),
              "t_end": lambda v: number("simulation", "t_end", v, low=0.0, unit="s"),
              "probes": lambda v: real_sequence("simulation", "probes", v, low=0.0, low_inclusive=True, unit="m"),
              "integrator": lambda v: string("simulation", "integrator", v, ("wilson", "newmark")),
              "theta": lambda v: number("simulation", "theta", v, low=1.37, low_inclusive=True),
              "n_modes": lambda v: integer("simulation", "n_modes", v, low=1)}
    for key, value in sim.items():
        checks[key](value)
    checks = {"grade": lambda v: string("roughness", "grade", v),
              "coefficients": lambda v: string("roughness", "coefficients", v, ("iso", "yang", "pan")),
              "band": lambda v: real_sequence("roughness", "band", v, min_len=2, max_len=2, low=0.0,
                                              unit="cycle/m"),
              "n_harmonics": lambda v: integer("roughness", "n_harmonics", v, low=1),
              "dx": lambda v: number("roughness", "dx", v, low=0.0, unit="m"),
              "seed": lambda v: integer("roughness", "seed", v, low=0),
              "method": lambda v: string("roughness", "method", v, ("harmonic", "fft"))}
    for key, value in rough.items():
        checks[key](value)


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
    """(scenario, settings) from the parsed TOML; ValueError naming the key for a wrong key,
    type or range."""
    if not isinstance(data, dict):
        raise ValueError(f"the config is {type(data).__name__}, not a table of keys")
    _check_keys(data, _TOP_KEYS, "top level")
    sim = _table(data, "simulation", "")
    _check_keys(sim, SIMULATION_KEYS, "simulation")
    rough = _table(data, "roughness", "")
    _check_keys(rough, ROUGHNESS_KEYS, "roughness")
    _check_values(data, sim, rough)
    base = presets.get(data["preset"]) if "preset" in data else None
    b = _table(data, "bridge", "")
    _check_keys(b, _BRIDGE_KEYS, "bridge")
    s = _table(b, "section", "bridge.")
    b.pop("section", None)
    _check_keys(s, _SECTION_KEYS, "bridge.section")
    if "spans" in b:
        b["spans"] = real_sequence("bridge", "spans", b["spans"], low=0.0, unit="m")
    if base is not None:
        section = dataclasses.replace(base.bridge.section, **s)
        bridge = dataclasses.replace(base.bridge, section=section, **b)
    else:
        missing = [k for k in _SECTION_KEYS if k not in s]
        if missing:
            raise ValueError(f"[bridge.section] lacks {', '.join(missing)} (no preset to start from)")
        if "spans" not in b:
            raise ValueError("[bridge] lacks spans (no preset to start from)")
        bridge = Bridge(section=Section(**s), **b)
    v = _table(data, "vehicle", "")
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
    noise = _table(data, "noise", "")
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
