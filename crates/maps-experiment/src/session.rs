//! The loop core every phase stands on: a [`Session`] owns a run's environments (one
//! [`Driver`] per task), its replay and the replay's copy on disk, the record files, the loop
//! state with its clocks, and the rate meter. A phase (`train`, `pretrain`, Reptile) is a
//! short loop over the session's steps — [`Session::collect`], [`Session::update`],
//! [`Session::evaluate`], [`Session::maybe_open_loop_image`], [`Session::tick`] — and
//! [`Session::finish`].
//!
//! Opening a session on a run directory with a checkpoint resumes it: the agent, the replay,
//! the record files, the environments' running episodes and every counter and clock come back
//! as they were, so the phase continues exactly as an uninterrupted run would. [`Session::open`]
//! goes in steps: the environment pools (`Pools`), the replay and its log (`Store`), then
//! `resume` from the checkpoint or `start` afresh.
//!
//! The loop state ([`LoopState`], `checkpoint/state.json`) is the session's own: a phase reads
//! its counters ([`Session::step`], [`Session::updates`], [`Session::outer_steps`]), asks what
//! is due ([`Session::train_due`], [`Session::prefill_updates_due`],
//! [`Session::prefill_saved`]) and has the agent take Reptile's steps
//! ([`Session::snapshot`], [`Session::outer_step`]) through methods.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use maps_config::Config;
use maps_env::seed::{derive_seed, purpose};
use maps_env::{Action, Observation, ObservationSpace};
use maps_replay::{Replay, ReplayConfig, ReplayError, Rng, StepRecord, StreamKey, TaskSampling};
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Agent, UpdateKind};
use crate::batches::Batches;
use crate::checkpoint::{self, agent_dir, Found};
use crate::driver::{Driver, DriverSpec, DriverState, EpisodeEnd};
use crate::error::ExperimentError;
use crate::eval::{evaluate, ReturnStats};
use crate::meter::Meter;
use crate::metrics::Recorder;
use crate::pool::{EnvFactory, EnvPool};
use crate::reconstruction::{
    open_loop_image, OPEN_LOOP_CONTEXT, OPEN_LOOP_SEQUENCES, OPEN_LOOP_TAG,
};
use crate::replay_log::ReplayLog;
use crate::run_dir::RunDir;
use crate::state::{Clocks, LoopState, Pending};

/// What the loop is doing, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Acting with the random policy before the first update.
    Prefill,
    /// Acting with the agent and updating it.
    Train,
    /// Pre-training updates.
    Pretrain,
    /// Running evaluation episodes.
    Eval,
    /// Finished.
    Done,
}

/// What a progress display counts towards its total.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Unit {
    /// Agent steps (`maps train`).
    Steps,
    /// Updates (`maps pretrain`).
    Updates,
}

/// A snapshot of the loop for progress displays.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    pub phase: Phase,
    pub step: u64,
    pub updates: u64,
    /// The budget, in `unit`s.
    pub total: u64,
    pub unit: Unit,
    pub train_episodes: u64,
    /// Return of the last finished training episode.
    pub last_return: Option<f64>,
    /// Mean return of the last evaluation.
    pub last_eval_return: Option<f64>,
    /// Agent steps per second over the last few seconds.
    pub env_steps_per_s: f64,
    /// Updates per second over the last few seconds.
    pub updates_per_s: f64,
}

impl Progress {
    /// How far the run is, in `unit`s.
    pub fn position(&self) -> u64 {
        match self.unit {
            Unit::Steps => self.step,
            Unit::Updates => self.updates,
        }
    }
}

/// Optional connections of the loop to its caller.
#[derive(Default)]
pub struct Hooks<'a> {
    /// Called with the loop's state at most every 50 ms while it runs, and always when an
    /// evaluation starts and when the phase ends.
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    /// When this becomes true the loop writes a checkpoint and returns (Ctrl-C, SIGTERM).
    pub stop: Option<&'a AtomicBool>,
}

impl std::fmt::Debug for Hooks<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hooks")
            .field("progress", &self.progress.is_some())
            .field("stop", &self.stop)
            .finish()
    }
}

/// How a phase ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub step: u64,
    pub updates: u64,
    pub train_episodes: u64,
    pub last_eval: Option<ReturnStats>,
    /// Where the run resumed from (in the session's unit), if it resumed.
    pub resumed_from: Option<u64>,
    /// The loop stopped early because [`Hooks::stop`] was set.
    pub stopped: bool,
}

/// How a phase opens its session.
#[derive(Clone, Debug)]
pub struct SessionSpec {
    /// The phase's name, stored in the checkpoint: a run directory of one phase is never
    /// resumed by another.
    pub phase: &'static str,
    /// The tasks the drivers collect on, in replay task order.
    pub tasks: Vec<String>,
    /// Store each step's auxiliary record (sequence-form augmentations need it).
    pub aux: bool,
    /// The clocks of a fresh run.
    pub clocks: Clocks,
    /// The budget, for progress displays and log lines.
    pub total: u64,
    pub unit: Unit,
}

/// How the environments act in [`Session::collect`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// Uniformly random actions, derived from (run seed, step), as DreamerV2's prefill.
    Random,
    /// The agent's sampled policy.
    Agent,
}

/// A run's environments, replay, records and loop state (see the module docs).
pub struct Session<'a> {
    config: &'a Config,
    run: &'a RunDir,
    agent: &'a mut dyn Agent,
    drivers: Vec<Driver>,
    eval_pools: Vec<Box<dyn EnvPool>>,
    store: Store,
    rec: Recorder,
    state: LoopState,
    meter: Meter,
    hooks: Hooks<'a>,
    spec: SessionSpec,
    resumed_from: Option<u64>,
    /// The step of the newest checkpoint on disk.
    last_saved_step: Option<u64>,
}

impl std::fmt::Debug for Session<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("run", &self.run.root())
            .field("phase", &self.spec.phase)
            .field("tasks", &self.spec.tasks)
            .field("step", &self.state.step)
            .field("updates", &self.state.updates)
            .finish()
    }
}

impl<'a> Session<'a> {
    /// Opens the session of `run`: builds `train.envs` environments per task (and one per task
    /// for evaluation) and the replay, then resumes from the run's checkpoint or starts afresh.
    pub fn open(
        config: &'a Config,
        run: &'a RunDir,
        agent: &'a mut dyn Agent,
        envs: &dyn EnvFactory,
        spec: SessionSpec,
        hooks: Hooks<'a>,
    ) -> Result<Self, ExperimentError> {
        let pools = Pools::make(config, envs, &spec)?;
        let mut store = Store::new(config, run, &spec.tasks, pools.space, pools.aux_len)?;
        let train = TrainPools {
            pools: pools.train,
            tasks: &spec.tasks,
            seed: config.seed,
            aux: pools.aux_len > 0,
        };
        let mut opened = match checkpoint::find(run.root())? {
            Some(found) => resume(found, run, agent, &spec, train, &mut store)?,
            None => {
                let state = LoopState::fresh(
                    spec.phase,
                    &spec.tasks,
                    pools.space.kind.name(),
                    pools.space.shape,
                    pools.actions,
                    spec.clocks.clone(),
                );
                start(run, state, train, &mut store)?
            }
        };
        opened.log_start(&spec, config.seed)?;
        let Opened {
            state,
            drivers,
            rec,
            resumed_from,
            ..
        } = opened;
        Ok(Session {
            config,
            run,
            agent,
            drivers,
            eval_pools: pools.eval,
            store,
            rec,
            meter: Meter::new(state.step, state.updates),
            last_saved_step: resumed_from.map(|_| state.step),
            state,
            hooks,
            spec,
            resumed_from,
        })
    }

    /// Agent steps taken, all tasks and environments together.
    pub fn step(&self) -> u64 {
        self.state.step
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.state.updates
    }

    /// Training's first updates: true once in a run, the first time it is asked (when the
    /// prefill is over and `train.prefill_updates` updates are due); the checkpoint remembers
    /// it.
    pub fn prefill_updates_due(&mut self) -> bool {
        !std::mem::replace(&mut self.state.prefill_updates_done, true)
    }

    /// Whether the train clock fires at the current step (then `train.train_steps` updates
    /// are due).
    pub fn train_due(&mut self) -> bool {
        self.state.clocks.train.fire(self.state.step)
    }

    /// Whether pre-training's prefill has been logged and checkpointed
    /// ([`Self::save_prefill`]).
    pub fn prefill_saved(&self) -> bool {
        self.state.prefill_saved
    }

    /// Closes pre-training's prefill: marks it done, logs `line` and writes a checkpoint, so
    /// that a resumed run never redoes it.
    pub fn save_prefill(&mut self, line: &str) -> Result<(), ExperimentError> {
        self.state.prefill_saved = true;
        self.log(line)?;
        self.save()
    }

    /// Reptile's outer steps done.
    pub fn outer_steps(&self) -> u64 {
        self.state.outer_steps
    }

    /// Reptile: the agent remembers the parameters an update of `kind` trains (θ).
    pub fn snapshot(&mut self, kind: UpdateKind) {
        self.agent.snapshot(kind);
    }

    /// Reptile's outer step: θ ← θ + ε(θ' − θ) from the snapshot, counted, and ε noted for
    /// the next metrics line as `train/reptile_epsilon`.
    pub fn outer_step(&mut self, epsilon: f64) -> Result<(), ExperimentError> {
        self.agent
            .interpolate(epsilon)
            .map_err(|source| ExperimentError::AgentOp {
                action: "make Reptile's outer step",
                source,
            })?;
        self.state.outer_steps += 1;
        self.note("reptile_epsilon", epsilon);
        Ok(())
    }

    /// Where the run is in its unit (steps or updates).
    pub fn at(&self) -> u64 {
        match self.spec.unit {
            Unit::Steps => self.state.step,
            Unit::Updates => self.state.updates,
        }
    }

    /// The tasks' drivers, in task order.
    pub fn drivers(&self) -> &[Driver] {
        &self.drivers
    }

    /// Agent steps one round of [`Self::collect`] takes (every environment of every task).
    pub fn round(&self) -> u64 {
        self.drivers.iter().map(|d| d.len() as u64).sum()
    }

    /// One action for every environment of every task (one agent call for all of them, so
    /// that each environment keeps its own recurrent state), one step each; finished
    /// episodes are recorded and restart.
    pub fn collect(&mut self, policy: Policy) -> Result<(), ExperimentError> {
        let total = self.round() as usize;
        let actions: Vec<Action> = match policy {
            Policy::Random => random_actions(
                self.config.seed,
                self.state.step,
                total,
                self.drivers[0].num_actions(),
            ),
            Policy::Agent if self.drivers.len() == 1 => {
                let d = &self.drivers[0];
                self.agent.act(ActMode::Train, d.obs(), d.is_first())
            }
            Policy::Agent => {
                let obs: Vec<Observation> = self
                    .drivers
                    .iter()
                    .flat_map(|d| d.obs().iter().cloned())
                    .collect();
                let first: Vec<bool> = self
                    .drivers
                    .iter()
                    .flat_map(|d| d.is_first().iter().copied())
                    .collect();
                self.agent.act(ActMode::Train, &obs, &first)
            }
        };
        if actions.len() != total {
            return Err(ExperimentError::AgentContract {
                got: actions.len(),
                expected: total,
            });
        }
        let store = &mut self.store;
        let mut offset = 0;
        let mut ended: Vec<(usize, EpisodeEnd)> = Vec::new();
        for (k, d) in self.drivers.iter_mut().enumerate() {
            let n = d.len();
            let sink = &mut |key, step: &StepRecord<'_>| store.add(key, step);
            for e in d.step(&actions[offset..offset + n], sink)? {
                ended.push((k, e));
            }
            offset += n;
        }
        self.state.step += total as u64;
        for (k, e) in ended {
            self.record_episode(k, &e)?;
        }
        Ok(())
    }

    fn record_episode(&mut self, task: usize, e: &EpisodeEnd) -> Result<(), ExperimentError> {
        let s = &mut self.state;
        s.train_episodes += 1;
        s.last_return = Some(e.ret);
        s.pending.episodes += 1;
        s.pending.return_sum += e.ret;
        s.pending.length_sum += e.length;
        self.rec
            .episode(s.step, "train", e.ret, e.length, &self.spec.tasks[task])
    }

    /// One update of `kind` on the next batch of `batches` (batch number
    /// `state.batches_drawn`, so a resumed run draws the same batches). Returns false when the
    /// replay held no full sequence yet and the update was skipped.
    pub fn update(
        &mut self,
        batches: &mut Batches,
        kind: UpdateKind,
    ) -> Result<bool, ExperimentError> {
        let t = &self.config.train;
        let index = self.state.batches_drawn;
        self.state.batches_drawn += 1;
        let Some(drawn) = batches.draw(&self.store.replay, t.batch, t.length, index)? else {
            self.state.pending.skipped += 1;
            return Ok(false);
        };
        let report = self.agent.update(&drawn.batch, kind);
        // A NaN or Inf in a loss or gradient norm stops the run before it goes any further:
        // no checkpoint is written, so the last one (from before it) stays as it was.
        if let Some((term, value)) = report.scalars.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ExperimentError::NonFinite {
                term: term.clone(),
                value: *value,
                step: self.state.step,
                update: self.state.updates + 1,
                last_checkpoint: self.last_saved_step,
            });
        }
        let pending = &mut self.state.pending;
        for (name, value) in report.scalars {
            pending.agent.add(name, value);
        }
        if let Some(labels) = &drawn.labels {
            for (term, values) in &report.per_sequence {
                for (label, value) in labels.iter().zip(values) {
                    pending.per_aug.add(format!("aug/{label}/{term}"), *value);
                }
            }
            for label in labels {
                pending.per_aug.add(format!("aug/{label}/sequences"), 1.0);
            }
        }
        self.state.updates += 1;
        pending.updates += 1;
        Ok(true)
    }

    /// Greedy evaluation on every task when the eval clock fires at `at` (not twice at the
    /// same point: a finished run that is extended made its last evaluation there).
    pub fn maybe_evaluate(&mut self, at: u64) -> Result<(), ExperimentError> {
        if self.state.clocks.eval.fire(at) && self.state.last_eval_at != Some(at) {
            self.evaluate(at)?;
        }
        Ok(())
    }

    /// `train.eval_episodes` greedy episodes on each task, logged as `eval/*` (one task) or
    /// `eval/<task>/*` and the mean over tasks as `eval/return_mean` (several).
    pub fn evaluate(&mut self, at: u64) -> Result<(), ExperimentError> {
        self.report(Phase::Eval, true);
        let started = Instant::now();
        let several = self.spec.tasks.len() > 1;
        let mut means = Vec::new();
        let mut scalars = Vec::new();
        for (k, pool) in self.eval_pools.iter_mut().enumerate() {
            let task = &self.spec.tasks[k];
            let purpose = purpose::for_task(purpose::EVAL_ENV, k);
            let episodes = evaluate(
                self.agent,
                pool.as_mut(),
                self.config.train.eval_episodes,
                self.config.seed,
                &purpose,
                self.state.eval_episodes[k],
                ActMode::Eval,
            )?;
            self.state.eval_episodes[k] += episodes.len() as u64;
            for e in &episodes {
                self.rec
                    .episode(self.state.step, "eval", e.ret, e.length, task)?;
            }
            let Some(stats) = ReturnStats::of(&episodes) else {
                continue;
            };
            let prefix = if several {
                format!("eval/{task}/")
            } else {
                "eval/".to_string()
            };
            scalars.extend([
                (format!("{prefix}return_mean"), stats.mean),
                (format!("{prefix}return_std"), stats.std),
                (format!("{prefix}return_min"), stats.min),
                (format!("{prefix}return_max"), stats.max),
                (format!("{prefix}length_mean"), stats.mean_length),
                (format!("{prefix}episodes"), stats.episodes as f64),
            ]);
            self.rec.log(&format!(
                "eval at step {}{}: return {:.3} ± {:.3} (std, {} episodes, mean length {:.1})",
                self.state.step,
                if several {
                    format!(" on {task}")
                } else {
                    String::new()
                },
                stats.mean,
                stats.std,
                stats.episodes,
                stats.mean_length
            ))?;
            means.push(stats);
        }
        if means.is_empty() {
            return Ok(());
        }
        let overall = if several {
            let mean = means.iter().map(|s| s.mean).sum::<f64>() / means.len() as f64;
            scalars.push(("eval/return_mean".into(), mean));
            ReturnStats { mean, ..means[0] }
        } else {
            means[0]
        };
        scalars.push(("perf/eval_seconds".into(), started.elapsed().as_secs_f64()));
        if self.spec.unit == Unit::Updates {
            scalars.push(("progress/updates".into(), self.state.updates as f64));
        }
        self.rec.metrics(self.state.step, &scalars)?;
        self.state.last_eval_at = Some(at);
        self.state.last_eval = Some(overall);
        self.meter.exclude(started.elapsed());
        Ok(())
    }

    /// The open-loop image of a few replay sequences, `train/openl_image` in the TensorBoard
    /// file, when the video clock fires at `at`: [`OPEN_LOOP_SEQUENCES`] sequences drawn from
    /// (run seed, [`purpose::OPEN_LOOP_SAMPLE`], step), each with the agent's prediction from
    /// its first [`OPEN_LOOP_CONTEXT`] steps ([`open_loop_image`]). Nothing is drawn while the
    /// replay holds no full sequence, or for an agent without a world model; the batches of
    /// the updates and the agent's randomness are untouched, and its time is left out of the
    /// rates.
    pub fn maybe_open_loop_image(&mut self, at: u64) -> Result<(), ExperimentError> {
        let Some(clock) = self.state.clocks.video.as_mut() else {
            return Ok(());
        };
        if !clock.fire(at) {
            return Ok(());
        }
        let started = Instant::now();
        let length = self.config.train.length;
        let mut rng = Rng::derive(self.config.seed, purpose::OPEN_LOOP_SAMPLE, self.state.step);
        let batch = match self
            .store
            .replay
            .sample_batch(OPEN_LOOP_SEQUENCES, length, &mut rng)
        {
            Ok(batch) => batch,
            Err(ReplayError::NotEnoughData { .. }) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        let context = OPEN_LOOP_CONTEXT.min(length.saturating_sub(1)).max(1);
        let Some(reconstructions) = self.agent.reconstruct(&batch, context) else {
            return Ok(());
        };
        let image = open_loop_image(&batch, &reconstructions);
        self.rec.image(self.state.step, OPEN_LOOP_TAG, &image)?;
        self.meter.exclude(started.elapsed());
        Ok(())
    }

    /// The clocks of a loop iteration at `at`: a metrics line, a checkpoint, a progress
    /// report as they fall due; then the stop request. Returns true when the phase must stop
    /// (a checkpoint has been written).
    pub fn tick(&mut self, at: u64, phase: Phase) -> Result<bool, ExperimentError> {
        if self.state.clocks.log.fire(at) {
            self.write_log()?;
        }
        if self.state.clocks.save.fire(at) {
            self.save()?;
        }
        self.report(phase, false);
        if self.stop_requested() {
            self.stop()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Whether the caller asked the loop to stop.
    pub fn stop_requested(&self) -> bool {
        self.hooks.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// Stops on request: a line in log.txt and a checkpoint.
    pub fn stop(&mut self) -> Result<(), ExperimentError> {
        self.rec
            .log(&format!("stopped at step {} on request", self.state.step))?;
        self.save()
    }

    /// The summary of a phase that stopped on request.
    pub fn stopped(&self) -> Summary {
        self.summary(true)
    }

    /// Adds a scalar of the phase's own (Reptile's ε) to the next metrics line, averaged like
    /// the agent's as `train/<name>`.
    pub fn note(&mut self, name: &str, value: f64) {
        self.state.pending.agent.add(name.to_string(), value);
    }

    /// The end of a phase: an evaluation at `at` (when evaluations are on and none ran there),
    /// the last metrics, a checkpoint and a closing line.
    pub fn finish(mut self, at: u64, evaluations: bool) -> Result<Summary, ExperimentError> {
        if evaluations && self.state.last_eval_at != Some(at) {
            self.evaluate(at)?;
        }
        if self.state.pending != Pending::default() {
            self.write_log()?;
        }
        self.state.finished = true;
        self.save()?;
        self.rec.log(&format!(
            "finished: {} steps, {} updates, {} episodes",
            self.state.step, self.state.updates, self.state.train_episodes
        ))?;
        self.report(Phase::Done, true);
        Ok(self.summary(false))
    }

    fn summary(&self, stopped: bool) -> Summary {
        Summary {
            step: self.state.step,
            updates: self.state.updates,
            train_episodes: self.state.train_episodes,
            last_eval: self.state.last_eval,
            resumed_from: self.resumed_from,
            stopped,
        }
    }

    /// Appends a line to log.txt.
    pub fn log(&mut self, message: &str) -> Result<(), ExperimentError> {
        self.rec.log(message)
    }

    /// Writes one metrics line of everything since the previous one.
    pub fn write_log(&mut self) -> Result<(), ExperimentError> {
        let state = &mut self.state;
        let p = std::mem::take(&mut state.pending);
        let mut scalars: Vec<(String, f64)> = p
            .agent
            .iter()
            .map(|(name, sum, n)| (format!("train/{name}"), sum / n as f64))
            .collect();
        for (name, sum, n) in p.per_aug.iter() {
            // Sequence counts are sums; loss terms are means over the sequences.
            let value = if name.ends_with("/sequences") {
                sum
            } else {
                sum / n.max(1) as f64
            };
            scalars.push((name.clone(), value));
        }
        if p.episodes > 0 {
            scalars.push(("episode/return".into(), p.return_sum / p.episodes as f64));
            scalars.push((
                "episode/length".into(),
                p.length_sum as f64 / p.episodes as f64,
            ));
        }
        scalars.push(("episode/count".into(), p.episodes as f64));
        scalars.push(("progress/updates".into(), state.updates as f64));
        scalars.push(("progress/episodes".into(), state.train_episodes as f64));
        scalars.push(("replay/steps".into(), self.store.replay.len() as f64));
        if p.skipped > 0 {
            scalars.push(("progress/skipped_updates".into(), p.skipped as f64));
        }
        let (env_rate, update_rate) = self.meter.since_log(state.step, state.updates);
        scalars.push(("perf/env_steps_per_s".into(), env_rate));
        scalars.push(("perf/updates_per_s".into(), update_rate));
        self.rec.metrics(state.step, &scalars)?;
        let ret = if p.episodes > 0 {
            format!("{:.3}", p.return_sum / p.episodes as f64)
        } else {
            "-".into()
        };
        self.rec.log(&format!(
            "step {}: {} updates, {} episodes (mean return {ret}), {env_rate:.0} steps/s, {update_rate:.1} updates/s",
            state.step, state.updates, state.train_episodes
        ))
    }

    /// Writes a checkpoint: the replay's open chunk closed, the drivers' and files' state,
    /// the agent and the manifest; then the replay chunks that neither this checkpoint nor the
    /// previous one (kept to fall back on) needs are pruned.
    pub fn save(&mut self) -> Result<(), ExperimentError> {
        let state = &mut self.state;
        let capacity = self.config.train.replay_size;
        let previous = state.replay_added;
        state.replay_added = self.store.log.commit()?;
        state.drivers = self.drivers.iter().map(Driver::state).collect();
        state.files = self.rec.sync()?;
        let chunks = self.store.log.live(state.replay_added, capacity)?;
        checkpoint::write(self.run.root(), self.agent, state, &chunks)?;
        self.store.log.prune(previous, capacity)?;
        self.last_saved_step = Some(state.step);
        Ok(())
    }

    /// Sends a progress report to the hook when one is due (always with `force`).
    pub fn report(&mut self, phase: Phase, force: bool) {
        let Some(progress) = self.hooks.progress.as_mut() else {
            return;
        };
        let s = &self.state;
        if let Some((env_rate, update_rate)) = self.meter.tick(s.step, s.updates, force) {
            progress(&Progress {
                phase,
                step: s.step,
                updates: s.updates,
                total: self.spec.total,
                unit: self.spec.unit,
                train_episodes: s.train_episodes,
                last_return: s.last_return,
                last_eval_return: s.last_eval.map(|e| e.mean),
                env_steps_per_s: env_rate,
                updates_per_s: update_rate,
            });
        }
    }

    /// The observation space the tasks share.
    pub fn observation_space(&self) -> ObservationSpace {
        self.store.replay.observation_space()
    }

    /// The replay (every task's steps).
    pub fn replay(&self) -> &Replay {
        &self.store.replay
    }

    /// The training environments of task `k` (for what augmentations need to know).
    pub fn pool(&self, k: usize) -> &dyn EnvPool {
        self.drivers[k].pool()
    }
}

// Opening a session, step by step: the environment pools, the replay and its log (the store),
// then either a resumed or a fresh start of the drivers, the recorder and the loop state.

/// A session's environments before their drivers start: `train.envs` per task for training,
/// one per task for evaluation, and the spaces and record length the tasks share.
struct Pools {
    train: Vec<Box<dyn EnvPool>>,
    eval: Vec<Box<dyn EnvPool>>,
    space: ObservationSpace,
    actions: usize,
    /// The length of every step's auxiliary record (0: none is stored).
    aux_len: usize,
}

impl Pools {
    /// Makes the pools of `spec.tasks`, environment `i` of task K seeded from (run seed,
    /// [`purpose::for_task`] of the purpose and K, `i`), and checks that the tasks share one
    /// observation space and action count (one replay, one agent) and, when `spec.aux`, one
    /// grid-record length.
    fn make(
        config: &Config,
        envs: &dyn EnvFactory,
        spec: &SessionSpec,
    ) -> Result<Pools, ExperimentError> {
        if spec.tasks.is_empty() || spec.tasks.len() > usize::from(u16::MAX) {
            return Err(ExperimentError::Tasks {
                reason: format!("{} tasks", spec.tasks.len()),
            });
        }
        let make = |task: &str, base: &str, k: usize, count: u64| {
            let purpose = purpose::for_task(base, k);
            let seeds: Vec<u64> = (0..count)
                .map(|i| derive_seed(config.seed, &purpose, i))
                .collect();
            envs.make_pool(task, &seeds)
                .map_err(|source| ExperimentError::MakeEnv {
                    task: task.to_string(),
                    source,
                })
        };
        let mut train = Vec::new();
        let mut eval = Vec::new();
        for (k, task) in spec.tasks.iter().enumerate() {
            let envs = config.train.envs as u64;
            train.push(make(task, purpose::MAKE_TRAIN_ENV, k, envs)?);
            eval.push(make(task, purpose::MAKE_EVAL_ENV, k, 1)?);
        }
        let (space, actions) = shared_spaces(&train, &spec.tasks)?;
        let aux_len = if spec.aux {
            shared_record_len(&mut train, &spec.tasks)?
        } else {
            0
        };
        Ok(Pools {
            train,
            eval,
            space,
            actions,
            aux_len,
        })
    }
}

/// The observation space and action count of the first task's pool, which every other task's
/// must have.
fn shared_spaces(
    pools: &[Box<dyn EnvPool>],
    tasks: &[String],
) -> Result<(ObservationSpace, usize), ExperimentError> {
    let space = pools[0].observation_space();
    let actions = pools[0].action_space().n;
    for pool in &pools[1..] {
        if pool.observation_space() != space || pool.action_space().n != actions {
            return Err(ExperimentError::Tasks {
                reason: format!(
                    "`{}` has observations {:?} {:?} and {} actions, `{}` {:?} {:?} and {}; one replay and one agent need the same spaces",
                    tasks[0], space.kind, space.shape, actions,
                    pool.id(), pool.observation_space().kind, pool.observation_space().shape, pool.action_space().n,
                ),
            });
        }
    }
    Ok((space, actions))
}

/// One replay stores one record length: the tasks' grid records must agree (grids of one
/// size), or none has one.
fn shared_record_len(
    pools: &mut [Box<dyn EnvPool>],
    tasks: &[String],
) -> Result<usize, ExperimentError> {
    let lengths = pools
        .iter_mut()
        .zip(tasks)
        .map(|(pool, task)| Ok((task, record_len(pool, task)?)))
        .collect::<Result<Vec<_>, ExperimentError>>()?;
    if let Some((task, len)) = lengths.iter().find(|(_, len)| *len != lengths[0].1) {
        return Err(ExperimentError::Tasks {
            reason: format!(
                "`{}` has grid records of {} bytes and `{task}` of {len}: augmentations that redraw frames need grid worlds of one size in one run",
                lengths[0].0, lengths[0].1
            ),
        });
    }
    Ok(lengths[0].1)
}

/// The length of a task's auxiliary records, read from its first environment after a reset (a
/// grid world's record has a fixed length for its size; 0 for environments without one).
fn record_len(pool: &mut Box<dyn EnvPool>, task: &str) -> Result<usize, ExperimentError> {
    pool.reset(&[(0, 0)])
        .map_err(|source| ExperimentError::Env {
            task: task.to_string(),
            source,
        })?;
    Ok(pool.aux(0).map_or(0, |a| a.len()))
}

/// The replay and its copy on disk: every step goes to both.
#[derive(Debug)]
struct Store {
    replay: Replay,
    log: ReplayLog,
}

impl Store {
    /// The run's replay of `tasks` (`train.replay_size` steps of `space` with records of
    /// `aux_len` bytes) and its log in the run's `replay/`.
    fn new(
        config: &Config,
        run: &RunDir,
        tasks: &[String],
        space: ObservationSpace,
        aux_len: usize,
    ) -> Result<Store, ExperimentError> {
        let t = &config.train;
        let replay_config = ReplayConfig {
            capacity: t.replay_size,
            ends_offset: if t.prioritize_ends { t.length - 1 } else { 0 },
            task_sampling: TaskSampling::Uniform,
        };
        let replay = Replay::new(replay_config, space, aux_len, tasks.to_vec())?;
        let log = ReplayLog::new(&run.replay_dir(), space, aux_len)?;
        Ok(Store { replay, log })
    }

    fn add(&mut self, key: StreamKey, step: &StepRecord<'_>) -> Result<(), ExperimentError> {
        self.replay.add(key, step)?;
        self.log.append(key, step)
    }
}

/// The training pools with what their drivers need to know of the run.
struct TrainPools<'s> {
    pools: Vec<Box<dyn EnvPool>>,
    tasks: &'s [String],
    seed: u64,
    aux: bool,
}

impl<'s> TrainPools<'s> {
    /// What the driver of task `k` needs to know.
    fn specs(&self) -> Vec<DriverSpec<'s>> {
        let tasks: &'s [String] = self.tasks;
        (0..self.pools.len())
            .map(|k| DriverSpec {
                task: &tasks[k],
                task_index: k as u16,
                seed: self.seed,
                aux: self.aux,
            })
            .collect()
    }

    /// Starts every task's driver on its first episodes, their reset steps into `store`.
    fn start(self, store: &mut Store) -> Result<Vec<Driver>, ExperimentError> {
        let specs = self.specs();
        let mut drivers = Vec::new();
        for (pool, spec) in self.pools.into_iter().zip(specs) {
            drivers.push(Driver::start(pool, spec, &mut |key, step| {
                store.add(key, step)
            })?);
        }
        Ok(drivers)
    }

    /// Puts every task's driver back where `states` left them ([`Driver::resume`]), with a
    /// warning for each environment that did not replay.
    fn resume(
        self,
        states: &[DriverState],
        store: &mut Store,
    ) -> Result<(Vec<Driver>, Vec<String>), ExperimentError> {
        let specs = self.specs();
        let mut drivers = Vec::new();
        let mut warnings = Vec::new();
        for ((pool, spec), state) in self.pools.into_iter().zip(specs).zip(states) {
            let (driver, w) =
                Driver::resume(pool, spec, state, &mut |key, step| store.add(key, step))?;
            drivers.push(driver);
            warnings.extend(w);
        }
        Ok((drivers, warnings))
    }
}

/// What opening a run found or made: the loop state, the drivers, the recorder, and where it
/// resumed from (in the session's unit) with the warnings of the way there.
struct Opened {
    state: LoopState,
    drivers: Vec<Driver>,
    rec: Recorder,
    resumed_from: Option<u64>,
    warnings: Vec<String>,
}

impl Opened {
    /// The first lines of this opening in log.txt: where the run resumed or what it starts,
    /// then the warnings.
    fn log_start(&mut self, spec: &SessionSpec, seed: u64) -> Result<(), ExperimentError> {
        let (state, rec) = (&self.state, &mut self.rec);
        match (self.resumed_from, spec.unit) {
            (Some(_), Unit::Steps) => rec.log(&format!(
                "resumed at step {} of {} ({} updates)",
                state.step, spec.total, state.updates
            ))?,
            (Some(_), Unit::Updates) => rec.log(&format!(
                "resumed at update {} of {} (step {})",
                state.updates, spec.total, state.step
            ))?,
            (None, _) => rec.log(&format!(
                "started {}: tasks {}, {} {}, seed {seed}",
                spec.phase,
                spec.tasks.join(", "),
                spec.total,
                unit_name(spec.unit),
            ))?,
        }
        for w in &self.warnings {
            rec.log(w)?;
        }
        Ok(())
    }
}

/// Resumes from the checkpoint `found`: its loop state (of this phase and these tasks), the
/// agent, the replay from its log, the record files cut back to the checkpoint, and the
/// drivers' running episodes.
fn resume(
    found: Found,
    run: &RunDir,
    agent: &mut dyn Agent,
    spec: &SessionSpec,
    train: TrainPools<'_>,
    store: &mut Store,
) -> Result<Opened, ExperimentError> {
    let ckpt = found.dir;
    let mut state = LoopState::read(&ckpt)?;
    // Going on again: only `finish` marks the run finished.
    state.finished = false;
    // A checkpoint of a build before the video clock: the phase's own, from here on.
    if state.clocks.video.is_none() {
        state.clocks.video = spec.clocks.video.clone();
    }
    if state.phase != spec.phase || state.tasks != spec.tasks {
        return Err(ExperimentError::BadCheckpoint {
            path: ckpt,
            reason: format!(
                "it was written by `{}` on {:?}, this run is `{}` on {:?}",
                state.phase, state.tasks, spec.phase, spec.tasks
            ),
            hint: "use a new --run-dir for another phase or other tasks".into(),
        });
    }
    if state.drivers.len() != train.pools.len() {
        return Err(ExperimentError::BadCheckpoint {
            path: ckpt,
            reason: format!("it has {} drivers", state.drivers.len()),
            hint: "the checkpoint is damaged; delete checkpoint/ to restart the run".into(),
        });
    }
    let dir = agent_dir(&ckpt);
    agent.load(&dir).map_err(|source| ExperimentError::Agent {
        action: "load itself from",
        path: dir,
        source,
    })?;
    store.log.restore(state.replay_added, &mut store.replay)?;
    let rec = Recorder::open(run.root(), Some(&state.files))?;
    let mut warnings: Vec<String> = found
        .warnings
        .into_iter()
        .map(|w| format!("warning: {w}; resuming from the previous checkpoint"))
        .collect();
    let (drivers, replayed) = train.resume(&state.drivers, store)?;
    warnings.extend(replayed);
    let from = match spec.unit {
        Unit::Steps => state.step,
        Unit::Updates => state.updates,
    };
    Ok(Opened {
        state,
        drivers,
        rec,
        resumed_from: Some(from),
        warnings,
    })
}

/// Starts afresh from `state`: an empty replay log and record files, the drivers on their
/// first episodes.
fn start(
    run: &RunDir,
    state: LoopState,
    train: TrainPools<'_>,
    store: &mut Store,
) -> Result<Opened, ExperimentError> {
    store.log.clear()?;
    let rec = Recorder::open(run.root(), None)?;
    let drivers = train.start(store)?;
    Ok(Opened {
        state,
        drivers,
        rec,
        resumed_from: None,
        warnings: Vec::new(),
    })
}

fn unit_name(unit: Unit) -> &'static str {
    match unit {
        Unit::Steps => "steps",
        Unit::Updates => "updates",
    }
}

/// One action per environment, uniformly random, derived from (seed, step) so that a resumed
/// prefill draws the same actions.
fn random_actions(seed: u64, step: u64, envs: usize, num_actions: usize) -> Vec<Action> {
    let mut rng = Rng::derive(seed, purpose::PREFILL_ACTION, step);
    (0..envs).map(|_| rng.index(num_actions)).collect()
}
