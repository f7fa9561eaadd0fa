"""Every study of the seed paper (Wu et al., Appl. Sci. 2023, 13, 12534) in one call.

    from vcb_jax.studies import paper
    paper.STUDIES                                   # name -> Study (section, figures, settings)
    res = paper.run_study("prestress", "out", quick=True)   # one study: dict of numbers + PNG
    paper.run_paper("out", only="speed,roughness", quick=True)  # several, with report.md

Each study is a function in ``vcb_jax.studies`` returning a dict of numbers (what was varied,
assumptions, our numbers, the paper's where it states them, and ``checks``: one per statement
compared, with the paper's precision and, where we depart, our explanation) and writing its
PNG figure(s). ``run_paper`` runs a selection with a progress bar, writes ``<study>.json``,
``results.json`` (everything, with the settings) and ``report.md``.

``--quick`` settings (coarser dt where accuracy allows: 5 ms for the Jiubao crossings,
fewer sweep points and seeds) keep the whole set short; the full settings
(dt <= 2 ms, more points and seeds) are the report's numbers.
"""

from __future__ import annotations

import json
import platform
import time
import traceback
from pathlib import Path

from vcb_jax.io import jsonable
from vcb_jax.studies import STUDIES, run_study, settings_for
from vcb_jax.studies.engine import progress
from vcb_jax.studies.report import write_report

__all__ = ["STUDIES", "GROUPS", "run_study", "run_paper", "select", "settings_for"]

GROUPS = {
    "vehicle": ("vehicle_stiffness", "vehicle_damping", "vehicle_mass"),
    "roughness": ("roughness_models", "roughness_grades", "roughness_speed", "roughness_mass"),
    "condition": ("slip_modulus", "prestress"),
    "noise": ("interference", "snr"),
    "sec4": ("jiubao", "running_time"),
}
"""Names that select several studies (``--only roughness``)."""


def select(only=None) -> list[str]:
    """Study names for an ``--only`` selection, in the paper's order.

    Args:
        only: None or "" (every study), a comma-separated string or a sequence of names;
            a name is a study (``STUDIES``) or a group (``GROUPS``).
    Raises:
        ValueError: an unknown name (the message lists the valid ones).
    """
    if only is None or (isinstance(only, str) and not only.strip()):
        return list(STUDIES)
    tokens = [t.strip() for t in (only.split(",") if isinstance(only, str) else only) if str(t).strip()]
    chosen = set()
    for t in tokens:
        if t in STUDIES:
            chosen.add(t)
        elif t in GROUPS:
            chosen.update(GROUPS[t])
        else:
            raise ValueError(f"unknown study {t!r}; allowed: {', '.join(STUDIES)} "
                             f"or the groups {', '.join(GROUPS)}")
    return [n for n in STUDIES if n in chosen]


def run_paper(out, *, only=None, quick=False, show_progress=True, keep_going=True,
              blas_threads=1) -> dict:
    """Run the selected studies into ``out``: PNGs, ``<study>.json``, ``results.json``, ``report.md``.

    Args:
        out: output folder (created).
        only: selection (see ``select``).
        quick: the quick settings.
        show_progress: tqdm bars on stderr.
        keep_going: a study that raises is recorded as failed (with its error) and the rest
            still run; False re-raises.
        blas_threads: OpenBLAS threads (``studies.engine.limit_blas_threads``: the 196-DOF
            eigen-analyses are fastest single-threaded), or None to leave them alone.
    Returns:
        dict: meta (mode, wall time, machine), studies (list of result dicts), failed (names).
    """
    names = select(only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = []
    for name in progress(names, desc="vcb paper", enabled=show_progress, leave=True):
        try:
            results.append(run_study(name, out, quick=quick, show_progress=show_progress,
                                     blas_threads=blas_threads))
        except Exception as exc:  # recorded in the report, the other studies still run
            if not keep_going:
                raise
            st = STUDIES[name]
            results.append(dict(name=name, section=st.section, title=st.title, paper_figures=st.figures,
                                error=f"{type(exc).__name__}: {exc}",
                                traceback=traceback.format_exc(limit=6)))
    meta = dict(mode="quick" if quick else "full", wall_s=time.perf_counter() - t0, studies=names,
                machine=f"{platform.machine()} {platform.processor() or ''} "
                        f"{__import__('os').cpu_count()} CPU(s), Python {platform.python_version()}".strip())
    payload = jsonable(dict(meta=meta, studies=results))
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    write_report(out, payload["studies"], meta=meta)
    payload["failed"] = [r["name"] for r in results if "error" in r]
    return payload
