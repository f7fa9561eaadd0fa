"""``report.md``: every study's figure, numbers and comparison with the paper, departures first."""

from __future__ import annotations

import math
from pathlib import Path

from vcb_jax import io

__all__ = ["write_report", "render"]


def _num(v):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            return "n/a"
        return f"{v:.5g}" if isinstance(v, float) else str(v)
    if isinstance(v, (list, tuple)):
        if len(v) > 8:
            return "[" + ", ".join(_num(x) for x in v[:8]) + ", ...]"
        return "[" + ", ".join(_num(x) for x in v) + "]"
    return str(v)


def _cell(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def _table(columns, rows):
    out = ["| " + " | ".join(_cell(c) for c in columns) + " |",
           "|" + "|".join("---" for _ in columns) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return out


def render(results, *, meta) -> str:
    """Markdown text of the report for a list of study results (``common.run_study`` dicts)."""
    ok = [r for r in results if "error" not in r]
    lines = ["# Seed paper studies reproduced by `vcb paper`", "",
             "Wu et al., *Appl. Sci.* 2023, 13, 12534, recomputed with vcb_jax. "
             f"Mode: **{meta['mode']}**; total wall time {meta['wall_s']:.1f} s; "
             f"{meta.get('machine', '')}", "",
             "Every number below is also in `results.json` (and `<study>.json`), with the settings "
             "that made it. A comparison *agrees* when our value lies within the paper's own "
             "precision (half a unit of its last printed digit unless stated).", "",
             "## Summary", ""]
    rows = []
    for r in results:
        if "error" in r:
            rows.append([r["name"], r.get("section", ""), r.get("paper_figures", ""), "FAILED", "-",
                         f"{r.get('wall_s', 0):.1f}"])
            continue
        n = len(r["checks"])
        a = sum(c["agrees"] for c in r["checks"])
        rows.append([f"[{r['name']}](#{r['name'].replace('_', '-')})", r["section"], r["paper_figures"],
                     r["title"], f"{a}/{n}" if n else "no paper numbers", f"{r['wall_s']:.1f}"])
    lines += _table(["study", "section", "paper", "title", "agree / compared", "wall (s)"], rows)
    lines += ["", "## Departures from the paper", ""]
    dep = [(r, c) for r in ok for c in r["checks"] if not c["agrees"]]
    if not dep:
        lines.append("None: every compared statement agrees within the paper's precision.")
    for r, c in dep:
        tol = "" if c["tolerance"] is None else f" (precision ±{_num(c['tolerance'])} {c['unit']})".rstrip()
        lines.append(f"- **{r['name']}** ({r['section']}): {c['statement']}: ours {_num(c['ours'])}, "
                     f"paper {_num(c['paper'])}{tol}. *Why:* {c['explanation'] or 'not explained'}")
    failed = [r for r in results if "error" in r]
    if failed:
        lines += ["", "## Studies that failed", ""]
        lines += [f"- **{r['name']}**: {r['error']}" for r in failed]
    for r in ok:
        lines += ["", f"## {r['section']}: {r['title']} (`{r['name']}`)", "",
                  f"Paper: {r['paper_figures']}. **Varied:** {r['varied']}.", ""]
        if r["assumptions"]:
            lines.append("Assumptions and settings:")
            lines += [f"- {a}" for a in r["assumptions"]]
            lines.append("")
        for f in r["figures"]:
            lines += [f"![{f}]({f})", ""]
        if r.get("table"):
            lines += _table(r["table"]["columns"], r["table"]["rows"])
            lines.append("")
        if r["checks"]:
            lines.append("Compared with the paper:")
            lines.append("")
            lines += _table(["statement", "ours", "paper", "precision", "verdict"],
                            [[c["statement"], _num(c["ours"]), _num(c["paper"]),
                              "-" if c["tolerance"] is None else f"±{_num(c['tolerance'])} {c['unit']}",
                              "agrees" if c["agrees"] else "**departs**: " + (c["explanation"] or "")]
                             for c in r["checks"]])
            lines.append("")
        for n in r["notes"]:
            lines.append(f"> {n}")
            lines.append("")
        lines.append(f"Wall time {r['wall_s']:.1f} s.")
    return "\n".join(lines) + "\n"


def write_report(out, results, *, meta) -> Path:
    """Write ``out/report.md``; returns its path."""
    path = Path(out) / "report.md"
    io.write_text(path, render(results, meta=meta))
    return path
