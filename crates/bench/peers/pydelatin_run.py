#!/usr/bin/env python3
"""pydelatin (Garland-Heckbert greedy insertion, a wrapper of fogleman/hmm) as a peer of
`cdp-bench`.

    python pydelatin_run.py RAW_F32 WIDTH HEIGHT MAX_ERROR [MAX_ERROR ...]
                            [--dump-vertices OUT.json]

RAW_F32 is a headerless little-endian float32 grid of WIDTH x HEIGHT cells, row-major, row 0
north (as `cdp-bench` writes it). For each MAX_ERROR, in the order given, a fresh child process
(this script with the hidden `--one` flag) loads the grid, builds
`pydelatin.Delatin(grid, max_error=MAX_ERROR)` and prints one JSON line:

    {"peer": "pydelatin", "max_error_asked": e, "seconds": s, "vertices": n,
     "triangles": m, "max_error": delatin.error, "peak_rss_mib": p,
     "baseline_rss_mib": b, "width": W, "height": H}

`seconds` times only the Delatin construction (which copies the grid in and runs the greedy
insertion), not the load. `peak_rss_mib` is the peak resident set size of the whole child
process (`ru_maxrss`) at its end, after the vertices and triangles were fetched;
`baseline_rss_mib` is the same peak right after the interpreter, numpy and pydelatin were
loaded and the grid was read, before Delatin.

`--dump-vertices OUT.json` also writes the mesh with pydelatin's bottom-up y converted to our
north-up rows (`row = HEIGHT - 1 - y`): `{"width", "height", "max_error_asked",
"vertices": [[col, row, z], ...], "triangles": [[i, j, k], ...]}`. The conversion mirrors the
mesh, so the triangles' orientation is reversed too. With several MAX_ERRORs the path must
contain `{e}`, replaced by each MAX_ERROR.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def rss_peak_mib() -> float:
    # Linux: ru_maxrss is in KiB.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description="Run pydelatin on a raw float32 grid, one fresh process per max error."
    )
    p.add_argument("raw", help="headerless little-endian float32 grid, row 0 north")
    p.add_argument("width", type=int)
    p.add_argument("height", type=int)
    p.add_argument("max_errors", nargs="+", type=float, metavar="MAX_ERROR")
    p.add_argument(
        "--dump-vertices",
        metavar="OUT.json",
        help="write the mesh as (col, row, z) vertices and triangles; "
        "'{e}' in the path is replaced by the max error",
    )
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.width <= 0 or a.height <= 0:
        p.error("WIDTH and HEIGHT must be positive")
    if any(not (e >= 0) for e in a.max_errors):
        p.error("MAX_ERROR must be >= 0")
    if a.one and len(a.max_errors) != 1:
        p.error("--one takes exactly one MAX_ERROR")
    if a.dump_vertices and len(a.max_errors) > 1 and "{e}" not in a.dump_vertices:
        p.error("with several MAX_ERRORs, --dump-vertices needs '{e}' in the path")
    expected = a.width * a.height * 4
    size = os.path.getsize(a.raw)
    if size != expected:
        p.error(f"{a.raw} has {size} bytes, not {a.width} x {a.height} x 4 = {expected}")
    return a


def dump_path(template: str, e: float) -> str:
    return template.replace("{e}", repr(e))


def one(a: argparse.Namespace) -> dict:
    import numpy as np
    import pydelatin

    e = a.max_errors[0]
    grid = np.fromfile(a.raw, dtype="<f4").reshape(a.height, a.width)
    baseline = rss_peak_mib()

    t0 = time.perf_counter()
    tin = pydelatin.Delatin(grid, max_error=e)
    seconds = time.perf_counter() - t0

    vertices = tin.vertices
    triangles = tin.triangles
    out = {
        "peer": "pydelatin",
        "max_error_asked": e,
        "seconds": seconds,
        "vertices": int(vertices.shape[0]),
        "triangles": int(triangles.shape[0]),
        "max_error": float(tin.error),
        "peak_rss_mib": rss_peak_mib(),
        "baseline_rss_mib": baseline,
        "width": a.width,
        "height": a.height,
    }
    if a.dump_vertices:
        verts = [
            [int(round(x)), a.height - 1 - int(round(y)), float(z)]
            for x, y, z in vertices.tolist()
        ]
        with open(dump_path(a.dump_vertices, e), "w") as f:
            json.dump(
                {
                    "width": a.width,
                    "height": a.height,
                    "max_error_asked": e,
                    "vertices": verts,
                    "triangles": triangles.tolist(),
                },
                f,
            )
    return out


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    if a.one:
        print(json.dumps(one(a)), flush=True)
        return 0
    script = os.path.abspath(__file__)
    for e in a.max_errors:
        cmd = [sys.executable, script, "--one", a.raw, str(a.width), str(a.height), repr(e)]
        if a.dump_vertices:
            cmd += ["--dump-vertices", dump_path(a.dump_vertices, e)]
        r = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
        if r.returncode != 0:
            print(f"pydelatin_run: max error {e}: child exited with {r.returncode}", file=sys.stderr)
            return 1
        sys.stdout.write(r.stdout)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
