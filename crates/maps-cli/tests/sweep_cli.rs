//! `maps sweep --backend slurm`: the job scripts and submit.sh it writes, against golden files
//! (paths normalised), and its errors. The scripts run for real in scripts/slurm_test.sh.
//! After an intended change: `MAPS_BLESS=1 cargo test -p maps-cli --test sweep_cli`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn maps(args: &[&str], path: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_maps"));
    cmd.args(args);
    if let Some(p) = path {
        cmd.env("PATH", p);
    }
    cmd.output().expect("run maps")
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn chain_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/slurm/slurm-chain.toml")
}

/// The scripts of the CI sweep (a source array and one array `afterok` on the source's task),
/// with the file's resources overridden from the command line.
#[test]
fn slurm_scripts_match_the_golden_files() {
    let root = temp("golden");
    let file = chain_file();
    let out = maps(
        &[
            "sweep",
            file.to_str().unwrap(),
            "--scale",
            "smoke",
            "--root",
            root.to_str().unwrap(),
            "--backend",
            "slurm",
            "--no-submit",
            "--slurm-time",
            "2:00:00",
            "--slurm-partition",
            "gpu",
            "--slurm-gres",
            "gpu:1",
            "--slurm-option=--exclude=node7",
        ],
        None,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("submit.sh"), "{stderr}");
    let written = root.join("slurm-chain/slurm");
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/slurm-chain");
    let bless = std::env::var_os("MAPS_BLESS").is_some();
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_maps"));
    let cwd = std::env::current_dir().unwrap();
    // Longest paths first: the file and the root lie under the working directory.
    let normalise = |text: &str| {
        text.replace(file.to_str().unwrap(), "<FILE>")
            .replace(root.to_str().unwrap(), "<ROOT>")
            .replace(exe.to_str().unwrap(), "<MAPS>")
            .replace(cwd.to_str().unwrap(), "<CWD>")
    };
    let mut names: Vec<String> = std::fs::read_dir(&written)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["after-pre-seed0.sbatch", "runs.sbatch", "submit.sh"],
        "the scripts written"
    );
    for name in &names {
        let text = normalise(&std::fs::read_to_string(written.join(name)).unwrap());
        let path = golden.join(name);
        if bless {
            std::fs::create_dir_all(&golden).unwrap();
            std::fs::write(&path, &text).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (MAPS_BLESS=1 writes it)", path.display()));
        assert_eq!(
            text,
            want,
            "{name} differs from {} (MAPS_BLESS=1 rewrites the golden files)",
            path.display()
        );
    }
    // The scripts are valid bash.
    for name in &names {
        let status = Command::new("bash")
            .arg("-n")
            .arg(written.join(name))
            .status()
            .unwrap();
        assert!(status.success(), "bash -n {name}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// Without Slurm's commands the error names the missing program and what to do instead; a
/// `--requeue` without `--index` and a key the `[slurm]` table does not know are usage errors.
#[test]
fn slurm_errors_say_what_to_do() {
    let root = temp("errors");
    let file = chain_file();
    let (f, r) = (file.to_str().unwrap(), root.to_str().unwrap());
    let empty = root.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let out = maps(
        &[
            "sweep",
            f,
            "--scale",
            "smoke",
            "--root",
            r,
            "--backend",
            "slurm",
        ],
        Some(empty.to_str().unwrap()),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("cannot run `squeue`")
            && stderr.contains("hint:")
            && stderr.contains("--no-submit"),
        "{stderr}"
    );

    let out = maps(&["sweep", f, "--scale", "smoke", "--requeue"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--index"));

    let bad = root.join("bad.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(&bad, text.replace("mem = \"1G\"", "memory = \"1G\"")).unwrap();
    let out = maps(&["sweep", bad.to_str().unwrap(), "--scale", "smoke"], None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("[slurm] has key `memory`"), "{stderr}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// SIGTERM to `maps sweep --jobs 2` (what `timeout`, systemd or a session's end send) stops
/// the sweep as it stops a run: both running runs get it, write their checkpoints and stop;
/// nothing else starts; the sweep exits 130 saying how to resume; no run is left running
/// behind it; and the same command then resumes both and finishes.
#[test]
fn a_stopped_local_sweep_stops_its_runs_with_a_checkpoint_and_the_same_command_resumes() {
    let root = temp("stop");
    let file = root.join("stop.toml");
    std::fs::write(
        &file,
        r#"
name = "stop"
[scales.smoke]
presets = ["microgrid", "tiny"]
seeds = [0, 1]
sets = ["train.eval_every=200", "train.eval_episodes=1", "train.save_every=100"]
[[runs]]
name = "a"
command = "train"
task = "microgrid"
steps = 1500
[[runs]]
name = "b"
command = "finetune"
from = "a"
components = "world-model"
task = "microgrid"
steps = 200
"#,
    )
    .unwrap();
    let runs = root.join("runs");
    let args = [
        "sweep",
        file.to_str().unwrap(),
        "--scale",
        "smoke",
        "--root",
        runs.to_str().unwrap(),
        "--jobs",
        "2",
    ];
    let sweep = Command::new(env!("CARGO_BIN_EXE_maps"))
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Both sources (a-seed0, a-seed1) run; wait until each has logged its second line.
    let lines = |seed: u32| {
        std::fs::read_to_string(runs.join(format!("stop/a-seed{seed}/metrics.jsonl")))
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    let start = std::time::Instant::now();
    while lines(0) < 2 || lines(1) < 2 {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(60),
            "the runs logged nothing in a minute"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let ok = Command::new("kill")
        .args(["-TERM", &sweep.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let out = sweep.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("stopped at 0 of 4 runs finished (2 stopped with a checkpoint); run the same command again to resume"),
        "{stderr}"
    );
    for seed in [0, 1] {
        let dir = runs.join(format!("stop/a-seed{seed}"));
        let log = std::fs::read_to_string(dir.join("log.txt")).unwrap();
        assert!(log.contains("on request"), "{log}");
        assert!(!runs.join(format!("stop/b-seed{seed}")).exists());
    }
    // Nothing runs behind the stopped sweep: the listing shows the runs as partial.
    let listing = maps(&args[..6], None);
    let text = String::from_utf8_lossy(&listing.stdout);
    assert_eq!(text.matches("partial (resumes)").count(), 2, "{text}");
    assert!(!text.contains("running ("), "{text}");

    let again = maps(&args, None);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert!(
        stderr.contains("started a-seed0 (partial (resumes))"),
        "{stderr}"
    );
    assert!(stderr.contains("all 4 runs finished"), "{stderr}");
    std::fs::remove_dir_all(&root).unwrap();
}
