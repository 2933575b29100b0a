//! Synthetic run directories written the way the training loop writes them.

#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};

/// One synthetic run.
pub struct FakeRun<'a> {
    pub task: &'a str,
    pub seed: u64,
    pub label: Option<&'a str>,
    pub kind: Option<&'a str>,
    /// Components of transfer.json, when the run is a fine-tuning run.
    pub components: Option<&'a [&'a str]>,
    /// `train.prefill` (also written: `train.steps`, the last evaluation step;
    /// `train.eval_every`, the spacing of the first two evaluations; `train.eval_episodes` 2).
    pub prefill: u64,
    /// (step, mean greedy return) of each evaluation.
    pub evals: Vec<(u64, f64)>,
}

impl FakeRun<'_> {
    /// Writes the run into `dir` (created) and returns it.
    pub fn write(&self, dir: &Path) -> PathBuf {
        fs::create_dir_all(dir).unwrap();
        let label = self
            .label
            .map_or(String::new(), |l| format!("label = \"{l}\"\n"));
        fs::write(
            dir.join("config.toml"),
            format!(
                "# The resolved configuration of this run, written by `maps train`.\n\n{label}seed = {}\n\n[env]\ntask = \"{}\"\n\n[train]\nsteps = {}\nprefill = {}\neval_every = {}\neval_episodes = 2\n",
                self.seed,
                self.task,
                self.evals.last().map_or(0, |e| e.0),
                self.prefill,
                self.evals.get(1).map_or(0, |e| e.0)
            ),
        )
        .unwrap();
        let kind = self
            .kind
            .map_or(String::new(), |k| format!(",\n  \"kind\": \"{k}\""));
        fs::write(
            dir.join("run.json"),
            format!("{{\n  \"command\": [\"maps\", \"train\"],\n  \"version\": \"0.1.0\"{kind},\n  \"git_commit\": \"{COMMIT}\",\n  \"git_dirty\": false,\n  \"resumes\": []\n}}"),
        )
        .unwrap();
        if let Some(c) = self.components {
            let list = c
                .iter()
                .map(|s| format!("\"{s}\""))
                .collect::<Vec<_>>()
                .join(", ");
            fs::write(
                dir.join("transfer.json"),
                format!("{{\"source_run\": \"runs/pre\", \"source_step\": 1000, \"components\": [{list}], \"frozen\": [], \"loaded\": [\"world_model.encoder.0.weight\"], \"fresh\": []}}"),
            )
            .unwrap();
        }
        let mut metrics = String::new();
        let mut episodes = String::from("step,mode,return,length,task\n");
        let task_field = if self.task.contains(',') {
            format!("\"{}\"", self.task)
        } else {
            self.task.to_string()
        };
        for (i, &(step, ret)) in self.evals.iter().enumerate() {
            if i > 0 {
                metrics.push_str(&format!(
                    "{{\"step\":{step},\"time\":{}.5,\"episode/return\":{},\"perf/env_steps_per_s\":812.4,\"train/model_loss\":1.25}}\n",
                    1000 + step,
                    ret * 0.9
                ));
                episodes.push_str(&format!("{step},train,{},37,{task_field}\n", ret * 0.9));
            }
            metrics.push_str(&format!(
                "{{\"step\":{step},\"time\":{}.75,\"eval/episodes\":2,\"eval/length_mean\":20,\"eval/return_max\":{ret},\"eval/return_mean\":{ret},\"eval/return_min\":{ret},\"eval/return_std\":0,\"perf/eval_seconds\":0.1}}\n",
                1000 + step
            ));
            episodes.push_str(&format!(
                "{step},eval,{ret},20,{task_field}\n{step},eval,{ret},20,{task_field}\n"
            ));
        }
        fs::write(dir.join("metrics.jsonl"), metrics).unwrap();
        fs::write(dir.join("episodes.csv"), episodes).unwrap();
        dir.to_path_buf()
    }
}

/// The commit every [`FakeRun`] names as its build in run.json.
pub const COMMIT: &str = "e704190c0ffee0ddba11ad0be5eed5ca1ab1e000";

/// Records in the run.json of `dir` a resume by the build (`commit`, `dirty`), as
/// `maps train` does when it resumes a run.
pub fn resume_with(dir: &Path, commit: &str, dirty: bool) {
    let path = dir.join("run.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    info["resumes"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({ "git_commit": commit, "git_dirty": dirty }));
    fs::write(&path, serde_json::to_string_pretty(&info).unwrap()).unwrap();
}

/// A deterministic pseudo-random number in [0, 1) from three integers.
pub fn noise(a: u64, b: u64, c: u64) -> f64 {
    let mut x = a
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(b.wrapping_mul(0xbf58_476d_1ce4_e5b9))
        .wrapping_add(c.wrapping_mul(0x94d0_49bb_1331_11eb));
    x ^= x >> 31;
    x = x.wrapping_mul(0xd6e8_feb8_6659_fd93);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

/// A logistic learning curve from `start` to `top`, evaluated every `every` steps up to
/// `steps`, with per-seed noise.
pub fn learning_curve(
    start: f64,
    top: f64,
    half: f64,
    steps: u64,
    every: u64,
    seed: u64,
    salt: u64,
) -> Vec<(u64, f64)> {
    (0..=steps / every)
        .map(|i| {
            let s = i * every;
            let x = s as f64;
            let v = start + (top - start) / (1.0 + (-(x - half) / (half / 4.0)).exp());
            let v = if s == 0 { start } else { v };
            let jitter = (noise(seed, salt, i) - 0.5) * 0.1 * (top - start).abs();
            (s, ((v + jitter) * 1e4).round() / 1e4)
        })
        .collect()
}

/// A learning curve of a grid task: returns stay in [0, 1] as MiniGrid's do.
fn grid_curve(start: f64, top: f64, half: f64, seed: u64, salt: u64) -> Vec<(u64, f64)> {
    learning_curve(start, top, half, 50_000, 5_000, seed, salt)
        .into_iter()
        .map(|(s, v)| (s, v.clamp(0.0, 1.0)))
        .collect()
}

/// The synthetic experiment of the report tests: two grid tasks with scratch, a world-model
/// transfer and a labelled MAPS method, 4 seeds each; a pre-training run; Space Invaders with
/// scratch and a labelled pre-trained method, 3 seeds each.
pub fn experiment(root: &Path) {
    let grid: &[(&str, u64)] = &[("microgrid", 1), ("microgrid+hflip", 2)];
    for &(task, salt) in grid {
        let slug = task.replace('+', "-");
        for seed in 0..4 {
            FakeRun {
                task,
                seed,
                label: None,
                kind: Some("train"),
                components: None,
                // Scratch fine-tunes with a longer prefill on one task: a figure whose arms
                // trained differently, which the report warns about.
                prefill: if salt == 2 { 20_000 } else { 5_000 },
                evals: grid_curve(0.0, 0.93, 30_000.0, seed, salt),
            }
            .write(&root.join(format!("scratch/{slug}/seed{seed}")));
            FakeRun {
                task,
                seed,
                label: None,
                kind: Some("finetune"),
                components: Some(&["S", "P", "R"]),
                prefill: 5_000,
                evals: grid_curve(0.35, 0.95, 15_000.0, seed, salt + 10),
            }
            .write(&root.join(format!("wm/{slug}/seed{seed}")));
            FakeRun {
                task,
                seed,
                label: Some("maps-P+D"),
                kind: Some("finetune"),
                components: Some(&["S", "P", "R"]),
                prefill: 5_000,
                evals: grid_curve(0.5, 0.96, 10_000.0, seed, salt + 20),
            }
            .write(&root.join(format!("maps/{slug}/seed{seed}")));
        }
    }
    // One run of one task resumed by another build, with uncommitted changes: the report warns.
    resume_with(
        &root.join("maps/microgrid-hflip/seed3"),
        "8377505aaaabbbbccccddddeeeeffff000011112",
        true,
    );
    FakeRun {
        task: "microgrid",
        seed: 0,
        label: None,
        kind: Some("pretrain"),
        components: None,
        prefill: 5_000,
        evals: learning_curve(0.0, 0.9, 20_000.0, 40_000, 10_000, 0, 5)
            .into_iter()
            .map(|(s, v)| (s, v.clamp(0.0, 1.0)))
            .collect(),
    }
    .write(&root.join("pretrain/microgrid/seed0"));
    for seed in 0..3 {
        let task = "gym:ALE/SpaceInvaders-v5";
        FakeRun {
            task,
            seed,
            label: None,
            kind: Some("train"),
            components: None,
            prefill: 5_000,
            evals: learning_curve(150.0, 1100.0, 2_000_000.0, 5_000_000, 500_000, seed, 30),
        }
        .write(&root.join(format!("atari/scratch/seed{seed}")));
        FakeRun {
            task,
            seed,
            label: Some("single-task"),
            kind: Some("finetune"),
            components: Some(&["S", "P", "R", "decoder"]),
            prefill: 5_000,
            evals: learning_curve(300.0, 1400.0, 1_500_000.0, 5_000_000, 500_000, seed, 40),
        }
        .write(&root.join(format!("atari/single/seed{seed}")));
    }
}

/// A run in memory (no directory): `label` is its method; evaluations at the given (step,
/// return) points; `train.prefill` 5000 and `train.eval_episodes` 10, no `train.eval_every`.
pub fn mem_run(
    task: &str,
    label: &str,
    seed: u64,
    budget: Option<u64>,
    evals: &[(u64, f64)],
) -> maps_eval::Run {
    maps_eval::Run {
        dir: PathBuf::from(format!("runs/{label}/{seed}")),
        seed,
        task: task.to_string(),
        label: label.to_string(),
        budget,
        prefill: Some(5000),
        eval_every: None,
        eval_episodes: Some(10),
        kind: None,
        builds: vec![maps_eval::run::Build {
            commit: Some(COMMIT.to_string()),
            dirty: Some(false),
        }],
        transfer: None,
        metrics: evals
            .iter()
            .map(|&(step, r)| maps_eval::run::MetricRow {
                step,
                time: None,
                values: [("eval/return_mean".to_string(), r)].into_iter().collect(),
            })
            .collect(),
        episodes: Vec::new(),
        warnings: Vec::new(),
    }
}
