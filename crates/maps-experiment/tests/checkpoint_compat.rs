//! Checkpoints written by an earlier build still resume, and the run goes on exactly as an
//! uninterrupted run of this build. The fixtures under `tests/fixtures/checkpoint-v2/` are run
//! directories killed mid-run by the build of commit 244c284 (format 2, whose `state.json` has
//! the one field `prefilled` that this build splits into `prefill_updates_done` and
//! `prefill_saved`): `train/` on the corridor with two environments, killed after the agent's
//! 430th action (checkpoint at step 400), and `pretrain/` (naive, on the corridor), killed at
//! update 45 (checkpoint at update 40).

mod common;

use std::path::Path;

use common::*;
use maps_config::{resolve, Config};
use maps_experiment::{pretrain, Hooks, RunDir, Summary};

/// A copy of fixture `name` in a temporary directory (resuming writes into it).
fn fixture(name: &str) -> std::path::PathBuf {
    let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/checkpoint-v2");
    let to = temp_dir(&format!("compat-{name}"));
    copy_dir(&from.join(name), &to);
    to
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// The configuration the pre-training fixture was written with.
fn pretrain_config() -> Config {
    let sets: Vec<String> = [
        "pretrain.tasks=[\"corridor\"]",
        "pretrain.method=\"naive\"",
        "pretrain.prefill=300",
        "pretrain.updates=60",
        "pretrain.log_every=10",
        "pretrain.save_every=20",
        "train.batch=6",
        "train.length=8",
        "train.replay_size=2000",
        "train.eval_episodes=1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    resolve(&[], &sets).unwrap().0
}

fn run_pretrain(config: &Config, dir: &Path, agent: &mut CountingAgent) -> Summary {
    let run = RunDir::open(dir, config, &provenance()).unwrap();
    pretrain(config, &run, agent, &make_env, Hooks::default()).unwrap()
}

#[test]
fn a_training_checkpoint_of_the_earlier_format_resumes_to_the_same_run() {
    let c = config(&["train.envs=2"]);
    let whole = temp_dir("compat-train-whole");
    let mut a = CountingAgent::new();
    let sa = run(&c, &whole, &mut a).unwrap();

    let parts = fixture("train");
    let mut b = CountingAgent::new();
    let sb = run(&c, &parts, &mut b).unwrap();
    assert_eq!(sb.resumed_from, Some(400));
    assert_eq!(
        (sa.step, sa.updates, sa.train_episodes),
        (sb.step, sb.updates, sb.train_episodes)
    );
    // The prefill's updates ran before the checkpoint; they are not run again.
    assert_eq!(sb.updates, 1 + (1000 - 100) / 10 * 2);
    assert_eq!(
        (a.train_calls, a.act_train, a.act_eval, a.draws),
        (b.train_calls, b.act_train, b.act_eval, b.draws)
    );
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));
    assert_eq!(
        metrics_without_timing(&whole),
        metrics_without_timing(&parts)
    );
    // The state written now has the new fields and not the old one.
    let state = read(&parts, "checkpoint/state.json");
    assert!(state.contains("\"prefill_updates_done\": true"), "{state}");
    assert!(!state.contains("\"prefilled\""), "{state}");
    std::fs::remove_dir_all(&whole).unwrap();
    std::fs::remove_dir_all(&parts).unwrap();
}

#[test]
fn a_pretraining_checkpoint_of_the_earlier_format_resumes_to_the_same_run() {
    let c = pretrain_config();
    let whole = temp_dir("compat-pretrain-whole");
    let mut a = CountingAgent::new();
    run_pretrain(&c, &whole, &mut a);

    let parts = fixture("pretrain");
    let mut b = CountingAgent::new();
    let s = run_pretrain(&c, &parts, &mut b);
    assert_eq!(s.resumed_from, Some(40));
    assert_eq!(s.updates, 60);
    assert_eq!(b.train_calls, a.train_calls);
    assert_eq!(
        metrics_without_timing(&whole),
        metrics_without_timing(&parts)
    );
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));
    // The prefill was checkpointed before the kill: it is not logged (or redone) again.
    let log = read(&parts, "log.txt");
    assert_eq!(log.matches("prefill done").count(), 1, "{log}");
    let state = read(&parts, "checkpoint/state.json");
    assert!(state.contains("\"prefill_saved\": true"), "{state}");
    std::fs::remove_dir_all(&whole).unwrap();
    std::fs::remove_dir_all(&parts).unwrap();
}
