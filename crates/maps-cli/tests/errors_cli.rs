//! How `maps` reports errors, tried on the real binary (issue 17): each message once, the hint
//! of the operation that failed, exit code 2 for what the user must fix and 1 for a run that
//! failed.
//!
//! The full disk is real: a 300 KiB tmpfs, mounted in a private mount namespace (`unshare -m`,
//! with `-r` when not root) so that nothing is left mounted when the test ends. Where no such
//! namespace can be made (a container without user namespaces), the test says so and passes,
//! unless `MAPS_REQUIRE_TMPFS=1` (CI) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const MAPS: &str = env!("CARGO_BIN_EXE_maps");

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-errors-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn maps(args: &[&str]) -> Output {
    Command::new(MAPS).args(args).output().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The `error:` line and the lines after it (a run prints `starting run …` before).
fn error_lines(text: &str) -> Vec<&str> {
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line in:\n{text}"));
    lines[start..].to_vec()
}

/// `script` run by `sh` in a mount namespace of its own, with `$1` = `dir` (which has a folder
/// `disk` to mount on), `$2` = the `maps` binary; `None` when no tmpfs can be mounted here.
fn in_mount_namespace(dir: &Path, script: &str) -> Option<Output> {
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.starts_with(b"0\n"));
    let mut cmd = Command::new("unshare");
    cmd.arg(if root { "-m" } else { "-rm" });
    let probe = cmd
        .args([
            "sh",
            "-c",
            "mount -t tmpfs -o size=64k tmpfs \"$1/disk\"",
            "sh",
        ])
        .arg(dir)
        .output();
    let reason = match probe {
        Ok(out) if out.status.success() => None,
        Ok(out) => Some(stderr(&out)),
        Err(e) => Some(e.to_string()),
    };
    if let Some(reason) = reason {
        if std::env::var("MAPS_REQUIRE_TMPFS").as_deref() == Ok("1") {
            panic!("MAPS_REQUIRE_TMPFS=1 but no tmpfs can be mounted: {reason}");
        }
        eprintln!("skipped: no tmpfs can be mounted in a private mount namespace: {reason}");
        return None;
    }
    let mut cmd = Command::new("unshare");
    cmd.arg(if root { "-m" } else { "-rm" });
    Some(
        cmd.args(["sh", "-c", script, "sh"])
            .arg(dir)
            .arg(MAPS)
            .output()
            .unwrap(),
    )
}

/// The disk fills while a run writes its second checkpoint (the first, at step 100, fits): the
/// run fails with exit code 1, the agent's save error once with its cause, and the hint of a
/// full disk, not the one of a checkpoint that does not load. With room again, the same
/// command resumes from the first checkpoint and finishes.
#[cfg(target_os = "linux")]
#[test]
fn issue_17_a_full_disk_fails_the_run_once_with_the_disk_hint_and_the_same_command_resumes() {
    let dir = temp_dir("full-disk");
    std::fs::create_dir_all(dir.join("disk")).unwrap();
    // What the runs print goes to files outside the tmpfs, which goes with the namespace.
    let script = r#"
        set -u
        dir=$1 maps=$2
        mount -t tmpfs -o size=300k tmpfs "$dir/disk" || exit 90
        train() { "$maps" train --preset microgrid,tiny --run-dir "$dir/disk/run"; }
        train >/dev/null 2>"$dir/full.err"; echo $? >"$dir/full.rc"
        mount -o remount,size=16m "$dir/disk" || exit 91
        train >"$dir/room.out" 2>"$dir/room.err"; echo $? >"$dir/room.rc"
        cp "$dir/disk/run/log.txt" "$dir/log.txt"
    "#;
    let Some(out) = in_mount_namespace(&dir, script) else {
        return;
    };
    assert!(out.status.success(), "{}", stderr(&out));
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();

    let text = read("full.err");
    assert_eq!(read("full.rc").trim(), "1", "{text}");
    let run = dir.join("disk/run");
    let agent = run.join("checkpoint.tmp/agent");
    assert_eq!(
        error_lines(&text),
        [
            format!(
                "error: the agent could not save itself to {}",
                agent.display()
            ),
            format!(
                "  caused by: cannot write {}",
                agent.join("agent.safetensors.tmp").display()
            ),
            "  caused by: No space left on device (os error 28)".to_string(),
            "  hint: the disk is full: free space on it (or move the run directory to a disk \
             with room), then run the same command again; it resumes from the last complete \
             checkpoint"
                .to_string(),
        ],
        "{text}"
    );
    assert_eq!(text.matches("No space left on device").count(), 1, "{text}");
    assert!(
        !text.contains("safetensors)?"),
        "a load hint on a save: {text}"
    );

    let text = read("room.err");
    assert_eq!(read("room.rc").trim(), "0", "{text}");
    assert!(text.contains("resuming run"), "{text}");
    let log = read("log.txt");
    assert!(
        log.contains("failed: the agent could not save itself to ",)
            && log.contains(
                "; caused by: No space left on device (os error 28); hint: the disk is full"
            ),
        "{log}"
    );
    assert!(log.contains("resumed at step 100"), "{log}");
    assert!(
        read("room.out").contains("\"step\":300"),
        "{}",
        read("room.out")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// What the user must fix is one line with its hint and exit code 2, whichever layer found it:
/// the configuration, the environment registry, the agent, the run directory, the report.
#[test]
fn bad_input_is_one_line_with_the_hint_of_its_layer_and_exit_2() {
    let dir = temp_dir("bad-input");
    let run = dir.join("run");
    let run = run.to_str().unwrap();
    let cases: [(&[&str], String); 5] = [
        (
            &["train", "--preset", "microgird"],
            "error: unknown preset `microgird`; did you mean `microgrid`? (hint: the built-in \
             presets are microgrid, microgrid-release, microgrid-cpu, macrogrid, macrogrid-cpu, \
             atari, cpu, tiny; a path to a .toml file works too)"
                .into(),
        ),
        (
            &[
                "train",
                "--preset",
                "microgrid,tiny",
                "--set",
                "train.batchsize=3",
            ],
            "error: unknown key `train.batchsize` in section [train] (from --set \
             train.batchsize=3); did you mean `train.batch`? (hint: `maps config show` lists \
             every key; configs/defaults.toml explains them)"
                .into(),
        ),
        (
            &[
                "train",
                "--preset",
                "microgrid,tiny",
                "--set",
                "env.task=\"microgird\"",
                "--run-dir",
                run,
            ],
            "error: unknown environment id `microgird` (hint: did you mean `microgrid`? Known \
             ids: microgrid, macrogrid, macrogrid-6x6, macrogrid-5x5, MiniGrid-DoorKey-5x5-v0, \
             MiniGrid-DoorKey-6x6-v0, MiniGrid-DoorKey-8x8-v0, MiniGrid-DoorKey-16x16-v0)"
                .into(),
        ),
        (
            &[
                "train",
                "--preset",
                "microgrid,tiny",
                "--set",
                "agent.encoder.kind=\"conv\"",
                "--run-dir",
                run,
            ],
            "error: agent.encoder.kind = \"conv\" needs image observations, but this task's are \
             symbolic [7, 7, 3] (hint: use agent.encoder.kind = \"mlp\" (preset microgrid) for \
             symbolic observations)"
                .into(),
        ),
        (
            &[
                "finetune",
                "--from",
                run,
                "--components",
                "S",
                "--task",
                "microgrid",
            ],
            format!(
                "error: there is no run directory at {run} (hint: pass the --run-dir of a run \
                 that `maps train` wrote)"
            ),
        ),
    ];
    for (args, expected) in cases {
        let out = maps(args);
        let text = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
        assert_eq!(text.trim_end(), expected, "{args:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
