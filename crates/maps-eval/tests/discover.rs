//! Run discovery, method labels, grouping and duplicates on run directories written here.

mod common;

use std::path::PathBuf;

use common::FakeRun;
use maps_error::Diagnostic;
use maps_eval::{discover, EvalError, Groups};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run<'a>(
    task: &'a str,
    seed: u64,
    label: Option<&'a str>,
    kind: Option<&'a str>,
    components: Option<&'a [&'a str]>,
    n: u64,
) -> FakeRun<'a> {
    FakeRun {
        task,
        seed,
        label,
        kind,
        components,
        prefill: 0,
        evals: (0..n).map(|i| (i * 10, i as f64 / 10.0)).collect(),
    }
}

#[test]
fn finds_labels_and_groups_runs() {
    let root = temp_dir("discover");
    run("microgrid", 0, None, Some("train"), None, 3).write(&root.join("a/deep/er/s0"));
    run("microgrid", 1, None, None, None, 3).write(&root.join("a/s1"));
    run("microgrid", 0, None, Some("finetune"), Some(&["S", "P"]), 3).write(&root.join("b/s0"));
    run(
        "microgrid",
        0,
        Some("maps-P"),
        Some("finetune"),
        Some(&["S", "P", "R"]),
        3,
    )
    .write(&root.join("c/s0"));
    common::resume_with(&root.join("c/s0"), "8377505", true);
    common::resume_with(&root.join("c/s0"), common::COMMIT, false);
    run("microgrid", 0, None, Some("pretrain"), None, 2).write(&root.join("d/s0"));
    // The same (task, method, seed) twice: the run that got further is kept.
    run("microgrid", 1, None, Some("train"), None, 5).write(&root.join("e/s1-longer"));
    // Not run directories: no metrics.jsonl; hidden.
    std::fs::create_dir_all(root.join("f")).unwrap();
    std::fs::write(root.join("f/config.toml"), "seed = 0\n").unwrap();
    run("microgrid", 9, None, None, None, 3).write(&root.join(".hidden/s9"));
    // A run directory whose config lacks the task: skipped with the reason.
    let bad = run("microgrid", 3, None, None, None, 2).write(&root.join("g/s3"));
    std::fs::write(bad.join("config.toml"), "seed = 3\n").unwrap();

    let found = discover(std::slice::from_ref(&root)).unwrap();
    assert_eq!(found.runs.len(), 6);
    assert_eq!(found.skipped.len(), 1);
    assert!(
        found.skipped[0].1.contains("[env] task"),
        "{:?}",
        found.skipped
    );
    let methods: Vec<String> = found.runs.iter().map(|r| r.method()).collect();
    assert_eq!(
        methods,
        [
            "scratch",
            "scratch",
            "transfer:S+P",
            "maps-P",
            "pretrain",
            "scratch"
        ]
    );
    let groups = Groups::new(found.runs);
    assert_eq!(
        groups.methods,
        ["scratch", "maps-P", "pretrain", "transfer:S+P"]
    );
    let scratch = groups.get("microgrid", "scratch").unwrap();
    // run.json's build, then each resume's.
    let build = |commit: &str, dirty| maps_eval::run::Build {
        commit: Some(commit.to_string()),
        dirty: Some(dirty),
    };
    assert_eq!(scratch[0].builds, vec![build(common::COMMIT, false)]);
    let builds = groups.get("microgrid", "maps-P").unwrap()[0].builds.clone();
    assert_eq!(
        builds,
        vec![
            build(common::COMMIT, false),
            build("8377505", true),
            build(common::COMMIT, false)
        ]
    );
    assert_eq!(builds[0].short(), "e704190");
    assert_eq!(builds[1].short(), "8377505-dirty");
    assert_eq!(scratch.iter().map(|r| r.seed).collect::<Vec<_>>(), [0, 1]);
    assert!(scratch[1].dir.ends_with("e/s1-longer"));
    assert_eq!(groups.duplicates.len(), 1, "{:?}", groups.duplicates);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn runs_still_being_written_and_without_optional_files() {
    let root = temp_dir("partial");
    let dir = run("microgrid", 0, None, None, None, 4).write(&root.join("r"));
    std::fs::remove_file(dir.join("run.json")).unwrap();
    std::fs::remove_file(dir.join("episodes.csv")).unwrap();
    let mut metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    metrics.push_str("{\"step\":40,\"time\":1.0,\"eval/return_me");
    std::fs::write(dir.join("metrics.jsonl"), metrics).unwrap();
    let found = discover(std::slice::from_ref(&root)).unwrap();
    let r = &found.runs[0];
    assert_eq!(r.kind, None);
    // Without run.json, one unknown build.
    assert_eq!(r.builds, vec![maps_eval::run::Build::default()]);
    assert!(r.episodes.is_empty());
    assert_eq!(
        r.evals().iter().map(|e| e.step).collect::<Vec<_>>(),
        [0, 10, 20, 30]
    );
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn errors_name_the_folder() {
    let root = temp_dir("none");
    let e = discover(std::slice::from_ref(&root)).unwrap_err();
    assert!(matches!(e, EvalError::NoRuns { .. }));
    let text = e.to_string();
    assert!(text.contains(&root.display().to_string()), "{text}");
    assert!(
        e.hint()
            .is_some_and(|h| h.contains("config.toml and metrics.jsonl")),
        "{text}"
    );
    assert!(e.is_usage());
    assert!(matches!(
        discover(&[root.join("missing")]),
        Err(EvalError::NoSuchFolder { .. })
    ));
    let _ = std::fs::remove_dir_all(&root);
}
