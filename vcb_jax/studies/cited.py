"""The seed paper's printed values that the report cites without recomputing them.

Wu et al., *Appl. Sci.* 2023, 13, 12534, copied verbatim (docs/theory.md §7). The paper's
frequencies, settings and examples live in the presets' ``paper`` records (``presets.py``);
what is here is printed by the paper but derived there from other numbers, so the report
quotes it as printed instead of recomputing it from rounded inputs.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["TABLE1_ERRORS_PCT", "BEAM30_INPUTS", "printed_values"]

TABLE1_ERRORS_PCT = MappingProxyType({1: (1.06, 0.72), 2: (7.93, 7.61), 3: (9.12, 8.14), 4: (3.55, 3.77)})
"""Table 1, errors against the field test as printed, %: order -> (FE free, FE forced (vehicle))."""

BEAM30_INPUTS = MappingProxyType({"E_pa": 27.5e9, "I_m4": 0.175, "m_kg_per_m": 1000.0, "A_m2": 2.0, "L_m": 30.0})
"""Sec. 5.7's 30 m beam as printed: E, I, mass per length, area, span (the preset's section
splits it into two layers)."""


def printed_values() -> list[float]:
    """Every number of this module (for the report's check that it cites nothing else)."""
    return [float(v) for pair in TABLE1_ERRORS_PCT.values() for v in pair] + [float(v) for v in BEAM30_INPUTS.values()]
