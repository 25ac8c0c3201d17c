#!/usr/bin/env python3
"""Same-run timings of `cdp build data/jacksboro.tif` (default levels, and with
data/jacksboro-streams.geojson) for two binaries in turn, and pydelatin's finest level (ε 0.84,
0.1 % of the z range) on the same grid: medians of N rounds, wall and CPU time, each a fresh
process (BENCHMARKS.md, issue 11, branch jacks).

    python3 scripts/jacksboro-pair.py N OLD_CDP NEW_CDP

Needs .venv (scripts/setup-python.sh) and writes /tmp/jacks/ (the raw float32 grid and the
files built)."""
import json, os, resource, statistics, subprocess, sys, time
N = int(sys.argv[1]) if len(sys.argv) > 1 else 5
bins = sys.argv[2:] or ["/tmp/jacks/cdp-base", "/tmp/jacks/cdp-new"]
os.makedirs("/tmp/jacks", exist_ok=True)
RAW = "/tmp/jacks/jacksboro.f32"
repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
cases = {"plain": [], "streams": ["--breaklines", f"{repo}/data/jacksboro-streams.geojson"]}
t = {(b, c): [] for b in bins for c in cases}
cpu = {(b, c): [] for b in bins for c in cases}
py = []
# The grid as raw float32, row 0 north (as cdp-bench's peers::jacksboro_raw writes it).
subprocess.run([f"{repo}/.venv/bin/python", "-c", "import sys, numpy as np; from PIL import Image; "
                "np.array(Image.open(sys.argv[1])).astype('<f4').tofile(sys.argv[2])",
                f"{repo}/data/jacksboro.tif", RAW], check=True)
for r in range(N):
    for c, extra in cases.items():
        for b in bins:
            s = time.perf_counter()
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([b, "build", f"{repo}/data/jacksboro.tif", "--force", "-q", "-o", f"/tmp/jacks/bench-{c}.cdp", *extra],
                           check=True, stdout=subprocess.DEVNULL)
            t[(b, c)].append(time.perf_counter() - s)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu[(b, c)].append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    out = subprocess.run([f"{repo}/.venv/bin/python", f"{repo}/crates/bench/peers/pydelatin_run.py",
                          RAW, "403", "344", "0.84"], check=True, capture_output=True, text=True).stdout
    py.append(json.loads(out.splitlines()[-1])["seconds"])
med = {k: statistics.median(v) for k, v in t.items()}
pm = statistics.median(py)
print(f"pydelatin finest (0.84): median {pm:.3f} s, runs {[round(x,3) for x in py]}")
for (b, c), v in t.items():
    print(f"{b} {c}: median {med[(b,c)]:.3f} s (/ pydelatin {med[(b,c)]/pm:.2f}), runs {[round(x,3) for x in v]}")
for (b, c), v in cpu.items():
    print(f"{b} {c}: CPU (user+sys) median {statistics.median(v):.3f} s, runs {[round(x,3) for x in v]}")
for c in cases:
    if len(bins) == 2:
        print(f"{c}: CPU new / base {statistics.median(cpu[(bins[1], c)]) / statistics.median(cpu[(bins[0], c)]):.3f}")
        print(f"{c}: new / base {med[(bins[1], c)] / med[(bins[0], c)]:.3f}")
