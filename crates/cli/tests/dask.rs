//! The Dask driver (`python -m cdp_dask`, python/cdp_dask): the steps of a tiled build run as
//! tasks of a real `LocalCluster` of two worker processes give the file of `cdp build`, also
//! when a worker is killed in the middle of a tile; a step run again or twice at once rewrites
//! its part whole; a failed step is named and publishes nothing.
mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A test-only stand-in for `cdp` on the workers (the driver's `--cdp`): it appends
/// `STEP WORKER_PID` to $HOOK_DIR/log and `STEP THREADS` (its `--threads`) to
/// $HOOK_DIR/threads for every step (the worker process is the script's parent), and
/// `STEP OWN WORKER'S` to $HOOK_DIR/malloc: the MALLOC_TRIM_THRESHOLD_ of its own environment
/// and of its worker's (`-` where unset), then runs
/// the real cdp ($CDP_REAL), except for the step $HOOK_STEP, where
/// $HOOK_ACTION is
/// - `hold`: on the first attempt, run the real cdp in the background, write the worker's pid
///   to $HOOK_DIR/worker and keep the task running until that worker process is gone (the
///   test kills it), then wait for cdp and write $HOOK_DIR/orphan-done;
/// - `kill-after`: on the first attempt, run the real cdp, then kill the worker (SIGKILL), as
///   a machine lost after the step's output was written but before Dask heard of it;
/// - anything else: nothing more.
const HOOK: &str = r#"#!/bin/sh
step=""; threads=""; prev=""
for a in "$@"; do
  [ "$prev" = "--step" ] && step="$a"; [ "$prev" = "--threads" ] && threads="$a"; prev="$a"
done
echo "$step $PPID" >> "$HOOK_DIR/log"
echo "$step $threads" >> "$HOOK_DIR/threads"
worker=$(tr '\0' '\n' < "/proc/$PPID/environ" | sed -n 's/^MALLOC_TRIM_THRESHOLD_=//p')
echo "$step ${MALLOC_TRIM_THRESHOLD_:--} ${worker:--}" >> "$HOOK_DIR/malloc"
if [ "$step" = "$HOOK_STEP" ]; then
  case "$HOOK_ACTION" in
    hold) if mkdir "$HOOK_DIR/first" 2>/dev/null; then
        "$CDP_REAL" "$@" & child=$!
        echo "$PPID" > "$HOOK_DIR/worker.tmp" && mv "$HOOK_DIR/worker.tmp" "$HOOK_DIR/worker"
        while kill -0 "$PPID" 2>/dev/null; do sleep 0.05; done
        wait "$child"; echo done > "$HOOK_DIR/orphan-done"; exit 1
      fi;;
    kill-after) if mkdir "$HOOK_DIR/first" 2>/dev/null; then
        "$CDP_REAL" "$@"; kill -9 "$PPID"; exit 1
      fi;;
  esac
fi
exec "$CDP_REAL" "$@"
"#;

/// What the hook does (see [`HOOK`]): the step and the action.
struct Hook<'a> {
    dir: &'a Path,
    step: &'a str,
    action: &'a str,
}

impl Hook<'_> {
    /// The steps the workers ran, in order, with the pid of the worker that ran each.
    fn log(&self) -> Vec<(String, u32)> {
        std::fs::read_to_string(self.dir.join("log"))
            .unwrap_or_default()
            .lines()
            .map(|l| {
                let (step, pid) = l.split_once(' ').unwrap();
                (step.to_owned(), pid.parse().unwrap())
            })
            .collect()
    }

    /// The pids of the workers that ran `step`, in order.
    fn runs(&self, step: &str) -> Vec<u32> {
        let log = self.log().into_iter();
        log.filter(|l| l.0 == step).map(|l| l.1).collect()
    }
}

/// A build of [`planned`] in a directory of its own, through the hook doing `action` at `step`.
struct Hooked {
    dir: tempfile::TempDir,
    hook_dir: PathBuf,
    direct: PathBuf,
    merged: PathBuf,
    step: String,
    action: &'static str,
}

impl Hooked {
    fn new(step: &str, action: &'static str) -> Hooked {
        let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
        let (_, direct) = planned(dir.path());
        let merged = dir.path().join("dask.cdp");
        Hooked {
            hook_dir: dir.path().join("hook"),
            dir,
            direct,
            merged,
            step: step.to_owned(),
            action,
        }
    }

    fn hook(&self) -> Hook<'_> {
        Hook {
            dir: self.hook_dir.as_path(),
            step: &self.step,
            action: self.action,
        }
    }

    /// Starts the driver on two workers.
    fn spawn(&self) -> std::process::Child {
        let plan = self.dir.path().join("parts/plan.json");
        spawn_driver(&plan, &self.merged, "2", Some(&self.hook()), &[])
    }
}

/// The output of the driver `child` and its stderr.
fn finish(child: std::process::Child) -> (std::process::Output, String) {
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, err)
}

/// The repo's Python packages (`cdp_dask`), for `PYTHONPATH`.
fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python")
}

/// Starts `python -m cdp_dask PLAN --workers N -o OUT [extra]` (through `hook` if given).
fn spawn_driver(
    plan: &Path,
    out: &Path,
    workers: &str,
    hook: Option<&Hook>,
    extra: &[&str],
) -> std::process::Child {
    let mut c = Command::new(venv_python());
    c.args(["-m", "cdp_dask", s(plan), "--workers", workers])
        .args(["-o", s(out)])
        .args(extra)
        .env("PYTHONPATH", python_dir())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    match hook {
        None => c.args(["--cdp", env!("CARGO_BIN_EXE_cdp")]),
        Some(h) => {
            std::fs::create_dir_all(h.dir).unwrap();
            let script = h.dir.join("cdp-hook.sh");
            std::fs::write(&script, HOOK).unwrap();
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
            c.arg("--cdp")
                .arg(script)
                .env("CDP_REAL", env!("CARGO_BIN_EXE_cdp"))
                .env("HOOK_DIR", h.dir)
                .env("HOOK_STEP", h.step)
                .env("HOOK_ACTION", h.action)
        }
    };
    c.spawn().unwrap()
}

fn driver(plan: &Path, out: &Path, workers: &str) -> std::process::Output {
    spawn_driver(plan, out, workers, None, &[])
        .wait_with_output()
        .unwrap()
}

/// Waits up to a minute for `path` to exist.
fn wait_for(path: &Path) {
    let start = Instant::now();
    while !path.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{} did not appear",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The arguments of [`planned`]'s build: jacksboro with its streams in tiles of 100², the
/// files relative to the directory it runs in.
const RELATIVE: [&str; 6] = [
    "build",
    "jacksboro.tif",
    "--breaklines",
    "jacksboro-streams.geojson",
    "--tile-size",
    "100",
];

/// A plan of [`RELATIVE`] (16 tiles; with `--quiet -o planned.cdp`, which the driver's
/// `-o` replaces), run from `dir` with the input and breaklines copied there, and the direct
/// build's file.
fn planned(dir: &Path) -> (PathBuf, PathBuf) {
    for f in ["jacksboro.tif", "jacksboro-streams.geojson"] {
        std::fs::copy(data(f), dir.join(f)).unwrap();
    }
    let base = RELATIVE;
    let parts = dir.join("parts");
    let mut plan_args = base.to_vec();
    // --quiet and -o in the plan too: the driver sets its own on every step.
    plan_args.extend(["--parts", s(&parts), "--step", "plan", "--quiet"]);
    plan_args.extend(["-o", "planned.cdp"]);
    ok(&run(Some(dir), &plan_args, None));
    let mut direct_args = base.to_vec();
    direct_args.extend(["-o", "direct.cdp"]);
    ok(&run(Some(dir), &direct_args, None));
    (parts.join("plan.json"), dir.join("direct.cdp"))
}

#[test]
fn a_tiled_build_on_a_dask_local_cluster_gives_the_file_of_cdp_build() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let parts = dir.path().join("parts");
    let base = jacksboro_streams_tiled();
    build_with(&base, &["--parts", s(&parts), "--step", "plan"]);
    let plan = parts.join("plan.json");
    let merged = dir.path().join("dask.cdp");
    let hook = Hook {
        dir: &dir.path().join("hook"),
        step: "",
        action: "",
    };
    let (out, err) = finish(spawn_driver(&plan, &merged, "2", Some(&hook), &[]));
    assert!(out.status.success(), "{err}");
    ok(&cdp(&["validate", s(&merged)]));
    let direct = dir.path().join("direct.cdp");
    build_with(&base, &["-o", s(&direct)]);
    assert_same_levels(&merged, &direct, 6);
    // Each tile step on its worker's one thread, the coarse step and the merge (alone) on
    // the threads of both workers of the host.
    let threads = std::fs::read_to_string(hook.dir.join("threads")).unwrap();
    let mut steps: Vec<&str> = threads.lines().collect();
    steps.sort_unstable();
    let mut expected = vec!["coarse 2".to_owned(), "merge 2".to_owned()];
    expected.extend((0..16).map(|k| format!("tile:{k} 1")));
    expected.sort_unstable();
    assert_eq!(steps, expected);
    // The workers have the malloc setting Dask's nanny gives them; the steps' cdp processes
    // do not (it costs the merge 7× its page faults).
    let malloc = std::fs::read_to_string(hook.dir.join("malloc")).unwrap();
    assert_eq!(malloc.lines().count(), 18, "{malloc}");
    for line in malloc.lines() {
        assert!(line.ends_with(" - 65536"), "{malloc}");
    }
    // The progress on the terminal: the dashboard, every task running and done by name.
    assert!(err.contains("dashboard: http://"), "{err}");
    assert!(err.contains("18 tasks (coarse, 16 tiles, merge)"), "{err}");
    for k in 0..16 {
        assert!(err.contains(&format!("running tile-{k} ")), "{err}");
    }
    assert!(err.contains("] coarse done"), "{err}");
    assert!(err.contains("[18/18] merge done"), "{err}");

    // An existing pyramid file: refused before any task runs, unless --force.
    let before = std::fs::read(&merged).unwrap();
    let out = driver(&plan, &merged, "2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("already exists (use --force"), "{err}");
    assert!(!err.contains("running coarse"), "{err}");
    assert_eq!(std::fs::read(&merged).unwrap(), before);

    // A step that cannot run (the coarse part's path a directory): a clear error naming the
    // step, and no pyramid file.
    let failing = dir.path().join("failing.cdp");
    std::fs::remove_file(parts.join("coarse.part")).unwrap();
    std::fs::create_dir(parts.join("coarse.part")).unwrap();
    let out = driver(&plan, &failing, "2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("error: coarse failed: step coarse failed"),
        "{err}"
    );
    assert!(!failing.exists());
}

/// The tiles of the plan `plan` (plan.json) by their points, most first (ties by tile
/// number), and their points.
fn largest_first(plan: &Path) -> (Vec<usize>, Vec<u64>) {
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plan).unwrap()).unwrap();
    let points: Vec<u64> = plan["tiles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["points"].as_u64().unwrap())
        .collect();
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(points[k]));
    (order, points)
}

/// The tile tasks are submitted largest first (their points in plan.json), each with its
/// size as its priority: on one worker the tile steps run in that order (ties by tile number),
/// which is not the plan's, and the pyramid is still the file of `cdp build`.
#[test]
fn the_tiles_run_largest_first() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let (plan_path, direct) = planned(dir.path());
    let (largest_first, points) = largest_first(&plan_path);
    assert_ne!(
        largest_first,
        (0..points.len()).collect::<Vec<_>>(),
        "the plan's own order is not largest first: {points:?}"
    );
    let hook = Hook {
        dir: &dir.path().join("hook"),
        step: "",
        action: "",
    };
    let merged = dir.path().join("dask.cdp");
    let (out, err) = finish(spawn_driver(&plan_path, &merged, "1", Some(&hook), &[]));
    assert!(out.status.success(), "{err}");
    let ran: Vec<usize> = hook
        .log()
        .iter()
        .filter_map(|(step, _)| step.strip_prefix("tile:")?.parse().ok())
        .collect();
    assert_eq!(ran, largest_first, "tiles' points {points:?}");
    assert_same_levels(&merged, &direct, 6);
}

/// Every step writes a temporary file of its own and renames it: a step run again rewrites
/// its part with the same bytes, two attempts at once both succeed with a whole part, and
/// what a killed attempt left behind (its temporary file) changes nothing.
#[test]
fn a_step_run_again_or_twice_at_once_rewrites_its_part_whole() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let (plan, direct) = planned(dir.path());
    let parts = plan.parent().unwrap();
    let step = |step: &str, out: &str| {
        let mut args = RELATIVE.to_vec();
        args.extend(["--parts", s(parts), "--quiet", "--step", step, "-o", out]);
        let mut c = Command::new(env!("CARGO_BIN_EXE_cdp"));
        c.args(&args)
            .current_dir(dir.path())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        c
    };
    let done = |c: &mut Command| ok(&c.output().unwrap());
    done(&mut step("coarse", "x.cdp"));
    let coarse = std::fs::read(parts.join("coarse.part")).unwrap();
    done(&mut step("coarse", "x.cdp"));
    assert_eq!(std::fs::read(parts.join("coarse.part")).unwrap(), coarse);

    // The leftovers of a killed attempt: a half-written temporary file of tile 3.
    let stale = parts.join(".tile-3.part.tmp-1-2-3");
    std::fs::write(&stale, &coarse[..coarse.len() / 2]).unwrap();
    for k in 0..16 {
        done(&mut step(&format!("tile:{k}"), "x.cdp"));
    }
    let tile3 = std::fs::read(parts.join("tile-3.part")).unwrap();
    // Two attempts of tile 3 at once (a retried task whose first attempt still runs).
    let (mut a, mut b) = (step("tile:3", "x.cdp"), step("tile:3", "x.cdp"));
    let (a, b) = (a.spawn().unwrap(), b.spawn().unwrap());
    for c in [a, b] {
        ok(&c.wait_with_output().unwrap());
    }
    assert_eq!(std::fs::read(parts.join("tile-3.part")).unwrap(), tile3);
    let names: Vec<String> = std::fs::read_dir(parts)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert_eq!(
        names,
        [".tile-3.part.tmp-1-2-3"],
        "only the planted leftover"
    );

    // The merge, run again over its own output with --force, writes the same pyramid.
    done(&mut step("merge", "merged.cdp"));
    done(step("merge", "merged.cdp").arg("--force"));
    assert_same_levels(&dir.path().join("merged.cdp"), &direct, 6);
}

/// The merge's worker is lost after the merge renamed its pyramid file into place but before
/// Dask heard of it: Dask runs the merge again on the other worker, which replaces the file
/// (the driver checked for an existing one before the first task and runs the merge with
/// --force), and the build succeeds with the file of `cdp build`. No other step runs again
/// (the steps hand their parts on through files, not through the lost worker's memory).
#[test]
fn a_merge_run_again_after_it_published_succeeds() {
    let build = Hooked::new("merge", "kill-after");
    let (out, err) = finish(build.spawn());
    assert!(out.status.success(), "{err}");
    let (hook, merges) = (build.hook(), build.hook().runs("merge"));
    assert_eq!(merges.len(), 2, "the merge ran twice: {merges:?}\n{err}");
    assert_ne!(merges[0], merges[1], "on another worker");
    assert_eq!(hook.log().len(), 1 + 16 + 2, "{:?}", hook.log());
    assert!(err.contains("running merge (worker pid"), "{err}");
    assert!(err.contains("attempt 2)"), "{err}");
    assert_same_levels(&build.merged, &build.direct, 6);
}

/// A worker process killed (SIGKILL) while it runs a tile (the largest, which runs first):
/// the task is held running by the hook until the test has killed the worker that runs it,
/// so the kill always lands inside the task. Dask (its nanny and allowed-failures) runs the tile again on another worker
/// while the killed worker's cdp still finishes writing the same part; the pyramid is the
/// file of `cdp build`.
#[test]
fn a_worker_killed_while_it_runs_a_tile_changes_nothing() {
    let mut build = Hooked::new("", "hold");
    let k = largest_first(&build.dir.path().join("parts/plan.json")).0[0];
    build.step = format!("tile:{k}");
    let (step, task) = (build.step.clone(), format!("tile-{k}"));
    let hook = build.hook();
    let child = build.spawn();
    wait_for(&hook.dir.join("worker"));
    let victim = std::fs::read_to_string(hook.dir.join("worker")).unwrap();
    let victim: u32 = victim.trim().parse().unwrap();
    // The pid is a worker of this build: it ran the tile according to the log.
    assert_eq!(hook.runs(&step), [victim]);
    let before_kill: Vec<u32> = hook.log().into_iter().map(|(_, pid)| pid).collect();
    ok(&Command::new("kill")
        .args(["-9", &victim.to_string()])
        .output()
        .unwrap());
    let (out, err) = finish(child);
    assert!(out.status.success(), "{err}");
    let runs = hook.runs(&step);
    assert_eq!(runs.len(), 2, "{step} ran twice: {runs:?}\n{err}");
    assert_eq!(runs[0], victim);
    assert_ne!(runs[1], victim, "again on a worker that lives");
    // Every other step ran once, or twice if its first run was on the killed worker (which
    // may have held its result in the instant it was killed: the driver releases each result
    // once it has it) or on a worker that joined after the kill (the nanny's new process,
    // from which Dask has been seen to move a task it had started; the tasks are
    // idempotent, so a second run changes nothing).
    let log = hook.log();
    for step in ["coarse", "merge"]
        .map(String::from)
        .into_iter()
        .chain((0..16).map(|k| format!("tile:{k}")))
    {
        let runs = hook.runs(&step);
        let first_on_lost_or_new = |pid: u32| pid == victim || !before_kill.contains(&pid);
        assert!(
            runs.len() == 1 || (runs.len() == 2 && first_on_lost_or_new(runs[0])),
            "{step}: {log:?}"
        );
    }
    assert!(
        err.contains(&format!("running {task} (worker pid")),
        "{err}"
    );
    assert!(err.contains("[18/18] merge done"), "{err}");
    ok(&cdp(&["validate", s(&build.merged)]));
    assert_same_levels(&build.merged, &build.direct, 6);
    // The killed worker's own cdp finished too (before the directory goes).
    wait_for(&hook.dir.join("orphan-done"));
}

/// Tile 7's input (the part the plan step wrote for it, all a tile step reads) cannot be read
/// where its task runs (a directory in its place, as on shared storage that lost the file):
/// the driver fails naming the tile and the file, and no pyramid file is written.
#[test]
fn a_tile_whose_input_is_unreadable_is_named_and_nothing_is_published() {
    let build = Hooked::new("tile:7", "log");
    let input = build.dir.path().join("parts/input-7.part");
    std::fs::remove_file(&input).unwrap();
    std::fs::create_dir(&input).unwrap();
    let (out, err) = finish(build.spawn());
    assert_eq!(out.status.code(), Some(1), "{err}");
    let named = format!(
        "error: tile-7 failed: step tile:7 failed (exit 1): error: {}: Is a directory",
        input.display()
    );
    assert!(err.contains(&named), "{err}");
    // Each failed attempt on the terminal, named; Dask's retries (2) ran it three times; the
    // merge never ran.
    assert!(
        err.contains("cdp_dask: tile-7 failed (attempt 1): step tile:7 failed"),
        "{err}"
    );
    assert!(err.contains("running tile-7 (worker pid"), "{err}");
    assert!(err.contains(", attempt 3)"), "{err}");
    let hook = build.hook();
    assert_eq!(hook.runs("tile:7").len(), 3, "{:?}", hook.log());
    assert!(hook.runs("merge").is_empty(), "{:?}", hook.log());
    assert!(!build.merged.exists());
    let leftovers: Vec<_> = std::fs::read_dir(build.dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains("dask.cdp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// Stops the processes it holds when dropped, last started first (the scheduler and the
/// workers a test started): SIGTERM, on which `dask worker` also stops its worker processes.
struct Started(Vec<std::process::Child>);

impl Drop for Started {
    fn drop(&mut self) {
        for c in self.0.iter_mut().rev() {
            let _ = Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
            let _ = c.wait();
        }
    }
}

/// A scheduler and a worker (two processes of one thread) started apart, as a batch job
/// starts them (`dask scheduler --scheduler-file`, `dask worker --scheduler-file`; see
/// docs/DASK.md): the driver given the scheduler file builds the file of `cdp build`.
#[test]
fn the_driver_uses_a_running_scheduler_through_its_scheduler_file() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let (plan, direct) = planned(dir.path());
    let file = dir.path().join("scheduler.json");
    let dask = venv_python().with_file_name("dask");
    let python = python_dir();
    let start = |args: &[&str]| {
        Command::new(&dask)
            .args(args)
            .args(["--scheduler-file", s(&file)])
            .env("PYTHONPATH", &python)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut started = Started(vec![start(&[
        "scheduler",
        "--port",
        "0",
        "--dashboard-address",
        ":0",
    ])]);
    wait_for(&file);
    started
        .0
        .push(start(&["worker", "--nthreads", "1", "--nworkers", "2"]));
    let merged = dir.path().join("dask.cdp");
    let mut c = Command::new(venv_python());
    let out = c
        .args(["-m", "cdp_dask", s(&plan), "--scheduler-file", s(&file)])
        .args(["--cdp", env!("CARGO_BIN_EXE_cdp"), "-o", s(&merged)])
        .env("PYTHONPATH", &python)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("[18/18] merge done"), "{err}");
    assert_same_levels(&merged, &direct, 6);
    drop(started);
}

/// The driver's progress lines come from two threads (the tasks' events on the client's
/// event loop, the results on the driver's own): each is written whole, never run into
/// another (`cdp-bench dask` reads them line by line).
#[test]
fn the_progress_lines_of_several_threads_never_run_together() {
    let script = "import threading\n\
                  from cdp_dask import Progress\n\
                  p = Progress(1)\n\
                  ts = [threading.Thread(target=lambda i=i: [p.say(f'{i} {k}') for k in range(2000)])\n\
                        for i in range(4)]\n\
                  [t.start() for t in ts]\n\
                  [t.join() for t in ts]\n";
    let out = Command::new(venv_python())
        .args(["-c", script])
        .env("PYTHONPATH", python_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 8000);
    for line in lines {
        assert!(
            line.starts_with("cdp_dask: ") && line.matches("cdp_dask:").count() == 1,
            "a line run into another: {line:?}"
        );
    }
}
