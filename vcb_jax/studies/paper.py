"""Every study of the seed paper (Wu et al., Appl. Sci. 2023, 13, 12534) in one call.

    from vcb_jax.studies import paper
    paper.STUDIES                                   # name -> Study (section, figures, settings)
    res = paper.run_study("prestress", "out", quick=True)   # one study: dict of numbers + PNG
    paper.run_paper("out", only="speed,roughness", quick=True)  # several, with report.md

Each study is a function in ``vcb_jax.studies`` returning a dict of numbers (what was varied,
assumptions, our numbers, the paper's where it states them, and ``checks``: one per statement
compared, with the paper's precision and, where we depart, our explanation) and writing its
PNG figure(s). ``run_paper`` runs a selection with a progress bar, writes ``<study>.json``,
``results.json`` (everything, with the settings and the manifest ``files``) and ``report.md``,
committed after each study; a selection keeps the previous run's other studies.

``--quick`` settings (coarser dt where accuracy allows: 5 ms for the Jiubao crossings,
fewer sweep points and seeds) keep the whole set short; the full settings
(dt <= 2 ms, more points and seeds) are the report's numbers.
"""

from __future__ import annotations

import json
import os
import platform
import time
import traceback

from vcb_jax import io
from vcb_jax.io import jsonable
from vcb_jax.studies import STUDIES, run_study, settings_for
from vcb_jax.studies.engine import progress
from vcb_jax.studies.report import render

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

    The folder is an ``io.OutputFolder``, checked before the first study. Each finished study
    is committed at once with results.json and report.md (``meta.complete`` false until the
    last), so an error or an interrupt keeps the studies already done; a study's own files
    are committed together, never half. A selection updates the studies it runs and keeps the
    other studies of the previous run, their entries in results.json and report.md and their
    files (merge, not overwrite).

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
        dict: meta (mode, wall time, machine, studies run and kept), studies (list of result
        dicts, paper order), files (the folder's manifest), failed (names run that failed).
    Raises:
        ValueError: an unknown study, or an --out that cannot be used (``io.OutputError``).
    """
    names = select(only)
    if not names:
        raise ValueError(f"only = {only!r} selects no study; allowed: names of STUDIES or GROUPS")
    folder = io.OutputFolder(out, "results.json", writes=("report.md", *(f"{n}.json" for n in names)))
    with folder:
        state = _previous_studies(folder)   # name -> entry: the previous run's, then this run's
        previous = set(state)
        t0 = time.perf_counter()
        results = {}
        for name in progress(names, desc="vcb paper", enabled=show_progress, leave=True):
            try:
                results[name] = run_study(name, folder.staging_folder(), quick=quick,
                                          show_progress=show_progress, blas_threads=blas_threads)
            except Exception as exc:  # recorded in the report, the other studies still run
                if not keep_going:
                    raise
                st = STUDIES[name]
                results[name] = dict(name=name, section=st.section, title=st.title, paper_figures=st.figures,
                                     error=f"{type(exc).__name__}: {exc}",
                                     traceback=traceback.format_exc(limit=6))
            state[name] = results[name]
            meta = dict(mode=_mode(list(state.values()), quick), wall_s=time.perf_counter() - t0,
                        studies=names, complete=len(results) == len(names),
                        studies_kept=[n for n in STUDIES if n in previous and n not in names],
                        machine=f"{platform.machine()} {platform.processor() or ''} "
                                f"{os.cpu_count()} CPU(s), Python {platform.python_version()}".strip())
            payload = _commit(folder, state, name, meta)
    payload["failed"] = [n for n, r in results.items() if "error" in r]
    return payload


def _commit(folder, state, name, meta) -> dict:
    """Commit results.json and report.md of every study in ``state`` (paper order), with the
    files of study ``name`` just staged and the other studies' files kept; returns the payload
    with its manifest ``files``. Called after each study, so a finished study is on disk."""
    for n, r in state.items():
        if n != name:
            for f in (f"{n}.json", *r.get("figures", [])):
                folder.keep(str(f))
    payload = jsonable(dict(meta=meta, studies=[state[n] for n in STUDIES if n in state]))
    folder.write_text("report.md", render(payload["studies"], meta=meta))
    payload["files"] = [f.relative_to(folder.path).as_posix() for f in folder.commit(payload)]
    return payload


def _mode(studies, quick) -> str:
    """"quick" or "full", or "mixed (quick: names; full: names)" when a selection kept studies
    of the other mode."""
    modes = sorted({r.get("mode") for r in studies if r.get("mode")})
    if len(modes) <= 1:
        return "quick" if quick else "full"
    return "mixed (" + "; ".join(f"{m}: {', '.join(r['name'] for r in studies if r.get('mode') == m)}"
                                 for m in modes) + ")"


def _previous_studies(folder) -> dict:
    """name -> result dict of the studies in the folder's previous results.json (none when it
    is missing or unreadable)."""
    try:
        studies = json.loads((folder.path / folder.main).read_text()).get("studies", [])
    except (OSError, ValueError, AttributeError):
        return {}
    return {r["name"]: r for r in studies if isinstance(r, dict) and r.get("name") in STUDIES}
