"""Wall time, peak memory per process and output size of ``hydrobs reproduce``.

Runs ``hydrobs reproduce <chapter> [--quick] --jobs N`` in a subprocess for each N given, and
prints one JSON document: per N the wall time [s], the exit code, the size of the output folder
[MB] and, from each chapter's ``manifest.json``, every job's wall time and peak resident memory
(the worker's ``VmHWM`` during that job) and the largest of them.

    python bench/bench_reproduce.py --quick --jobs 1 2            # all chapters, quick
    python bench/bench_reproduce.py ch3 --jobs 2 --out /tmp/full   # full chapter 3
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _size_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("chapter", nargs="?", default="all")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "hydrobs-bench-reproduce")
    args = ap.parse_args(argv)
    report = {"chapter": args.chapter, "quick": args.quick, "runs": {}}
    for n in args.jobs:
        out = args.out / f"jobs{n}"
        cmd = [sys.executable, "-m", "hydrobs", "reproduce", args.chapter, "--out", str(out),
               "--jobs", str(n), "--no-progress", "--force"] + (["--quick"] if args.quick else [])
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True).returncode
        wall = time.perf_counter() - t0
        jobs = {}
        for man in sorted(out.glob("*/manifest.json")):
            doc = json.loads(man.read_text())
            for k, v in doc["jobs"].items():
                jobs[f"{doc['chapter']}:{k}"] = {"wall_s": v["wall_s"],
                                                 "peak_rss_mb": v["peak_rss_mb"]}
        rss = [v["peak_rss_mb"] for v in jobs.values() if v["peak_rss_mb"] is not None]
        report["runs"][str(n)] = {
            "wall_s": round(wall, 1), "exit_code": rc, "out_mb": round(_size_mb(out), 1),
            "max_job_peak_rss_mb": max(rss) if rss else None,
            "job_wall_sum_s": round(sum(v["wall_s"] for v in jobs.values()), 1),
            "jobs": jobs}
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
