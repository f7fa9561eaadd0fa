"""Compare the main job's and the quick paper run's JSON with a stored reference.

    python benchmarks/check_outputs.py            # run both, compare with benchmarks/results/reference/
    python benchmarks/check_outputs.py --save     # run both and store them as the new reference

A refactor that claims unchanged behaviour runs this before and after: every number in
``vcb identify --preset jiubao`` (identify.json) and ``vcb paper --quick`` (results.json) must
agree with the reference to ``--rtol`` (default 1e-9, far below the printed digits; wall-clock
timings, file lists and the machine description are left out). Exit 0 when they agree, 1
with the differing paths listed otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import subprocess
import sys
import tempfile

REFERENCE = pathlib.Path(__file__).resolve().parent / "results" / "reference"
RUNS = {
    "identify_jiubao.json": (["identify", "--preset", "jiubao", "--no-figures"], "identify.json"),
    "paper_quick.json": (["paper", "--quick"], "results.json"),
}
# measured on the machine, not computed: wall-clock timings, paths and the machine; and the
# bookkeeping added after the reference was made (provenance: version, commit, time; whether a
# paper run is complete and which studies it kept), which holds no computed number
SKIP = {"timings_s", "files", "machine", "wall_s", "first_call_s", "modal_analysis_s", "provenance",
        "complete", "studies_kept"}
TIMING_COLUMNS = ("wall time", "modal analysis (s)", "incl. compile")


def _differences(ref, new, path="", rtol=1e-9):
    if isinstance(ref, dict) and isinstance(new, dict):
        if str(ref.get("statement", "")).startswith("wall time"):  # a check of a measured time
            return []
        if "columns" in ref and "rows" in ref:  # a report table: drop its measured-time columns
            keep = [i for i, c in enumerate(ref["columns"]) if not any(s in c for s in TIMING_COLUMNS)]
            ref, new = ({"columns": d["columns"], "rows": [[r[i] for i in keep] for r in d["rows"]]}
                        | {k: v for k, v in d.items() if k not in ("columns", "rows")} for d in (ref, new))
        out = []
        for k in sorted(set(ref) | set(new)):
            if k in SKIP or k.endswith("_wall_s"):
                continue
            if k not in ref or k not in new:
                out.append(f"{path}/{k}: only in {'new' if k in new else 'reference'}")
                continue
            out += _differences(ref[k], new[k], f"{path}/{k}", rtol)
        return out
    if isinstance(ref, list) and isinstance(new, list):
        if len(ref) != len(new):
            return [f"{path}: length {len(ref)} -> {len(new)}"]
        return [d for i, (a, b) in enumerate(zip(ref, new)) for d in _differences(a, b, f"{path}[{i}]", rtol)]
    if isinstance(ref, bool) or isinstance(new, bool) or not (
            isinstance(ref, (int, float)) and isinstance(new, (int, float))):
        return [] if ref == new else [f"{path}: {ref!r} -> {new!r}"]
    if math.isnan(ref) and math.isnan(new):
        return []
    if math.isclose(ref, new, rel_tol=rtol, abs_tol=1e-300):
        return []
    return [f"{path}: {ref!r} -> {new!r}"]


def run(args, result_file):
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "out"
        subprocess.run([sys.executable, "-m", "vcb_jax", *args, "--out", str(out)], check=True,
                       stdout=subprocess.DEVNULL)
        return json.loads((out / result_file).read_text())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", action="store_true", help="store this run as the reference")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--only", choices=sorted(RUNS), action="append")
    a = ap.parse_args(argv)
    failed = False
    for name, (args, result_file) in RUNS.items():
        if a.only and name not in a.only:
            continue
        new = run(args, result_file)
        ref_path = REFERENCE / name
        if a.save:
            REFERENCE.mkdir(parents=True, exist_ok=True)
            ref_path.write_text(json.dumps(new, indent=1, sort_keys=True) + "\n")
            print(f"{name}: stored")
            continue
        diffs = _differences(json.loads(ref_path.read_text()), new, rtol=a.rtol)
        failed |= bool(diffs)
        print(f"{name}: {'agrees' if not diffs else f'{len(diffs)} differences'}")
        for d in diffs[:50]:
            print("  " + d)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
