//! The fake environment, agent and helpers the loop tests share.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use maps_config::{resolve, Config};
use maps_env::registry::RegistryError;
use maps_env::{Action, ActionSpace, Env, EnvError, ObsKind, Observation, ObservationSpace, Step};
use maps_error::{Diagnostic, DynError, ExitClass};
use maps_experiment::{
    train, ActMode, Agent, Build, ExperimentError, Hooks, Provenance, RunDir, Summary, UpdateKind,
    UpdateReport,
};
use maps_replay::{Rng, SequenceBatch};

/// A corridor of `LEN` cells: action 1 moves right, 0 left, anything else stays. Reaching the
/// right end terminates with reward 1; `MAX` steps truncate. The start cell comes from the
/// reset seed, so episodes depend on seeds like MiniGrid's layouts do.
pub struct Corridor {
    pos: usize,
    t: usize,
    rng: Rng,
}

pub const LEN: usize = 6;
pub const MAX: usize = 12;

impl Corridor {
    fn obs(&self) -> Observation {
        let mut data = vec![0u8; LEN];
        data[self.pos] = 255;
        data[0] = data[0].wrapping_add(self.t as u8);
        Observation::new(ObsKind::Symbolic, [1, LEN, 1], data)
    }
}

impl Env for Corridor {
    fn id(&self) -> &str {
        "corridor"
    }
    fn observation_space(&self) -> ObservationSpace {
        ObservationSpace {
            kind: ObsKind::Symbolic,
            shape: [1, LEN, 1],
            high: 255,
        }
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace { n: 3 }
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        if let Some(seed) = seed {
            self.rng = Rng::new(seed);
        }
        self.pos = self.rng.index(LEN - 1);
        self.t = 0;
        Ok(self.obs())
    }
    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        match action {
            0 => self.pos = self.pos.saturating_sub(1),
            1 => self.pos = (self.pos + 1).min(LEN - 1),
            2 => {}
            _ => return Err(EnvError::InvalidAction { action, n: 3 }),
        }
        self.t += 1;
        let terminated = self.pos == LEN - 1;
        Ok(Step {
            obs: self.obs(),
            reward: if terminated { 1.0 } else { 0.0 },
            terminated,
            truncated: self.t >= MAX,
        })
    }
}

pub fn make_env(task: &str, seed: u64) -> Result<Box<dyn Env>, RegistryError> {
    if task != "corridor" {
        return Err(RegistryError::UnknownId {
            id: task.to_string(),
            suggestion: Some("corridor".into()),
        });
    }
    Ok(Box::new(Corridor {
        pos: 0,
        t: 0,
        rng: Rng::new(seed),
    }))
}

/// What the fake agents' save, load and interpolate fail with.
#[derive(Debug, thiserror::Error)]
pub enum FakeError {
    #[error("cannot access the fake agent's file")]
    Io(#[from] std::io::Error),
    #[error("the fake agent's file is not valid JSON")]
    Json(#[from] serde_json::Error),
    #[error("no snapshot to interpolate from")]
    NoSnapshot,
}

impl Diagnostic for FakeError {
    fn hint(&self) -> Option<String> {
        None
    }
    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

/// `e` as an agent's error.
pub fn fake(e: impl Into<FakeError>) -> DynError {
    DynError::new(e.into())
}

/// The test agent: random actions from its own saved generator, counts its calls, and
/// reports a metric computed from each batch's contents (so a resumed run that samples other
/// batches shows up in metrics.jsonl). Never used outside tests.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct CountingAgent {
    pub rng_seed: u64,
    pub draws: u64,
    pub train_calls: u64,
    pub act_train: u64,
    pub act_eval: u64,
    /// Updates of each kind: (full, world model only).
    pub kinds: (u64, u64),
    /// Snapshots taken and interpolations made (Reptile).
    pub snapshots: u64,
    pub epsilons: Vec<f64>,
    /// Panics (a simulated kill) when `act_train` reaches this count.
    #[serde(skip)]
    pub kill_at: Option<u64>,
    /// Panics (a simulated kill) when `train_calls` reaches this count.
    #[serde(skip)]
    pub kill_at_update: Option<u64>,
    /// Reports a NaN loss at this update (a diverged update).
    #[serde(skip)]
    pub nan_at_update: Option<u64>,
}

impl CountingAgent {
    pub fn new() -> Self {
        CountingAgent {
            rng_seed: 99,
            draws: 0,
            train_calls: 0,
            act_train: 0,
            act_eval: 0,
            kinds: (0, 0),
            snapshots: 0,
            epsilons: Vec::new(),
            kill_at: None,
            kill_at_update: None,
            nan_at_update: None,
        }
    }
}

impl Agent for CountingAgent {
    fn act(&mut self, mode: ActMode, obs: &[Observation], _is_first: &[bool]) -> Vec<Action> {
        match mode {
            ActMode::Train => {
                self.act_train += obs.len() as u64;
                if self.kill_at.is_some_and(|k| self.act_train >= k) {
                    panic!("killed");
                }
            }
            ActMode::Eval => self.act_eval += obs.len() as u64,
        }
        obs.iter()
            .map(|_| {
                self.draws += 1;
                // Mostly right, so that episodes end by termination as well as truncation.
                let u = Rng::derive(self.rng_seed, "act", self.draws).index(4);
                if mode == ActMode::Eval {
                    1
                } else {
                    u.min(2)
                }
            })
            .collect()
    }
    fn update(&mut self, batch: &SequenceBatch, kind: UpdateKind) -> UpdateReport {
        self.train_calls += 1;
        if self.kill_at_update.is_some_and(|k| self.train_calls >= k) {
            panic!("killed");
        }
        match kind {
            UpdateKind::Full => self.kinds.0 += 1,
            UpdateKind::WorldModel => self.kinds.1 += 1,
        }
        let obs: f64 = batch.obs.iter().map(|&b| f64::from(b)).sum();
        let reward: f64 = batch.reward.iter().map(|&r| f64::from(r)).sum();
        let firsts = batch.is_first.iter().filter(|&&f| f).count() as f64;
        // Per sequence: the sum of its observation bytes.
        let per_row = batch.obs.len() / batch.batch.max(1);
        let rows: Vec<f64> = batch
            .obs
            .chunks(per_row.max(1))
            .map(|r| r.iter().map(|&b| f64::from(b)).sum())
            .collect();
        let loss = if self.nan_at_update == Some(self.train_calls) {
            f64::NAN
        } else {
            1.0
        };
        UpdateReport {
            scalars: vec![
                ("model_loss".into(), loss),
                ("obs_sum".into(), obs),
                ("reward_sum".into(), reward),
                ("firsts".into(), firsts),
            ],
            per_sequence: vec![("obs_sum".into(), rows)],
        }
    }
    fn save(&self, dir: &Path) -> Result<(), DynError> {
        let bytes = serde_json::to_vec(self).map_err(fake)?;
        std::fs::write(dir.join("agent.json"), bytes).map_err(fake)
    }
    fn load(&mut self, dir: &Path) -> Result<(), DynError> {
        let bytes = std::fs::read(dir.join("agent.json")).map_err(fake)?;
        *self = serde_json::from_slice(&bytes).map_err(fake)?;
        Ok(())
    }
    fn snapshot(&mut self, _kind: UpdateKind) {
        self.snapshots += 1;
    }
    fn interpolate(&mut self, epsilon: f64) -> Result<(), DynError> {
        if self.snapshots <= self.epsilons.len() as u64 {
            return Err(fake(FakeError::NoSnapshot));
        }
        self.epsilons.push(epsilon);
        Ok(())
    }
}

pub fn config(sets: &[&str]) -> Config {
    let mut all = vec![
        "env.task=corridor".to_string(),
        "train.steps=1000".into(),
        "train.prefill=100".into(),
        "train.prefill_updates=1".into(),
        "train.train_every=10".into(),
        "train.train_steps=2".into(),
        "train.batch=3".into(),
        "train.length=5".into(),
        "train.replay_size=400".into(),
        "train.eval_every=250".into(),
        "train.eval_episodes=2".into(),
        "train.log_every=100".into(),
        "train.save_every=200".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    resolve(&[], &all).unwrap().0
}

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("maps-loop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub fn provenance() -> Provenance {
    Provenance {
        command: vec!["test".into()],
        version: "0".into(),
        device: "none".into(),
        kind: "train".into(),
        build: Build {
            commit: Some("0123abc".into()),
            dirty: Some(false),
        },
    }
}

pub fn run(
    config: &Config,
    dir: &Path,
    agent: &mut CountingAgent,
) -> Result<Summary, ExperimentError> {
    let run = RunDir::open(dir, config, &provenance())?;
    train(config, &run, agent, &make_env, Hooks::default())
}

pub fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

/// metrics.jsonl without the wall-clock fields (time and perf/*), which differ between runs.
pub fn metrics_without_timing(dir: &Path) -> Vec<serde_json::Value> {
    read(dir, "metrics.jsonl")
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let obj = v.as_object_mut().unwrap();
            obj.retain(|k, _| k != "time" && !k.starts_with("perf/"));
            v
        })
        .collect()
}

/// Keeps the simulated kills (panics with the message "killed") out of the test output.
pub fn quiet_kills() {
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if info.payload().downcast_ref::<&str>() != Some(&"killed") {
                default(info);
            }
        }));
    });
}
