//! What a run directory survives, tried on the real binary with the `tiny` overlay: a second
//! writer, SIGTERM (what Slurm and `timeout` send) and SIGKILL at random moments. Each stopped
//! or killed run is resumed by running the same command again and must end exactly as an
//! uninterrupted run does: the same metrics rows and the same final checkpoint bytes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const MAPS: &str = env!("CARGO_BIN_EXE_maps");

/// A fresh directory under cargo's scratch folder for integration tests (`target/tmp`), so the
/// shared reference run, which no test can remove while others may still read it, does not
/// outlive the test process in the system's temporary folder.
fn temp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("maps-rel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `maps train` at smoke-test scale in `dir`: 1,000 steps (long enough that a signal sent
/// a fifth of the way in always finds the loop running), evaluations and checkpoints on the
/// way.
fn train(dir: &Path) -> Command {
    let mut cmd = Command::new(MAPS);
    cmd.args([
        "train",
        "--preset",
        "microgrid,tiny",
        "--steps",
        "1000",
        "--set",
        "train.eval_every=200",
        "--set",
        "train.eval_episodes=1",
        "--set",
        "train.save_every=100",
        "--run-dir",
    ])
    .arg(dir)
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    cmd
}

fn finish(dir: &Path) {
    let out = train(dir).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// metrics.jsonl without the wall-clock fields.
fn metrics(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut()
                .unwrap()
                .retain(|k, _| k != "time" && !k.starts_with("perf/"));
            v
        })
        .collect()
}

fn agent_bytes(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("checkpoint/agent/agent.safetensors")).unwrap()
}

/// Waits until the run has written `lines` metrics lines (or exited).
fn wait_for_lines(child: &mut Child, dir: &Path, lines: usize) {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        let n = std::fs::read_to_string(dir.join("metrics.jsonl"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if n >= lines {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("the run wrote no metrics in a minute");
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} failed");
}

/// Starts the run in `dir`, sends SIGTERM once it has written `lines` metrics lines, and
/// checks that it stopped as a stopped run does (exit code 130).
fn stop_after_lines(dir: &Path, lines: usize) {
    let mut child = train(dir).spawn().unwrap();
    wait_for_lines(&mut child, dir, lines);
    signal(&child, "-TERM");
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The uninterrupted reference run, made once.
fn reference() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = temp_dir("reference");
        finish(&dir);
        dir
    })
}

#[test]
fn a_second_writer_fails_at_once_naming_the_first_and_readers_never_wait() {
    let dir = temp_dir("two-writers");
    let mut first = train(&dir).spawn().unwrap();
    // A checkpoint exists from step 100 on (the second metrics line).
    wait_for_lines(&mut first, &dir, 2);
    let second = train(&dir).output().unwrap();
    assert_eq!(second.status.code(), Some(2));
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("is being written by another process")
            && err.contains(&format!("pid {}", first.id())),
        "{err}"
    );
    // A reader does not take the lock: `maps eval` runs while the first writer writes.
    let eval = Command::new(MAPS)
        .args(["eval", "--episodes", "1", "--run-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let out = first.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the first writer was disturbed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Its lock went with it: the same command resumes (a finished run does nothing more).
    finish(&dir);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sigterm_checkpoints_and_the_resumed_run_equals_an_uninterrupted_one() {
    let dir = temp_dir("sigterm");
    // The second line comes at step 100 of 1,000.
    stop_after_lines(&dir, 2);
    let log = std::fs::read_to_string(dir.join("log.txt")).unwrap();
    assert!(log.contains("on request"), "{log}");
    finish(&dir);
    let log = std::fs::read_to_string(dir.join("log.txt")).unwrap();
    assert!(log.contains("resumed at step"), "{log}");
    assert_eq!(metrics(&dir), metrics(reference()));
    assert!(
        agent_bytes(&dir) == agent_bytes(reference()),
        "final checkpoints differ"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sigkill_at_ten_random_moments_still_resumes_exactly() {
    let dir = temp_dir("sigkill");
    // Moments spread over a run's length, from a fixed generator (SplitMix64).
    let length = {
        let t = Instant::now();
        finish(&temp_dir("sigkill-timing"));
        t.elapsed()
    };
    let mut x: u64 = 0x5EED;
    let mut kills = 0;
    for _ in 0..10 {
        x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let frac = ((z ^ (z >> 31)) % 1000) as f64 / 1000.0;
        let mut child = train(&dir).spawn().unwrap();
        std::thread::sleep(length.mul_f64(0.05 + 0.6 * frac));
        if child.try_wait().unwrap().is_none() {
            signal(&child, "-KILL");
            kills += 1;
        }
        let _ = child.wait();
    }
    assert!(
        kills >= 5,
        "only {kills} of the 10 kills hit a running process"
    );
    finish(&dir);
    assert_eq!(metrics(&dir), metrics(reference()));
    assert!(
        agent_bytes(&dir) == agent_bytes(reference()),
        "final checkpoints differ"
    );
    let _ = std::fs::remove_dir_all(temp_dir("sigkill-timing"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The checkpoint fall-back on a real agent file (the fake agent of maps-experiment's
/// `damaged_checkpoints_fall_back_to_the_previous_one` has an `agent.json`): one bit flipped in
/// the newest checkpoint's `agent.safetensors` of a stopped run. `maps eval` warns, names the
/// file and evaluates the previous checkpoint without changing the run; the same `maps train`
/// command resumes from the previous checkpoint, moves the damaged one aside and ends exactly
/// as an uninterrupted run.
#[test]
fn a_damaged_agent_file_falls_back_to_the_previous_checkpoint_for_eval_and_resume() {
    let dir = temp_dir("damaged-agent");
    // Line 4 comes at step 300: checkpoints at 100, 200 and 300 are written by then, and the
    // stop writes one more.
    stop_after_lines(&dir, 4);
    let state = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("state.json")).unwrap()).unwrap()
    };
    let newest = state(&dir.join("checkpoint"))["step"].as_u64().unwrap();
    let previous = state(&dir.join("checkpoint.prev"))["step"]
        .as_u64()
        .unwrap();
    assert!(previous < newest, "{previous} {newest}");

    let file = dir.join("checkpoint/agent/agent.safetensors");
    let mut bytes = std::fs::read(&file).unwrap();
    let at = bytes.len() - 7; // inside the last tensor's data, past the header
    bytes[at] ^= 0x10;
    std::fs::write(&file, &bytes).unwrap();

    let eval = Command::new(MAPS)
        .args(["eval", "--episodes", "1", "--json", "--run-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&eval.stderr);
    assert!(eval.status.success(), "{stderr}");
    assert!(
        stderr.contains("agent.safetensors") && stderr.contains("using the previous checkpoint"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&file).unwrap(), bytes, "eval changed the run");

    finish(&dir);
    let log = std::fs::read_to_string(dir.join("log.txt")).unwrap();
    assert!(
        log.contains("failed verification") && log.contains("agent.safetensors"),
        "{log}"
    );
    assert!(
        log.contains(&format!("resumed at step {previous}")),
        "{log}"
    );
    assert!(dir.join("checkpoint.damaged").exists());
    assert_eq!(metrics(&dir), metrics(reference()));
    assert!(
        agent_bytes(&dir) == agent_bytes(reference()),
        "final checkpoints differ"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `run.json` names the commit the binary was built from: this checkout's `HEAD`, which the
/// test binary was built from too (its build script runs again whenever `HEAD` moves or a
/// tracked file changes).
#[test]
fn run_json_names_the_commit_the_binary_was_built_from() {
    let git = |args: &[&str]| {
        let out = Command::new("git").args(args).output().ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let Some(head) = git(&["rev-parse", "HEAD"]) else {
        eprintln!("not a git checkout: nothing to compare");
        return;
    };
    let dirty = !git(&["status", "--porcelain", "--untracked-files=no"])
        .unwrap_or_default()
        .is_empty();
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reference().join("run.json")).unwrap())
            .unwrap();
    assert_eq!(info["git_commit"], head.as_str());
    assert_eq!(info["git_dirty"], dirty);
}
