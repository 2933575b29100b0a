//! Gymnasium workers that fail under `maps train`: one killed with SIGKILL in the middle of a
//! run (exit code 1, the cause and the worker's stderr tail printed, and the same command
//! then resumes the run from its last checkpoint and finishes it), and workers that cannot
//! start while the environment pool is built (exit code 1 with the cause chain when a worker
//! dies, 2 with a hint when a package is missing).
#![cfg(target_os = "linux")]

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{ale_available, python};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("gym-failures", name)
}

/// `maps train` on `task` at smoke-test scale (300 steps, a checkpoint every 100), two
/// training environments and one for evaluation, each a worker process.
fn train(task: &str, run_dir: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_maps"));
    cmd.args(["train", "--preset", "atari,tiny", "--task", task])
        .args(["--set", "train.envs=2", "--set", "env.atari.max_frames=400"])
        .args(["--set", "train.eval_episodes=1", "--run-dir"])
        .arg(run_dir);
    cmd
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The live child processes of `parent` that run the bridge's worker script, oldest first.
fn workers_of(parent: u32) -> Vec<u32> {
    let mut pids: Vec<u32> = std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .filter(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            // The parent's pid is the second field after the parenthesised command name.
            let ppid = stat
                .rsplit(')')
                .next()
                .and_then(|rest| rest.split_whitespace().nth(1));
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            ppid == Some(&parent.to_string())
                && String::from_utf8_lossy(&cmdline).contains("gym_worker")
        })
        .collect();
    pids.sort();
    pids
}

/// The step of the run's checkpoint, once there is one.
fn checkpoint_step(run_dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run_dir.join("checkpoint/state.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["step"].as_u64()
}

/// Starts `maps train` on `task`, waits for its first checkpoint and kills its oldest
/// training worker with SIGKILL; returns what the run printed and how it ended.
fn train_and_kill_a_worker(task: &str, run_dir: &Path) -> Output {
    let mut child = train(task, run_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    while checkpoint_step(run_dir).is_none() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its first checkpoint"
        );
        assert!(Instant::now() < deadline, "no checkpoint after 300 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    // Two training workers, started first, and the evaluation worker.
    let workers = workers_of(child.id());
    assert_eq!(workers.len(), 3, "{workers:?}");
    let killed = Command::new("kill")
        .args(["-9", &workers[0].to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let text = stderr(&out);
    assert!(
        text.contains(&format!("(pid {}) died (signal: 9 (SIGKILL))", workers[0])),
        "{text}"
    );
    out
}

/// The failure as `maps` prints it: exit code 1, the failed environment, the worker's cause,
/// the end of its stderr (ALE's banner), and the worker's hint on the last line.
fn assert_reported(out: &Output, task: &str) {
    let text = stderr(out);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains(&format!("error: environment `{task}` failed\n")),
        "{text}"
    );
    assert!(
        text.contains("  caused by: the Python worker for `ALE/SpaceInvaders-v5`"),
        "{text}"
    );
    assert!(
        text.contains("the end of its stderr:\n      | A.L.E: Arcade Learning Environment"),
        "{text}"
    );
    assert!(
        text.contains("\n  hint: a signal (the OOM killer, a scheduler) or the environment"),
        "{text}"
    );
    assert!(!text.contains("panicked"), "{text}");
}

/// An augmented `gym:` task runs its environments in-process through the `Env` trait (where a
/// dead worker used to panic); a plain one through the pool of concurrent workers. Both fail
/// cleanly; the first is then resumed and finished by the same command.
#[test]
fn a_killed_worker_fails_the_run_and_the_same_command_resumes_it() {
    if !ale_available() {
        return;
    }
    let dir = temp_dir("killed");
    let task = "gym:ALE/SpaceInvaders-v5+invert";
    let run_dir = dir.join("augmented");
    let out = train_and_kill_a_worker(task, &run_dir);
    assert_reported(&out, task);
    let saved = checkpoint_step(&run_dir).unwrap();
    assert!((100..300).contains(&saved), "checkpoint at step {saved}");
    // log.txt says why the run ended.
    let log = std::fs::read_to_string(run_dir.join("log.txt")).unwrap();
    assert!(
        log.contains(&format!("failed: environment `{task}` failed; caused by:")),
        "{log}"
    );

    let out = train(task, &run_dir).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).starts_with(&format!("resuming run {}", run_dir.display())),
        "{}",
        stderr(&out)
    );
    let log = std::fs::read_to_string(run_dir.join("log.txt")).unwrap();
    assert!(
        log.contains(&format!("resumed at step {saved} of 300")),
        "{log}"
    );
    assert!(!log.contains("did not replay"), "{log}");
    assert!(log.contains("finished: 300 steps"), "{log}");

    let task = "gym:ALE/SpaceInvaders-v5";
    let out = train_and_kill_a_worker(task, &dir.join("plain"));
    assert_reported(&out, task);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The interpreter's own path (what `python3` resolves to).
fn real_python() -> String {
    let out = Command::new(python())
        .args(["-c", "import sys; print(sys.executable)"])
        .output()
        .unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// An interpreter wrapper that runs the real Python for its first `good` starts and `then`
/// (a shell command line, given the worker's arguments as `"$@"`) for every later one.
fn flaky_python(dir: &Path, good: u32, then: &str) -> PathBuf {
    let count = dir.join("starts");
    let script = dir.join("python");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\nn=$(cat {count} 2>/dev/null || echo 0)\necho $((n + 1)) > {count}\n\
             if [ \"$n\" -lt {good} ]; then exec {real} \"$@\"; fi\n{then}\n",
            count = count.display(),
            real = real_python(),
        ),
    )
    .unwrap();
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    script
}

/// The task's spaces come from one environment made before the run (the first start); the
/// pool's workers start after it. A worker that dies while the pool is built is a run failure
/// with its cause chain; a package missing then is a usage error with its hint.
#[test]
fn a_pool_that_cannot_start_keeps_its_cause_and_exit_class() {
    if !ale_available() {
        return;
    }
    let dir = temp_dir("pool");
    let task = "gym:ALE/SpaceInvaders-v5+invert";

    let died = dir.join("died");
    std::fs::create_dir_all(&died).unwrap();
    let wrapper = flaky_python(&died, 1, "echo 'worker start refused (test)' >&2; exit 3");
    let out = train(task, &died.join("run"))
        .env("MAPS_PYTHON", &wrapper)
        .output()
        .unwrap();
    let text = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains(&format!("error: cannot make environment `{task}`\n")),
        "{text}"
    );
    assert!(
        text.contains(&format!("  caused by: cannot start task `{task}`\n")),
        "{text}"
    );
    assert!(
        text.contains("died (exit status: 3)\n    the end of its stderr:\n      | worker start refused (test)"),
        "{text}"
    );

    let missing = dir.join("missing");
    std::fs::create_dir_all(&missing).unwrap();
    // `-S` hides site-packages, and gymnasium with them.
    let wrapper = flaky_python(&missing, 1, &format!("exec {} -S \"$@\"", real_python()));
    let out = train(task, &missing.join("run"))
        .env("MAPS_PYTHON", &wrapper)
        .output()
        .unwrap();
    let text = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    // One line: the task, the missing package and the pip command.
    let error = text
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_default();
    assert!(
        error.starts_with(&format!(
            "error: cannot make environment `{task}`: cannot start task `{task}`: Python package `gymnasium` is missing"
        )),
        "{text}"
    );
    assert!(
        error.contains("(hint: `") && error.contains("-m pip install gymnasium=="),
        "{text}"
    );
    assert!(!text.contains("caused by"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}
