//! The DreamerV2 training loop: random prefill, then act, store, train every `train_every`
//! steps, evaluate, log and checkpoint on named clocks. Re-running it on the same run
//! directory resumes from the last checkpoint and continues exactly as an uninterrupted run
//! would (same episodes, same batches, same files).

use std::collections::BTreeMap;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use maps_config::Config;
use maps_env::{Action, Env};
use maps_replay::rng::derive_seed;
use maps_replay::{Replay, ReplayConfig, ReplayError, Rng, StepRecord, StreamKey, TaskSampling};
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Agent};
use crate::checkpoint::{self, agent_dir};
use crate::clock::Every;
use crate::driver::{Driver, DriverState, EpisodeEnd};
use crate::error::ExperimentError;
use crate::eval::{evaluate, ReturnStats};
use crate::metrics::{FileOffsets, Recorder};
use crate::pool::{EnvFactory, EnvPool};
use crate::replay_log::ReplayLog;
use crate::run_dir::RunDir;

/// Builds an environment from a task id and a seed (e.g. `maps_env::registry::make`). Every
/// such function is an [`EnvFactory`] whose pools step their environments one by one.
pub type MakeEnv<'a> = dyn Fn(&str, u64) -> anyhow::Result<Box<dyn Env>> + 'a;

/// What the loop is doing, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Acting with the random policy before the first update.
    Prefill,
    /// Acting with the agent and updating it.
    Train,
    /// Running evaluation episodes.
    Eval,
    /// Finished.
    Done,
}

/// A snapshot of the loop for progress displays.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    pub phase: Phase,
    pub step: u64,
    pub total_steps: u64,
    pub updates: u64,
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

/// Optional connections of the loop to its caller.
#[derive(Default)]
pub struct TrainHooks<'a> {
    /// Called often (at most every 50 ms, and at each phase change) with the loop's state.
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    /// When this becomes true the loop writes a checkpoint and returns (Ctrl-C).
    pub stop: Option<&'a AtomicBool>,
}

impl std::fmt::Debug for TrainHooks<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainHooks")
            .field("progress", &self.progress.is_some())
            .field("stop", &self.stop)
            .finish()
    }
}

/// How a call of [`train`] ended.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    pub step: u64,
    pub updates: u64,
    pub train_episodes: u64,
    pub last_eval: Option<ReturnStats>,
    /// The step the run resumed from, if it resumed.
    pub resumed_from: Option<u64>,
    /// The loop stopped early because [`TrainHooks::stop`] was set.
    pub stopped: bool,
}

/// Metric sums since the last log line.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Pending {
    /// Agent metric name → (sum, count).
    agent: BTreeMap<String, (f64, u64)>,
    episodes: u64,
    return_sum: f64,
    length_sum: u64,
    updates: u64,
    /// Updates skipped because the replay held no full sequence yet.
    skipped: u64,
}

/// Everything the loop needs to continue exactly; `checkpoint/state.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct LoopState {
    format: u32,
    task: String,
    step: u64,
    updates: u64,
    /// Batches sampled so far (updates and skipped ones); indexes the sampling generator.
    batches_drawn: u64,
    train_episodes: u64,
    eval_episodes: u64,
    pretrained: bool,
    last_eval_step: Option<u64>,
    last_return: Option<f64>,
    last_eval: Option<ReturnStats>,
    should_train: Every,
    should_eval: Every,
    should_log: Every,
    should_save: Every,
    driver: DriverState,
    replay_added: u64,
    files: FileOffsets,
    pending: Pending,
}

impl LoopState {
    fn new(config: &Config) -> Self {
        let t = &config.train;
        LoopState {
            format: checkpoint::FORMAT,
            task: config.env.task.clone(),
            step: 0,
            updates: 0,
            batches_drawn: 0,
            train_episodes: 0,
            eval_episodes: 0,
            pretrained: false,
            last_eval_step: None,
            last_return: None,
            last_eval: None,
            // Updates keep their rate when steps advance by several at once (catch up).
            should_train: Every::new(t.train_every, t.prefill + t.train_every, true),
            should_eval: Every::new(t.eval_every, 0, false),
            should_log: Every::new(t.log_every, t.log_every, false),
            should_save: Every::new(t.save_every, t.save_every, false),
            driver: DriverState::default(),
            replay_added: 0,
            files: FileOffsets::default(),
            pending: Pending::default(),
        }
    }
}

/// Trains `agent` on `config.env.task` in the run directory `run`, resuming from its last
/// checkpoint if it has one. Returns when `config.train.steps` agent steps are done (or when
/// [`TrainHooks::stop`] is set), after a final evaluation and checkpoint.
///
/// `envs` builds the environments: a pool of `train.envs` for training, stepped together, and
/// a pool of one for evaluation. Any `Fn(task, seed) -> Box<dyn Env>` will do.
pub fn train(
    config: &Config,
    run: &RunDir,
    agent: &mut dyn Agent,
    envs: &dyn EnvFactory,
    mut hooks: TrainHooks<'_>,
) -> Result<TrainSummary, ExperimentError> {
    let t = &config.train;
    let task = config.env.task.as_str();
    let seed = config.seed;

    // Environments: `envs` side by side for training, one for evaluation.
    let make = |purpose: &str, count: u64| {
        let seeds: Vec<u64> = (0..count).map(|i| derive_seed(seed, purpose, i)).collect();
        envs.make_pool(task, &seeds)
            .map_err(|source| ExperimentError::MakeEnv {
                task: task.to_string(),
                source,
            })
    };
    let train_envs = make("make-train-env", t.envs as u64)?;
    let mut eval_env = make("make-eval-env", 1)?;
    let space = train_envs.observation_space();

    // The replay, and its copy on disk for resuming.
    let replay_config = ReplayConfig {
        capacity: t.replay_size,
        ends_offset: if t.prioritize_ends { t.length - 1 } else { 0 },
        task_sampling: TaskSampling::Uniform,
    };
    let mut replay = Replay::new(replay_config, space, 0, vec![task.to_string()])?;
    let mut replay_log = ReplayLog::new(&run.replay_dir(), space, 0)?;
    let store =
        |replay: &mut Replay, log: &mut ReplayLog, key: StreamKey, step: &StepRecord<'_>| {
            replay.add(key, step)?;
            log.append(key, step)
        };

    // Resume from the last checkpoint, or start afresh.
    let (mut state, mut driver, mut rec, resumed_from) = match checkpoint::find(run.root())? {
        Some(ckpt) => {
            let state: LoopState = checkpoint::read_state(&ckpt)?;
            if state.task != task {
                return Err(ExperimentError::BadCheckpoint {
                    path: ckpt,
                    reason: format!(
                        "it was written for task `{}`, this run trains `{task}`",
                        state.task
                    ),
                    hint: "use a new --run-dir for another task".into(),
                });
            }
            let dir = agent_dir(&ckpt);
            agent.load(&dir).map_err(|source| ExperimentError::Agent {
                action: "load itself from",
                path: dir,
                source,
            })?;
            replay_log.restore(state.replay_added, &mut replay)?;
            let mut rec = Recorder::open(run.root(), Some(&state.files))?;
            let (driver, warnings) =
                Driver::resume(train_envs, task, 0, seed, &state.driver, &mut |k, s| {
                    store(&mut replay, &mut replay_log, k, s)
                })?;
            rec.log(&format!(
                "resumed at step {} of {} ({} updates)",
                state.step, t.steps, state.updates
            ))?;
            for w in warnings {
                rec.log(&w)?;
            }
            let from = state.step;
            (state, driver, rec, Some(from))
        }
        None => {
            replay_log.clear()?;
            let mut rec = Recorder::open(run.root(), None)?;
            let driver = Driver::start(train_envs, task, 0, seed, &mut |k, s| {
                store(&mut replay, &mut replay_log, k, s)
            })?;
            rec.log(&format!(
                "started: task {task}, {} steps, seed {seed}",
                t.steps
            ))?;
            (LoopState::new(config), driver, rec, None)
        }
    };

    let mut meter = Meter::new(state.step, state.updates);
    let mut report = |state: &LoopState, phase: Phase, meter: &mut Meter, force: bool| {
        if let Some(progress) = hooks.progress.as_mut() {
            if let Some((env_rate, update_rate)) = meter.tick(state.step, state.updates, force) {
                progress(&Progress {
                    phase,
                    step: state.step,
                    total_steps: t.steps,
                    updates: state.updates,
                    train_episodes: state.train_episodes,
                    last_return: state.last_return,
                    last_eval_return: state.last_eval.map(|e| e.mean),
                    env_steps_per_s: env_rate,
                    updates_per_s: update_rate,
                });
            }
        }
    };
    let stop_requested = || hooks.stop.is_some_and(|s| s.load(Ordering::Relaxed));

    while state.step < t.steps {
        // Evaluate the greedy policy at step 0 and every `eval_every` steps (not again at the
        // step where a finished run, now extended, made its final evaluation).
        if state.should_eval.fire(state.step) && state.last_eval_step != Some(state.step) {
            report(&state, Phase::Eval, &mut meter, true);
            let started = Instant::now();
            run_eval(config, agent, eval_env.as_mut(), &mut state, &mut rec)?;
            meter.exclude(started.elapsed());
        }

        // Act: uniformly random during the prefill, then the agent's sampled policy.
        let prefill = state.step < t.prefill;
        let actions = if prefill {
            random_actions(seed, state.step, driver.len(), driver.num_actions())
        } else {
            agent.act(ActMode::Train, driver.obs(), driver.is_first())
        };
        let ended = driver.step(&actions, &mut |k, s| {
            store(&mut replay, &mut replay_log, k, s)
        })?;
        state.step += driver.len() as u64;
        for e in ended {
            record_episode(&mut state, &mut rec, &e, task)?;
        }

        // Train: `pretrain` updates when the prefill is done, then `train_steps` updates
        // every `train_every` steps.
        if state.step >= t.prefill {
            let updates = if !state.pretrained {
                state.pretrained = true;
                t.pretrain
            } else if state.should_train.fire(state.step) {
                t.train_steps
            } else {
                0
            };
            for _ in 0..updates {
                update(config, agent, &replay, &mut state)?;
            }
        }

        if state.should_log.fire(state.step) {
            write_log(&mut state, &mut rec, &replay, &mut meter)?;
        }
        if state.should_save.fire(state.step) {
            save(
                run,
                agent,
                &mut state,
                &driver,
                &mut replay_log,
                &mut rec,
                t.replay_size,
            )?;
        }
        report(
            &state,
            if prefill {
                Phase::Prefill
            } else {
                Phase::Train
            },
            &mut meter,
            false,
        );
        if stop_requested() {
            rec.log(&format!("stopped at step {} on request", state.step))?;
            save(
                run,
                agent,
                &mut state,
                &driver,
                &mut replay_log,
                &mut rec,
                t.replay_size,
            )?;
            return Ok(summary(&state, resumed_from, true));
        }
    }

    // The end: an evaluation of the final agent, the last metrics and a checkpoint.
    if t.eval_every > 0 && state.last_eval_step != Some(state.step) {
        report(&state, Phase::Eval, &mut meter, true);
        run_eval(config, agent, eval_env.as_mut(), &mut state, &mut rec)?;
    }
    if state.pending != Pending::default() {
        write_log(&mut state, &mut rec, &replay, &mut meter)?;
    }
    save(
        run,
        agent,
        &mut state,
        &driver,
        &mut replay_log,
        &mut rec,
        t.replay_size,
    )?;
    rec.log(&format!(
        "finished: {} steps, {} updates, {} episodes",
        state.step, state.updates, state.train_episodes
    ))?;
    report(&state, Phase::Done, &mut meter, true);
    Ok(summary(&state, resumed_from, false))
}

fn summary(state: &LoopState, resumed_from: Option<u64>, stopped: bool) -> TrainSummary {
    TrainSummary {
        step: state.step,
        updates: state.updates,
        train_episodes: state.train_episodes,
        last_eval: state.last_eval,
        resumed_from,
        stopped,
    }
}

/// One action per environment, uniformly random, derived from (seed, step) so that a resumed
/// prefill draws the same actions.
fn random_actions(seed: u64, step: u64, envs: usize, num_actions: usize) -> Vec<Action> {
    let mut rng = Rng::derive(seed, "prefill-action", step);
    (0..envs).map(|_| rng.index(num_actions)).collect()
}

fn record_episode(
    state: &mut LoopState,
    rec: &mut Recorder,
    e: &EpisodeEnd,
    task: &str,
) -> Result<(), ExperimentError> {
    state.train_episodes += 1;
    state.last_return = Some(e.ret);
    state.pending.episodes += 1;
    state.pending.return_sum += e.ret;
    state.pending.length_sum += e.length;
    rec.episode(state.step, "train", e.ret, e.length, task)
}

/// One update of the agent on a batch sampled with a generator derived from the update's
/// index (so a resumed run samples the same batches).
fn update(
    config: &Config,
    agent: &mut dyn Agent,
    replay: &Replay,
    state: &mut LoopState,
) -> Result<(), ExperimentError> {
    let t = &config.train;
    let mut rng = Rng::derive(config.seed, "replay-sample", state.batches_drawn);
    state.batches_drawn += 1;
    let batch = match replay.sample_batch(t.batch, t.length, &mut rng) {
        Ok(batch) => batch,
        // Too little data for one sequence yet (a prefill shorter than a sequence): skip.
        Err(ReplayError::NotEnoughData { .. }) => {
            state.pending.skipped += 1;
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    for (name, value) in agent.train(&batch) {
        let entry = state.pending.agent.entry(name).or_insert((0.0, 0));
        entry.0 += value;
        entry.1 += 1;
    }
    state.updates += 1;
    state.pending.updates += 1;
    Ok(())
}

fn run_eval(
    config: &Config,
    agent: &mut dyn Agent,
    env: &mut dyn EnvPool,
    state: &mut LoopState,
    rec: &mut Recorder,
) -> Result<(), ExperimentError> {
    let t = &config.train;
    let started = Instant::now();
    let episodes = evaluate(
        agent,
        env,
        t.eval_episodes,
        config.seed,
        "eval-env",
        state.eval_episodes,
    )?;
    state.eval_episodes += episodes.len() as u64;
    for e in &episodes {
        rec.episode(state.step, "eval", e.ret, e.length, &config.env.task)?;
    }
    let Some(stats) = ReturnStats::of(&episodes) else {
        return Ok(());
    };
    rec.metrics(
        state.step,
        &[
            ("eval/return_mean".into(), stats.mean),
            ("eval/return_std".into(), stats.std),
            ("eval/return_min".into(), stats.min),
            ("eval/return_max".into(), stats.max),
            ("eval/length_mean".into(), stats.mean_length),
            ("eval/episodes".into(), stats.episodes as f64),
            ("perf/eval_seconds".into(), started.elapsed().as_secs_f64()),
        ],
    )?;
    rec.log(&format!(
        "eval at step {}: return {:.3} ± {:.3} (std, {} episodes, mean length {:.1})",
        state.step, stats.mean, stats.std, stats.episodes, stats.mean_length
    ))?;
    state.last_eval_step = Some(state.step);
    state.last_eval = Some(stats);
    Ok(())
}

fn write_log(
    state: &mut LoopState,
    rec: &mut Recorder,
    replay: &Replay,
    meter: &mut Meter,
) -> Result<(), ExperimentError> {
    let p = std::mem::take(&mut state.pending);
    let mut scalars: Vec<(String, f64)> = p
        .agent
        .iter()
        .map(|(name, (sum, n))| (format!("train/{name}"), sum / *n as f64))
        .collect();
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
    scalars.push(("replay/steps".into(), replay.len() as f64));
    if p.skipped > 0 {
        scalars.push(("progress/skipped_updates".into(), p.skipped as f64));
    }
    let (env_rate, update_rate) = meter.since_log(state.step, state.updates);
    scalars.push(("perf/env_steps_per_s".into(), env_rate));
    scalars.push(("perf/updates_per_s".into(), update_rate));
    rec.metrics(state.step, &scalars)?;
    let ret = if p.episodes > 0 {
        format!("{:.3}", p.return_sum / p.episodes as f64)
    } else {
        "-".into()
    };
    rec.log(&format!(
        "step {}: {} updates, {} episodes (mean return {ret}), {env_rate:.0} steps/s, {update_rate:.1} updates/s",
        state.step, state.updates, state.train_episodes
    ))
}

fn save(
    run: &RunDir,
    agent: &dyn Agent,
    state: &mut LoopState,
    driver: &Driver,
    replay_log: &mut ReplayLog,
    rec: &mut Recorder,
    replay_size: usize,
) -> Result<(), ExperimentError> {
    state.replay_added = replay_log.commit()?;
    state.driver = driver.state();
    state.files = rec.sync()?;
    checkpoint::write(run.root(), agent, state)?;
    replay_log.prune(state.replay_added, replay_size)?;
    Ok(())
}

/// Step and update rates over the last few seconds (for the progress bar) and since the last
/// log line (for the metrics).
#[derive(Debug)]
struct Meter {
    window: VecDeque<(Instant, u64, u64)>,
    last_report: Option<Instant>,
    log_mark: (Instant, u64, u64),
}

impl Meter {
    const WINDOW: Duration = Duration::from_secs(10);
    const REPORT_EVERY: Duration = Duration::from_millis(50);

    fn new(step: u64, updates: u64) -> Self {
        let now = Instant::now();
        Meter {
            window: VecDeque::from([(now, step, updates)]),
            last_report: None,
            log_mark: (now, step, updates),
        }
    }

    /// Rates over the window, when a report is due.
    fn tick(&mut self, step: u64, updates: u64, force: bool) -> Option<(f64, f64)> {
        let now = Instant::now();
        if !force
            && self
                .last_report
                .is_some_and(|t| now - t < Self::REPORT_EVERY)
        {
            return None;
        }
        self.last_report = Some(now);
        self.window.push_back((now, step, updates));
        while self.window.len() > 2 && now - self.window[1].0 > Self::WINDOW {
            self.window.pop_front();
        }
        let (t0, s0, u0) = self.window[0];
        let dt = (now - t0).as_secs_f64();
        Some(if dt > 0.0 {
            ((step - s0) as f64 / dt, (updates - u0) as f64 / dt)
        } else {
            (0.0, 0.0)
        })
    }

    /// Leaves `pause` (an evaluation) out of the rates.
    fn exclude(&mut self, pause: Duration) {
        for sample in self.window.iter_mut() {
            sample.0 += pause;
        }
        self.log_mark.0 += pause;
    }

    /// Rates since the previous call.
    fn since_log(&mut self, step: u64, updates: u64) -> (f64, f64) {
        let now = Instant::now();
        let (t0, s0, u0) = std::mem::replace(&mut self.log_mark, (now, step, updates));
        let dt = (now - t0).as_secs_f64().max(1e-9);
        ((step - s0) as f64 / dt, (updates - u0) as f64 / dt)
    }
}
