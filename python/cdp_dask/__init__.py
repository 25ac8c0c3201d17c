"""Run the steps of a tiled cdp build on Dask (dask.distributed).

`cdp build INPUT [OPTIONS] --tile-size N --parts DIR --step plan` writes DIR/plan.json: the
build's arguments, the tiles and the steps (coarse, tile:0 .. tile:K-1, merge). This driver
submits one task per step to a Dask cluster (named coarse, tile-K, merge in the dashboard),
each running the `cdp` binary on the shared parts directory: the coarse levels first, then
every tile (in parallel, on any worker), then the merge, which writes the pyramid file
atomically -- only once every tile task has succeeded. A step run again rewrites its own
part file whole (a temporary file of its own, renamed), so Dask's retries and the rerun of
a lost worker's task are safe. Progress goes to stderr. See docs/DASK.md.
"""

from .driver import Progress, StepFailed, build, main

__all__ = ["Progress", "StepFailed", "build", "main"]
