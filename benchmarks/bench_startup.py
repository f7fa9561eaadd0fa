"""Wall time of the main job from a fresh process, without and with the compilation cache.

Runs ``vcb identify --preset jiubao`` (figures included) ``--runs`` times (default 2), each in a
fresh Python process, against one empty persistent compilation cache folder
(``VCB_COMPILE_CACHE_DIR``, ``vcb_jax.compile_cache``): the first run compiles and fills the
cache, the later ones load from it. Each time is the wall clock of the whole process
(interpreter start, imports, compilation, crossing, identification, figures, files), with the
process's user + system CPU seconds beside it; on a shared machine the wall time is inflated by
the other processes (the load average is recorded before and after each run) while the CPU
time is not.

    python benchmarks/bench_startup.py [--runs 2] [--preset jiubao] [--out benchmarks/results]

Writes startup.json (every number and the settings) to --out and prints first and later runs
side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import machine  # noqa: E402


def run_once(preset: str, cache: pathlib.Path, out: pathlib.Path) -> dict:
    """One fresh ``vcb identify --preset PRESET`` process: wall s, CPU s, load averages, the
    command's own timings and the cache's entry count after it."""
    env = {**os.environ, "VCB_COMPILE_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    env.pop("VCB_NO_COMPILE_CACHE", None)
    cmd = [sys.executable, "-m", "vcb_jax", "identify", "--preset", preset, "--out", str(out)]
    load0 = os.getloadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"bench_startup: {' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    timings = json.loads((out / "identify.json").read_text()).get("timings_s", {})
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "load_average": {"start": load0, "end": os.getloadavg()}, "command_timings_s": timings,
            "cache_entries": sum(1 for _ in cache.iterdir())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2, help="fresh processes, the first with an empty cache (>= 2)")
    ap.add_argument("--preset", default="jiubao")
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.runs < 2:
        print(f"bench_startup: --runs = {args.runs} is out of range; allowed: >= 2", file=sys.stderr)
        return 2
    import jax

    jax.config.update("jax_enable_x64", True)
    with tempfile.TemporaryDirectory(prefix="vcb-bench-startup-") as tmp:
        cache, out = pathlib.Path(tmp) / "cache", pathlib.Path(tmp) / "out"
        cache.mkdir()
        runs = []
        for i in range(args.runs):
            print(f"bench_startup: run {i + 1} of {args.runs} ({'empty' if i == 0 else 'filled'} cache) ...",
                  file=sys.stderr, flush=True)
            runs.append(run_once(args.preset, cache, out))
            if runs[-1]["cache_entries"] == 0:
                raise SystemExit("bench_startup: the compilation cache stayed empty (see the command's warnings)")
    res = {"machine": machine(), "command": f"vcb identify --preset {args.preset} (figures included)",
           "cache": "one empty VCB_COMPILE_CACHE_DIR, filled by the first run", "runs": runs,
           "first_wall_s": runs[0]["wall_s"], "second_wall_s": runs[1]["wall_s"],
           "target_second_wall_s": 3.5}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "startup.json"
    path.write_text(json.dumps(res, indent=2))
    print(f"{'run':>4} {'cache':>7} {'wall s':>7} {'cpu s':>6} {'load start/end':>15}  command's own timings (s)")
    for i, r in enumerate(runs):
        la = r["load_average"]
        own = ", ".join(f"{k[:-2]} {v:.1f}" for k, v in r["command_timings_s"].items())
        print(f"{i + 1:>4} {'empty' if i == 0 else 'filled':>7} {r['wall_s']:>7.2f} {r['cpu_s']:>6.2f} "
              f"{la['start'][0]:>7.2f}/{la['end'][0]:<6.2f}  {own}")
    print(f"first {runs[0]['wall_s']:.2f} s, second {runs[1]['wall_s']:.2f} s (target <= 3.5 s on a quiet "
          f"2-core machine) on {res['machine']['cores']} cores; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
