"""The driver: plan.json -> Dask tasks -> the pyramid file."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path


class StepFailed(RuntimeError):
    """A step of the build failed: its name and cdp's error."""


def run_step(cdp: str, args: list[str], cwd: str, step: str, *after) -> str:
    """Runs one step (`after` are the results it waits for, unused). Returns its output."""
    extra = ["--step", step]
    done = subprocess.run(
        [cdp, *args, *extra, "--quiet"], cwd=cwd, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise StepFailed(f"step {step} failed (exit {done.returncode}): {done.stderr.strip()}")
    return done.stdout.strip()


def build(plan_path: str | Path, client, cdp: str = "cdp", output: str | None = None,
          retries: int = 2, progress=None) -> str:
    """Runs the steps of `plan_path` on the Dask `client`; returns the merge's output.

    `output` overrides the pyramid file of the plan's arguments (`-o`).
    """
    plan = json.loads(Path(plan_path).read_text())
    args = list(plan["cdp_args"])
    if output is not None:
        args += ["-o", str(output), "--force"]
    cwd = plan["cwd"]
    steps = plan["steps"]
    tiles = [s for s in steps if s.startswith("tile:")]
    opts = dict(pure=False, retries=retries)
    coarse = client.submit(run_step, cdp, args, cwd, "coarse", key="cdp-coarse", **opts)
    parts = [
        client.submit(run_step, cdp, args, cwd, s, coarse, key=f"cdp-{s.replace(':', '-')}", **opts)
        for s in tiles
    ]
    if progress is not None:
        progress(parts)
    merge = client.submit(run_step, cdp, args, cwd, "merge", *parts, key="cdp-merge", **opts)
    return merge.result()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m cdp_dask",
        description="Run a tiled cdp build (cdp build ... --parts DIR --step plan) on Dask.",
    )
    p.add_argument("plan", help="the plan.json that `cdp build ... --step plan` wrote")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, default=2,
                   help="without --scheduler: worker processes of a local cluster (default 2)")
    p.add_argument("--cdp", default="cdp", help="the cdp binary on the workers (default: cdp on PATH)")
    p.add_argument("-o", "--output", help="the pyramid file (default: the plan's -o)")
    p.add_argument("--retries", type=int, default=2, help="retries of a failed task (default 2)")
    a = p.parse_args(argv)
    from dask.distributed import Client, LocalCluster, progress

    if a.scheduler:
        client = Client(a.scheduler)
        cluster = None
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        show = (lambda fs: progress(fs)) if sys.stderr.isatty() else None
        out = build(a.plan, client, cdp=a.cdp, output=a.output, retries=a.retries, progress=show)
        print(out)
        return 0
    except StepFailed as e:
        print(f"cdp_dask: error: {e}", file=sys.stderr)
        return 1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
