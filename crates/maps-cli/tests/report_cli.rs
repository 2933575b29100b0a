//! Smoke tests of `maps report`: outputs, the baseline and threshold flags, the warnings on
//! stderr, and the errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn maps(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_maps"))
        .args(args)
        .output()
        .expect("run maps")
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A run directory as the training loop writes it, with evaluations every 100 steps.
fn run(dir: &Path, seed: u64, label: &str, returns: &[f64]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        format!("seed = {seed}\nlabel = \"{label}\"\n\n[env]\ntask = \"microgrid\"\n"),
    )
    .unwrap();
    let mut metrics = String::new();
    for (i, r) in returns.iter().enumerate() {
        metrics.push_str(&format!(
            "{{\"step\":{},\"time\":1.0,\"eval/episodes\":1,\"eval/return_mean\":{r},\"eval/return_std\":0}}\n",
            i * 100
        ));
    }
    // A run killed while writing its next line.
    metrics.push_str("{\"step\":900,\"ti");
    std::fs::write(dir.join("metrics.jsonl"), metrics).unwrap();
}

#[test]
fn writes_tables_and_figures() {
    let root = temp("ok");
    for seed in 0..3 {
        let s = seed as f64 * 0.01;
        run(
            &root.join(format!("a/{seed}")),
            seed,
            "",
            &[0.0, 0.2 + s, 0.5, 0.8, 0.92 + s],
        );
        run(
            &root.join(format!("b/{seed}")),
            seed,
            "maps",
            &[0.4 + s, 0.7, 0.9, 0.95, 0.96 - s],
        );
    }
    let out_dir = root.join("out");
    let out = maps(&[
        "report",
        root.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--threshold",
        "0.85",
        "--reps",
        "200",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        out_dir.join("report.md").display().to_string()
    );
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    // Zero-shot return and its jump-start; the early return over steps ≤ 400/4 (the configs
    // have no train.steps, so the last evaluation stands in): (0.4 + s + 0.7)/2 for maps,
    // (0 + 0.2 + s)/2 for scratch; its jump-start 0.45 with Welch's interval (df 4).
    assert!(
        md.contains("| maps | 3 | 400 | 0.410 [0.385, 0.435] | 0.410 [0.385, 0.435] | 0.555 [0.543, 0.567] | 0.450 [0.439, 0.461] |"),
        "{md}"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("warning: microgrid/maps: seed(s) 0, 1, 2 have no `train.steps` in config.toml: their early window is the first quarter of their last evaluation step"),
        "{stderr}"
    );
    assert!(
        stderr.contains("warning: microgrid: fewer than 5 runs in scratch (3), maps (3): their bootstrap intervals and probabilities of improvement are degenerate"),
        "{stderr}"
    );
    assert!(md.contains("## Warnings\n"), "{md}");
    let pairwise = std::fs::read_to_string(out_dir.join("pairwise.csv")).unwrap();
    assert!(
        pairwise.contains("microgrid,early,scratch,maps,3,3,0.000000,0.000000,0.000000"),
        "{pairwise}"
    );
    assert!(md.contains("| scratch | 3 | 400 |"), "{md}");
    let threshold = std::fs::read_to_string(out_dir.join("threshold.csv")).unwrap();
    assert!(
        threshold.contains("microgrid,maps,0.85,200,3,3"),
        "{threshold}"
    );
    assert!(
        threshold.contains("microgrid,scratch,0.85,400,3,3"),
        "{threshold}"
    );
    for f in [
        "curves-microgrid",
        "intervals-microgrid",
        "profile",
        "improvement",
    ] {
        for ext in ["png", "svg"] {
            assert!(
                out_dir.join(format!("figures/{f}.{ext}")).is_file(),
                "{f}.{ext}"
            );
        }
    }
    // Against another baseline.
    let out = maps(&[
        "report",
        root.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--baseline",
        "maps",
        "--no-figures",
    ]);
    assert!(out.status.success());
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(
        md.contains("| scratch | 3 | 400 | 0.000 [0.000, 0.000] | -0.410 [-0.435, -0.385] |"),
        "{md}"
    );
    assert!(
        md.contains("| maps | 3 | 400 | 0.410 [0.385, 0.435] | baseline |"),
        "{md}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn usage_errors_exit_2_with_a_hint() {
    let root = temp("empty");
    let out = maps(&["report", root.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("no run directories under {}", root.display())),
        "{err}"
    );
    assert!(err.contains("config.toml and metrics.jsonl"), "{err}");

    run(&root.join("r"), 0, "", &[0.1, 0.2]);
    let out = maps(&["report", root.to_str().unwrap(), "--baseline", "naive"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no runs of method `naive`") && err.contains("methods found: scratch"),
        "{err}"
    );

    let out = maps(&["report", root.to_str().unwrap(), "--threshold", "high"]);
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&root);
}
