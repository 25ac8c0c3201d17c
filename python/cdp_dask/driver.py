"""The driver: plan.json -> Dask tasks -> the pyramid file."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

#: The topic of the events the tasks send to the client (`Worker.log_event`).
TOPIC = "cdp-dask"

#: `cdp build` options the driver sets itself on every step (dropped from the plan's arguments).
OWN_FLAGS = {"-q", "--quiet", "--force", "--json"}
OWN_VALUES = {"-o", "--output", "--threads"}

#: Variables of the worker's environment a step's `cdp` process does not inherit. Dask's nanny
#: sets `MALLOC_TRIM_THRESHOLD_=65536` for its worker's Python heap
#: (`distributed.nanny.pre-spawn-environ`); in `cdp` it makes glibc's malloc hand freed memory
#: back at once and fixes its mmap threshold at 128 KiB, so that every large vector's pages are
#: mapped and faulted in again: the 4097² fractal's merge step took 7× the page faults
#: (161k -> 1.2M), 6× the system time and 1.7× the wall time (BENCHMARKS.md, issue 17).
STEP_ENV_DROPPED = ("MALLOC_TRIM_THRESHOLD_",)


#: Dask settings of the local cluster the driver starts (`--workers N`): its background work
#: (the workers' statistical profiler of their Python threads, which here only wait for `cdp`;
#: the event loops' health ticks; the memory and system monitors) took 0.14 of a core with
#: the cluster idle, 0.02 with these (BENCHMARKS.md, issue 17): time the `cdp` processes
#: beside it lose on a machine whose cores all run steps. A running scheduler's workers keep
#: their own settings (docs/DASK.md).
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


class StepFailed(RuntimeError):
    """A step of the build failed: its name and cdp's error."""


def task_name(step: str) -> str:
    """The Dask name of a step: `coarse`, `tile-K`, `merge`."""
    return step.replace(":", "-")


def step_args(args: list[str]) -> list[str]:
    """The plan's `cdp build` arguments without those the driver sets itself."""
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a in OWN_VALUES:
            skip = True
        elif not (a in OWN_FLAGS or a.startswith(("--output=", "--threads="))
                  or (a.startswith("-o") and a != "-o")):
            out.append(a)
    return out


def _event(**what) -> None:
    """Tells the driver (its `Progress`) what this task does, through the scheduler."""
    try:
        from distributed import get_worker

        get_worker().log_event(TOPIC, {**what, "pid": os.getpid()})
    except ValueError:  # not on a worker
        pass


def worker_threads() -> int:
    """The threads of the worker running this task (the machine's cores off a worker)."""
    try:
        from distributed import get_worker

        return get_worker().state.nthreads
    except ValueError:  # not on a worker
        return os.cpu_count() or 1


def step_env() -> dict[str, str]:
    """The environment of a step's `cdp` process: this process's without `STEP_ENV_DROPPED`."""
    return {k: v for k, v in os.environ.items() if k not in STEP_ENV_DROPPED}


def run_step(cdp: str, args: list[str], cwd: str, step: str, threads: int | None = None) -> dict:
    """Runs one step: `cdp ARGS --step STEP --threads N --quiet` in `cwd`, in `step_env()`.

    `threads` is the step's `--threads` (default: the threads of the worker it runs on, so
    that the steps of a worker together use the cores the worker was given). Returns cdp's
    output and the wall time of its process in seconds (`out`, `seconds`); raises
    `StepFailed` with cdp's error if it fails.
    """
    _event(step=step, state="running")
    threads = threads if threads is not None else worker_threads()
    t = time.perf_counter()
    done = subprocess.run(
        [cdp, *args, "--step", step, "--threads", str(threads), "--quiet"],
        cwd=cwd, env=step_env(), capture_output=True, text=True
    )
    seconds = time.perf_counter() - t
    if done.returncode != 0:
        error = f"step {step} failed (exit {done.returncode}): {done.stderr.strip()}"
        _event(step=step, state="failed", error=error)
        raise StepFailed(error)
    return {"out": done.stdout.strip(), "seconds": seconds}


class Progress:
    """Prints the build's progress on stderr: each step running (and where), done, failed.

    `event` takes the tasks' events (`Client.subscribe_topic(TOPIC, progress.event)`),
    `finished` the results the driver has fetched.
    """

    def __init__(self, total: int, out=sys.stderr):
        self.total, self.done, self.out = total, 0, out
        self.attempts: dict[str, int] = {}
        self.cdp_seconds = 0.0
        # The tasks' events arrive on the client's event loop thread, the results on the
        # driver's: one line at a time (print writes a line and its end apart, and two
        # threads' lines ran together: "… done (cdp 0.38 s)cdp_dask: running …").
        self.lock = threading.Lock()

    def say(self, msg: str) -> None:
        with self.lock:
            self.out.write(f"cdp_dask: {msg}\n")
            self.out.flush()

    def event(self, event) -> None:
        """A `log_event` of a task: (time, {"step", "state", "pid"[, "error"]})."""
        _, e = event
        name = task_name(e["step"])
        if e["state"] == "failed":
            self.say(f"{name} failed (attempt {self.attempts.get(name, 1)}): {e['error']}")
            return
        n = self.attempts[name] = self.attempts.get(name, 0) + 1
        again = f", attempt {n}" if n > 1 else ""
        self.say(f"running {name} (worker pid {e['pid']}{again})")

    def finished(self, name: str, seconds: float) -> None:
        """Task `name` succeeded; its cdp process ran `seconds`."""
        self.done += 1
        self.cdp_seconds += seconds
        self.say(f"[{self.done}/{self.total}] {name} done (cdp {seconds:.2f} s)")


def largest_first(sizes: list[int]) -> list[int]:
    """The indices of `sizes`, largest first (ties in order)."""
    return sorted(range(len(sizes)), key=lambda i: -sizes[i])


def placement(client) -> tuple[list[str] | None, int | None]:
    """Where a step that runs alone goes: the workers of the host with the most worker
    threads (ties: the first host by name), and those threads together as its `--threads`.

    Nothing else runs while it does, so the threads the cluster has on that host are free;
    `(None, None)` (any worker, its own threads) when the scheduler knows no worker yet. If
    those workers are lost the task may run elsewhere (`allow_other_workers`), with the same
    result: a step's output does not depend on its threads.
    """
    hosts: dict[str, tuple[list[str], int]] = {}
    for addr, w in client.scheduler_info()["workers"].items():
        addrs, n = hosts.get(w["host"], ([], 0))
        hosts[w["host"]] = ([*addrs, addr], n + w["nthreads"])
    if not hosts:
        return None, None
    host = max(sorted(hosts), key=lambda h: hosts[h][1])
    addrs, n = hosts[host]
    return sorted(addrs), n


def build(plan_path: str | Path, client, cdp: str = "cdp", output: str | None = None,
          force: bool = False, retries: int = 2, progress: Progress | None = None) -> str:
    """Runs the steps of `plan_path` on the Dask `client`; returns the merge's output.

    `output` overrides the pyramid file of the plan (its `-o`). An existing pyramid file is
    an error before any task runs, unless `force` (or the plan's `--force`); the merge task
    then replaces it, so that a merge retried after its rename does not fail. Raises
    `StepFailed` naming the first task that failed; no pyramid file is written then.
    """
    plan = json.loads(Path(plan_path).read_text())
    cwd = plan["cwd"]
    out = Path(cwd, output if output is not None else plan["output"])
    if out.exists() and not (force or plan.get("force")):
        raise StepFailed(f"{out} already exists (use --force to replace it)")
    args = step_args(plan["cdp_args"])
    # Unique keys: two builds on one scheduler do not share tasks; the dashboard groups
    # them by name (coarse, tile, merge).
    run = uuid.uuid4().hex[:8]
    from distributed import as_completed

    def phase(steps: list[str], extra: tuple = (), alone: bool = False,
              sizes: list[int] | None = None) -> list[dict]:
        """Runs `steps` as tasks at once and waits for them all; their results in order.

        With `sizes` (the steps' points) the steps are submitted largest first, each with its
        size as its Dask `priority`, so that the workers take the largest ones first and the
        phase ends on small ones (longest processing time first: the workers finish close
        together instead of one finishing a large tile alone).

        The steps hand their parts on through files, not through Dask: no task depends on
        another's result, and each result is fetched and released as soon as it is done, so
        that a lost worker costs only the task it ran (Dask recomputes every wanted result
        that lived in a lost worker's memory). A step that runs `alone` (the coarse levels,
        the merge: nothing else runs beside them) goes to the host with the most worker
        threads and uses them all (`placement`); the others use their worker's threads.
        """
        order = largest_first(sizes) if sizes is not None else range(len(steps))
        names = {f"{task_name(steps[i])}-{run}": task_name(steps[i]) for i in order}
        workers, threads = placement(client) if alone else (None, None)
        where = {"workers": workers, "allow_other_workers": True} if workers else {}
        pending = {
            key: client.submit(run_step, cdp, [*args, *extra], cwd, steps[i], threads, key=key,
                               pure=False, retries=retries,
                               priority=sizes[i] if sizes is not None else 0, **where)
            for key, i in zip(names, order)
        }
        results = {}
        try:
            for f in as_completed(list(pending.values())):
                name = names[f.key]
                pending.pop(f.key)
                if f.status != "finished":
                    e = f.exception()
                    detail = str(e) if isinstance(e, StepFailed) else f"{type(e).__name__}: {e}"
                    raise StepFailed(f"{name} failed: {detail}")
                results[name] = f.result()
                f.release()
                if progress is not None:
                    progress.finished(name, results[name]["seconds"])
            return [results[task_name(s)] for s in steps]
        finally:
            client.cancel(list(pending.values()))

    if progress is not None:
        client.subscribe_topic(TOPIC, progress.event)
    try:
        phase(["coarse"], alone=True)
        tiles = [s for s in plan["steps"] if s.startswith("tile:")]
        phase(tiles, sizes=[plan["tiles"][int(s[len("tile:"):])]["points"] for s in tiles])
        return phase(["merge"], ("-o", str(out), "--force"), alone=True)[0]["out"]
    finally:
        if progress is not None:
            client.unsubscribe_topic(TOPIC)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m cdp_dask",
        description="Run a tiled cdp build (cdp build ... --parts DIR --step plan) on Dask.",
    )
    p.add_argument("plan", help="the plan.json that `cdp build ... --step plan` wrote")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:8786)")
    where.add_argument("--scheduler-file", metavar="FILE",
                       help="the file a running scheduler wrote (`dask scheduler --scheduler-file`)")
    p.add_argument("--workers", type=int, default=2,
                   help="without a scheduler: worker processes of a local cluster (default 2)")
    p.add_argument("--cdp", default="cdp", help="the cdp binary on the workers (default: cdp on PATH)")
    p.add_argument("-o", "--output", help="the pyramid file (default: the plan's -o)")
    p.add_argument("--force", action="store_true", help="replace an existing pyramid file")
    p.add_argument("--retries", type=int, default=2, help="retries of a failed task (default 2)")
    p.add_argument("--dashboard", default=":0",
                   help="without a scheduler: the local cluster's dashboard address "
                        "(default :0, a free port)")
    a = p.parse_args(argv)
    import dask
    from dask.distributed import Client, LocalCluster

    if a.scheduler or a.scheduler_file:
        client = Client(a.scheduler, scheduler_file=a.scheduler_file)
        cluster = None
    else:
        # The scheduler, the nannies and the workers take the settings as they start.
        with dask.config.set(LOCAL_CLUSTER_CONFIG):
            cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=a.dashboard)
            client = Client(cluster)
    try:
        if cluster is None:
            client.wait_for_workers(1)
        plan = json.loads(Path(a.plan).read_text())
        total = len(plan["steps"])
        progress = Progress(total)
        workers = len(client.scheduler_info()["workers"])
        progress.say(f"{total} tasks (coarse, {total - 2} tiles, merge) on {workers} worker(s)")
        progress.say(f"dashboard: {client.dashboard_link}")
        t = time.perf_counter()
        out = build(a.plan, client, cdp=a.cdp, output=a.output, force=a.force,
                    retries=a.retries, progress=progress)
        progress.say(f"{total} tasks done in {time.perf_counter() - t:.2f} s, "
                     f"their cdp processes {progress.cdp_seconds:.2f} s in all")
        print(out)
        return 0
    except (StepFailed, OSError, ValueError) as e:  # a plan unreadable or not JSON too
        print(f"cdp_dask: error: {e}", file=sys.stderr)
        return 1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
