//! Pre-training loop tests: the prefill and update counts of MAPS and naive pre-training on
//! real MicroGrid data, metrics per augmentation, online collection, resume after a kill, and
//! Reptile's outer step on a toy objective whose result is known in closed form.

mod common;

use std::path::Path;

use common::*;
use maps_config::{resolve, Config};
use maps_env::{Action, Env, Observation};
use maps_error::{Diagnostic, DynError};
use maps_experiment::{
    pretrain, ActMode, Agent, ExperimentError, Hooks, RunDir, Summary, UpdateKind, UpdateReport,
};
use maps_replay::SequenceBatch;

/// Native environments by id, and two corridors (`corridor-a`, `corridor-b`) for the toy
/// tests.
fn make_any(task: &str, seed: u64) -> Result<Box<dyn Env>, maps_augment::TaskError> {
    match task {
        "corridor-a" | "corridor-b" => Ok(make_env("corridor", seed)?),
        _ => maps_augment::make_task(task, seed),
    }
}

fn pretrain_config(sets: &[&str]) -> Config {
    let mut all: Vec<String> = [
        "pretrain.tasks=[\"microgrid\"]",
        "pretrain.augment=\"P+D\"",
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
    all.extend(sets.iter().map(|s| s.to_string()));
    resolve(&[], &all).unwrap().0
}

fn run_pretrain(
    config: &Config,
    dir: &Path,
    agent: &mut dyn Agent,
) -> Result<Summary, ExperimentError> {
    let run = RunDir::open(dir, config, &provenance())?;
    pretrain(config, &run, agent, &make_any, Hooks::default())
}

#[test]
fn maps_pretraining_prefills_then_updates_the_world_model_with_metrics_per_augmentation() {
    let dir = temp_dir("pretrain-maps");
    let c = pretrain_config(&["pretrain.tasks=[\"microgrid\", \"microgrid+hflip\"]"]);
    let mut agent = CountingAgent::new();
    let s = run_pretrain(&c, &dir, &mut agent).unwrap();

    // 300 random steps per task, both tasks stepped together; then 60 world-model updates
    // and no acting.
    assert_eq!((s.step, s.updates), (600, 60));
    assert_eq!(agent.kinds, (0, 60));
    assert_eq!(agent.act_train, 0);
    let log = read(&dir, "log.txt");
    assert!(log.contains("prefill done: 600 random steps"), "{log}");

    // One line every 10 updates; each counts its 10 × 6 sequences over the augmentations
    // (and the identity), and reports the loss terms per augmentation.
    let metrics = metrics_without_timing(&dir);
    let lines: Vec<&serde_json::Value> = metrics
        .iter()
        .filter(|m| m.get("progress/updates").is_some())
        .collect();
    assert_eq!(lines.len(), 6);
    for line in &lines {
        let m = line.as_object().unwrap();
        let sequences: f64 = m
            .iter()
            .filter(|(k, _)| k.starts_with("aug/") && k.ends_with("/sequences"))
            .map(|(_, v)| v.as_f64().unwrap())
            .sum();
        assert_eq!(sequences, 60.0, "{line}");
        for (k, _) in m.iter().filter(|(k, _)| k.ends_with("/sequences")) {
            let term = k.replace("/sequences", "/obs_sum");
            assert!(m.contains_key(&term), "{term} missing in {line}");
        }
    }
    let names: std::collections::BTreeSet<String> = lines
        .iter()
        .flat_map(|l| l.as_object().unwrap().keys().cloned())
        .filter(|k| k.ends_with("/sequences"))
        .collect();
    assert!(names.contains("aug/identity/sequences"), "{names:?}");
    assert!(
        names.len() >= 6,
        "several augmentations were drawn: {names:?}"
    );

    // Episodes of both tasks are in the record, and the replay stored grid records.
    let episodes = read(&dir, "episodes.csv");
    assert!(episodes.contains(",microgrid+hflip"), "{episodes}");
    let state: serde_json::Value =
        serde_json::from_str(&read(&dir, "checkpoint/state.json")).unwrap();
    assert_eq!(state["phase"], "pretrain");
    assert_eq!(state["drivers"].as_array().unwrap().len(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn naive_pretraining_sees_only_clean_sequences() {
    let dir = temp_dir("pretrain-naive");
    let c = pretrain_config(&["pretrain.method=\"naive\""]);
    let mut agent = CountingAgent::new();
    run_pretrain(&c, &dir, &mut agent).unwrap();
    let metrics = metrics_without_timing(&dir);
    let augs: std::collections::BTreeSet<&String> = metrics
        .iter()
        .flat_map(|m| m.as_object().unwrap().keys())
        .filter(|k| k.starts_with("aug/") && k.ends_with("/sequences"))
        .collect();
    assert_eq!(
        augs.into_iter().collect::<Vec<_>>(),
        ["aug/identity/sequences"]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn online_pretraining_collects_with_the_agent_between_full_updates() {
    let dir = temp_dir("pretrain-online");
    let c = pretrain_config(&[
        "pretrain.collect=\"online\"",
        "pretrain.behavior=true",
        "pretrain.updates=20",
        "pretrain.eval_every=10",
        "train.train_every=5",
    ]);
    let mut agent = CountingAgent::new();
    let s = run_pretrain(&c, &dir, &mut agent).unwrap();
    // The prefill, then 5 agent steps before each of the 20 updates.
    assert_eq!((s.step, s.updates), (300 + 20 * 5, 20));
    assert_eq!(agent.kinds, (20, 0));
    assert_eq!(agent.act_train, 100);
    // Evaluations at updates 0, 10 and 20.
    let evals: Vec<f64> = metrics_without_timing(&dir)
        .iter()
        .filter(|m| m.get("eval/return_mean").is_some())
        .map(|m| m["progress/updates"].as_f64().unwrap())
        .collect();
    assert_eq!(evals, [0.0, 10.0, 20.0]);
    // Online collection without the actor-critic trained is refused by the configuration.
    let e = resolve(&[], &["pretrain.collect=\"online\"".into()]).unwrap_err();
    assert!(e.to_string().contains("pretrain.behavior"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_killed_pretraining_run_resumes_to_the_same_result() {
    quiet_kills();
    let c = pretrain_config(&[]);
    let whole = temp_dir("pretrain-whole");
    let mut a = CountingAgent::new();
    run_pretrain(&c, &whole, &mut a).unwrap();

    // Killed at update 45, between the checkpoints of updates 40 and 60.
    let parts = temp_dir("pretrain-parts");
    let run = RunDir::open(&parts, &c, &provenance()).unwrap();
    let mut killed = CountingAgent::new();
    killed.kill_at_update = Some(45);
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let _ = pretrain(&c, &run, &mut killed, &make_any, Hooks::default());
    }));
    assert!(result.is_err(), "the run was not killed");
    // The killed process's lock goes with it.
    drop(run);
    let mut b = CountingAgent::new();
    let s = run_pretrain(&c, &parts, &mut b).unwrap();
    assert_eq!(s.resumed_from, Some(40));
    assert_eq!(s.updates, 60);
    // The resumed agent restarted from the checkpoint's copy: 40 updates there, 20 here.
    assert_eq!(b.train_calls, a.train_calls);
    // The same batches in the same order: every metrics line (batch contents per
    // augmentation included) is identical.
    assert_eq!(
        metrics_without_timing(&whole),
        metrics_without_timing(&parts)
    );
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));
    std::fs::remove_dir_all(&whole).unwrap();
    std::fs::remove_dir_all(&parts).unwrap();
}

/// A one-parameter "world model": each task `k` pulls θ towards its target `c_k` by gradient
/// descent on `(θ − c_k)²` with step `ALPHA`, so `k` inner steps give
/// `θ' = c + (θ − c)(1 − 2·ALPHA)^k` in closed form.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct ToyAgent {
    theta: f64,
    snapshot: Option<f64>,
    /// The task of every update's batch.
    tasks: Vec<u16>,
}

const ALPHA: f64 = 0.1;
const TARGETS: [f64; 2] = [1.0, -3.0];

impl Agent for ToyAgent {
    fn act(&mut self, _mode: ActMode, obs: &[Observation], _first: &[bool]) -> Vec<Action> {
        vec![0; obs.len()]
    }
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport {
        assert_eq!(kind, UpdateKind::WorldModel);
        let task = batch.task[0];
        assert!(batch.task.iter().all(|&t| t == task), "one task per batch");
        self.tasks.push(task);
        let c = TARGETS[task as usize];
        self.theta -= ALPHA * 2.0 * (self.theta - c);
        UpdateReport::default()
    }
    fn save(&self, dir: &Path) -> Result<(), DynError> {
        let bytes = serde_json::to_vec(self).map_err(fake)?;
        std::fs::write(dir.join("toy.json"), bytes).map_err(fake)
    }
    fn load(&mut self, dir: &Path) -> Result<(), DynError> {
        let bytes = std::fs::read(dir.join("toy.json")).map_err(fake)?;
        *self = serde_json::from_slice(&bytes).map_err(fake)?;
        Ok(())
    }
    fn snapshot(&mut self, _kind: UpdateKind) {
        self.snapshot = Some(self.theta);
    }
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError> {
        let theta = self
            .snapshot
            .take()
            .ok_or_else(|| fake(FakeError::NoSnapshot))?;
        self.theta = theta + epsilon * (self.theta - theta);
        Ok(())
    }
}

#[test]
fn reptile_moves_towards_the_inner_result_by_an_annealed_step() {
    let dir = temp_dir("reptile");
    // 14 updates in outer steps of 4: three full ones and a last one of 2.
    let c = pretrain_config(&[
        "pretrain.method=\"reptile\"",
        "pretrain.tasks=[\"corridor-a\", \"corridor-b\"]",
        "pretrain.augment=\"none\"",
        "pretrain.prefill=40",
        "pretrain.updates=14",
        "pretrain.reptile.inner_steps=4",
        "pretrain.reptile.epsilon_start=0.9",
        "pretrain.reptile.epsilon_end=0.1",
        "train.length=5",
    ]);
    let mut agent = ToyAgent {
        theta: 5.0,
        snapshot: None,
        tasks: vec![],
    };
    let s = run_pretrain(&c, &dir, &mut agent).unwrap();
    assert_eq!(s.updates, 14);

    // Replay the outer steps in closed form with the tasks the loop chose.
    let sizes = [4, 4, 4, 2];
    let mut theta = 5.0f64;
    let mut at = 0;
    let mut epsilons = Vec::new();
    for (outer, &k) in sizes.iter().enumerate() {
        let tasks = &agent.tasks[at..at + k];
        assert!(
            tasks.iter().all(|&t| t == tasks[0]),
            "one task per outer step: {tasks:?}"
        );
        let target = TARGETS[tasks[0] as usize];
        let inner = target + (theta - target) * (1.0 - 2.0 * ALPHA).powi(k as i32);
        let epsilon = 0.9 + (0.1 - 0.9) * outer as f64 / 4.0;
        theta += epsilon * (inner - theta);
        epsilons.push(epsilon);
        at += k;
    }
    assert!(
        (agent.theta - theta).abs() < 1e-12,
        "{} vs {theta}",
        agent.theta
    );
    assert!(agent.snapshot.is_none());
    // Both tasks were drawn in these four outer steps (fixed seed).
    assert!(
        agent.tasks.contains(&0) && agent.tasks.contains(&1),
        "{:?}",
        agent.tasks
    );
    // ε is logged with the metrics.
    let logged: Vec<f64> = metrics_without_timing(&dir)
        .iter()
        .filter_map(|m| m.get("train/reptile_epsilon")?.as_f64())
        .collect();
    assert!(!logged.is_empty());
    assert!(epsilons.iter().all(|e| (0.1..=0.9).contains(e)));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_prefill_too_short_for_a_sequence_is_a_clear_error() {
    let dir = temp_dir("pretrain-short");
    let c = pretrain_config(&["pretrain.prefill=5", "train.length=8"]);
    let e = run_pretrain(&c, &dir, &mut CountingAgent::new()).unwrap_err();
    assert!(matches!(e, ExperimentError::NoSequences { .. }), "{e}");
    assert!(e.is_usage());
    assert!(
        e.hint().is_some_and(|h| h.contains("pretrain.prefill")),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn grids_of_different_sizes_cannot_share_a_maps_replay() {
    let dir = temp_dir("pretrain-sizes");
    // Both give 7×7×3 views, but their grid records (what augmentations redraw from) differ.
    let c = pretrain_config(&["pretrain.tasks=[\"microgrid\", \"MiniGrid-DoorKey-6x6-v0\"]"]);
    let e = run_pretrain(&c, &dir, &mut CountingAgent::new()).unwrap_err();
    assert!(matches!(e, ExperimentError::Tasks { .. }), "{e}");
    assert!(e.to_string().contains("grid worlds of one size"), "{e}");
    assert!(e.is_usage());
    // Naive pre-training stores no records: the two sizes pre-train together.
    let naive = pretrain_config(&[
        "pretrain.tasks=[\"microgrid\", \"MiniGrid-DoorKey-6x6-v0\"]",
        "pretrain.method=\"naive\"",
        "pretrain.updates=5",
    ]);
    let dir2 = temp_dir("pretrain-sizes-naive");
    run_pretrain(&naive, &dir2, &mut CountingAgent::new()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::remove_dir_all(&dir2).unwrap();
}
