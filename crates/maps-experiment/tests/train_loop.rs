//! Loop tests with a fake agent and a fake environment: step counts, the update ratio, the
//! evaluation cadence, resume after a kill, refusal of a changed configuration, and bad
//! checkpoints.

mod common;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use common::*;
use maps_config::Config;
use maps_env::{Action, ActionSpace, EnvError, Observation, ObservationSpace, Step};
use maps_error::{Diagnostic, DynError, ExitClass};
use maps_experiment::{train, EnvFactory, EnvPool, ExperimentError, Hooks, PoolError, RunDir};

#[test]
fn counts_steps_updates_and_evaluations() {
    let dir = temp_dir("counts");
    let c = config(&[]);
    let mut agent = CountingAgent::new();
    let s = run(&c, &dir, &mut agent).unwrap();

    // updates = pretrain + (steps − prefill) / train_every × train_steps
    assert_eq!(s.step, 1000);
    assert_eq!(s.updates, 1 + (1000 - 100) / 10 * 2);
    assert_eq!(agent.train_calls, s.updates);
    // The agent acts only after the prefill; evaluations at 0, 250, 500, 750 and 1000.
    assert_eq!(agent.act_train, 900);
    let episodes = read(&dir, "episodes.csv");
    let eval_steps: Vec<&str> = episodes
        .lines()
        .filter(|l| l.contains(",eval,"))
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        eval_steps,
        ["0", "0", "250", "250", "500", "500", "750", "750", "1000", "1000"]
    );
    // The greedy test policy walks right: every eval episode terminates with return 1.
    assert!(episodes
        .lines()
        .filter(|l| l.contains(",eval,"))
        .all(|l| l.split(',').nth(2) == Some("1")));
    let train_episodes = episodes.lines().filter(|l| l.contains(",train,")).count() as u64;
    assert_eq!(train_episodes, s.train_episodes);
    assert!(train_episodes > 1000 / MAX as u64);

    // One metrics line every 100 steps with the agent's metrics (after the prefill), one per
    // evaluation.
    let metrics = metrics_without_timing(&dir);
    let log_steps: Vec<u64> = metrics
        .iter()
        .filter(|m| m.get("progress/updates").is_some())
        .map(|m| m["step"].as_u64().unwrap())
        .collect();
    assert_eq!(log_steps, (1..=10).map(|i| i * 100).collect::<Vec<_>>());
    let with_agent = metrics
        .iter()
        .filter(|m| m.get("train/obs_sum").is_some())
        .count();
    // The pretrain update happens at step 100, in time for the first line.
    assert_eq!(with_agent, 10);
    let evals = metrics
        .iter()
        .filter(|m| m.get("eval/return_mean").is_some())
        .count();
    assert_eq!(evals, 5);
    let last_log = metrics
        .iter()
        .rev()
        .find(|m| m.get("progress/updates").is_some())
        .unwrap();
    assert_eq!(last_log["progress/updates"].as_f64(), Some(181.0));
    // The final evaluation comes after the last training line.
    assert!(metrics.last().unwrap().get("eval/return_mean").is_some());

    // The run directory holds everything else too.
    for f in [
        "config.toml",
        "run.json",
        "log.txt",
        "checkpoint/state.json",
        "checkpoint/agent/agent.json",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let run_json: serde_json::Value = serde_json::from_str(&read(&dir, "run.json")).unwrap();
    assert_eq!(run_json["device"], "none");
    // The source is the binary's, as built, not whatever checkout the run starts in.
    assert_eq!(run_json["git_commit"], "0123abc");
    assert_eq!(run_json["git_dirty"], false);
    let tb = std::fs::read_dir(&dir).unwrap().filter(|e| {
        e.as_ref()
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("events.out.tfevents.")
    });
    assert_eq!(tb.count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn several_environments_keep_the_update_ratio() {
    let dir = temp_dir("envs");
    let c = config(&["train.envs=4", "train.steps=1200", "train.eval_every=0"]);
    let mut agent = CountingAgent::new();
    let s = run(&c, &dir, &mut agent).unwrap();
    assert_eq!(s.step, 1200);
    assert_eq!(s.updates, 1 + (1200 - 100) / 10 * 2);
    assert_eq!(agent.act_eval, 0);
    assert!(!read(&dir, "episodes.csv").contains(",eval,"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs the loop until the agent has acted `kill_at` times, then unwinds out of it as a killed
/// process would stop: files written after the last checkpoint stay behind.
fn run_killed(config: &Config, dir: &Path, kill_at: u64) {
    quiet_kills();
    let run = RunDir::open(dir, config, &provenance()).unwrap();
    let mut agent = CountingAgent::new();
    agent.kill_at = Some(kill_at);
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let _ = train(config, &run, &mut agent, &make_env, Hooks::default());
    }));
    assert!(result.is_err(), "the run was not killed");
}

#[test]
fn resuming_after_a_kill_gives_the_same_run() {
    let whole = temp_dir("whole");
    let c = config(&["train.envs=2"]);
    let mut a = CountingAgent::new();
    let sa = run(&c, &whole, &mut a).unwrap();

    // Killed twice: once before the first checkpoint (step 198) and once between the
    // checkpoints of steps 400 and 600 (step 528), in the middle of episodes.
    let parts = temp_dir("parts");
    run_killed(&c, &parts, 100);
    run_killed(&c, &parts, 430);
    let mut b = CountingAgent::new();
    let sb = run(&c, &parts, &mut b).unwrap();

    assert_eq!(sb.resumed_from, Some(400));
    assert_eq!(
        (sa.step, sa.updates, sa.train_episodes),
        (sb.step, sb.updates, sb.train_episodes)
    );
    assert_eq!(
        (a.train_calls, a.act_train, a.act_eval, a.draws),
        (b.train_calls, b.act_train, b.act_eval, b.draws)
    );
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));
    assert_eq!(
        metrics_without_timing(&whole),
        metrics_without_timing(&parts)
    );
    let log = read(&parts, "log.txt");
    assert!(log.contains("resumed at step 400"), "{log}");

    // Running a finished run again changes nothing.
    let mut c2 = CountingAgent::new();
    let sc = run(&c, &parts, &mut c2).unwrap();
    assert_eq!(sc.step, 1000);
    assert_eq!(c2.train_calls, a.train_calls);
    assert_eq!(read(&whole, "episodes.csv"), read(&parts, "episodes.csv"));

    // A longer --steps extends the finished run.
    let longer = config(&["train.envs=2", "train.steps=1200"]);
    let mut d = CountingAgent::new();
    let sd = run(&longer, &parts, &mut d).unwrap();
    assert_eq!(sd.step, 1200);
    assert_eq!(sd.updates, 1 + (1200 - 100) / 10 * 2);
    assert!(read(&parts, "config.toml").contains("steps = 1200"));
    // The final evaluation at step 1000 is not repeated when the run goes on from there.
    let evals_at = |step: &str| {
        read(&parts, "episodes.csv")
            .lines()
            .filter(|l| l.starts_with(&format!("{step},eval,")))
            .count()
    };
    assert_eq!((evals_at("1000"), evals_at("1200")), (2, 2));
    // run.json keeps the first start and lists every resume.
    let info: serde_json::Value = serde_json::from_str(&read(&parts, "run.json")).unwrap();
    assert_eq!(info["resumes"].as_array().unwrap().len(), 4);
    assert_eq!(info["resumes"][0]["git_commit"], "0123abc");
    assert_eq!(info["command"][0], "test");
    std::fs::remove_dir_all(&whole).unwrap();
    std::fs::remove_dir_all(&parts).unwrap();
}

#[test]
fn a_stop_request_checkpoints_and_resumes() {
    let dir = temp_dir("stop");
    let c = config(&[]);
    let stop = AtomicBool::new(false);
    let run_dir = RunDir::open(&dir, &c, &provenance()).unwrap();
    let mut agent = CountingAgent::new();
    let mut progress = |p: &maps_experiment::Progress| {
        if p.step >= 333 {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    };
    let hooks = Hooks {
        progress: Some(&mut progress),
        stop: Some(&stop),
    };
    let s = train(&c, &run_dir, &mut agent, &make_env, hooks).unwrap();
    assert!(s.stopped);
    assert!(s.step >= 333 && s.step < 1000);
    // The stopped process has exited, and its lock with it.
    drop(run_dir);
    let mut again = CountingAgent::new();
    let s2 = run(&c, &dir, &mut again).unwrap();
    assert_eq!(s2.resumed_from, Some(s.step));
    assert_eq!(s2.updates, 181);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_changed_config_is_refused_with_the_difference() {
    let dir = temp_dir("changed");
    let c = config(&["train.steps=200", "train.eval_every=0"]);
    run(&c, &dir, &mut CountingAgent::new()).unwrap();
    let changed = config(&[
        "train.steps=200",
        "train.eval_every=0",
        "train.batch=4",
        "seed=3",
    ]);
    let e = run(&changed, &dir, &mut CountingAgent::new()).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(e, ExperimentError::ConfigChanged { ref differences, .. } if differences.len() == 2),
        "{text}"
    );
    assert!(text.contains("train.batch: 3 -> 4"), "{text}");
    assert!(text.contains("seed: 0 -> 3"), "{text}");
    assert!(e.hint().is_some_and(|h| h.contains("--run-dir")), "{text}");
    assert!(e.is_usage());

    // A directory that is not a run is refused too.
    let other = temp_dir("not-a-run");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "hello").unwrap();
    assert!(matches!(
        run(&c, &other, &mut CountingAgent::new()),
        Err(ExperimentError::NotARunDir { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&other).unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Flips one bit in the middle of a file.
fn flip_bit(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x10;
    std::fs::write(path, bytes).unwrap();
}

/// One bit flipped in each kind of checkpoint file (state, agent weights, manifest, a replay
/// chunk only the newest checkpoint needs): the run notices, says so in log.txt, resumes from
/// the previous checkpoint and ends exactly as the undamaged run did. Damage in a file both
/// checkpoints need is an error naming it; another format version is refused.
#[test]
fn damaged_checkpoints_fall_back_to_the_previous_one() {
    let whole = temp_dir("damaged-whole");
    let c = config(&["train.steps=300", "train.eval_every=0"]);
    run(&c, &whole, &mut CountingAgent::new()).unwrap();
    let run_to = |dir: &Path, steps: u64| {
        let c = config(&[&format!("train.steps={steps}"), "train.eval_every=0"]);
        run(&c, dir, &mut CountingAgent::new())
    };
    // Checkpoints at steps 200 and 300 (save_every = 200, and the end).
    let base = temp_dir("damaged-base");
    run_to(&base, 300).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_str(&read(&base, "checkpoint/manifest.json")).unwrap();
    let previous: serde_json::Value =
        serde_json::from_str(&read(&base, "checkpoint.prev/manifest.json")).unwrap();
    let chunks = |m: &serde_json::Value| -> Vec<String> {
        m["replay"].as_object().unwrap().keys().cloned().collect()
    };
    let newest_only = chunks(&manifest)
        .into_iter()
        .find(|c| !chunks(&previous).contains(c))
        .unwrap();
    let shared = chunks(&previous)[0].clone();
    assert!(chunks(&manifest).contains(&shared));

    for (i, file) in [
        "checkpoint/state.json".to_string(),
        "checkpoint/agent/agent.json".to_string(),
        "checkpoint/manifest.json".to_string(),
        format!("replay/{newest_only}"),
    ]
    .iter()
    .enumerate()
    {
        let dir = temp_dir(&format!("damaged-{i}"));
        copy_dir(&base, &dir);
        flip_bit(&dir.join(file));
        // Extending the run to 400 steps resumes it from the previous checkpoint.
        let s = run_to(&dir, 400).unwrap();
        assert_eq!(s.resumed_from, Some(200), "{file}");
        let log = read(&dir, "log.txt");
        let name = Path::new(file).file_name().unwrap().to_str().unwrap();
        assert!(
            log.contains("failed verification") && log.contains(name),
            "{file}: {log}"
        );
        assert!(dir.join("checkpoint.damaged").exists() || file.starts_with("replay"));
        let reference = temp_dir(&format!("damaged-ref-{i}"));
        copy_dir(&whole, &reference);
        run_to(&reference, 400).unwrap();
        assert_eq!(
            metrics_without_timing(&dir),
            metrics_without_timing(&reference),
            "{file}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        std::fs::remove_dir_all(&reference).unwrap();
    }

    // Damage that both checkpoints share: no checkpoint is good, the error names the file.
    let dir = temp_dir("damaged-both");
    copy_dir(&base, &dir);
    flip_bit(&dir.join("replay").join(&shared));
    let e = run_to(&dir, 400).unwrap_err();
    assert!(matches!(e, ExperimentError::Damaged { .. }), "{e}");
    assert!(e.to_string().contains(&shared), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();

    // A checkpoint of another format version (its manifest updated to match) is refused.
    let dir = temp_dir("damaged-format");
    copy_dir(&base, &dir);
    for ckpt in ["checkpoint", "checkpoint.prev"] {
        let state = dir.join(ckpt).join("state.json");
        let text = std::fs::read_to_string(&state)
            .unwrap()
            .replace("\"format\": 2", "\"format\": 7");
        std::fs::write(&state, text).unwrap();
        let path = dir.join(ckpt).join("manifest.json");
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        m["files"]["state.json"] =
            serde_json::to_value(maps_experiment::checkpoint::file_sum(&state).unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_vec(&m).unwrap()).unwrap();
    }
    let e = run_to(&dir, 400).unwrap_err();
    assert!(e.to_string().contains("version 7"), "{e}");
    for d in [dir, base, whole] {
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// Where an environment of a [`Watched`] pool is.
#[derive(Clone, Copy, Debug, PartialEq)]
enum EnvPhase {
    Fresh,
    Running,
    Ended,
}

/// A pool that checks how the loop uses it: every step names running environments only,
/// every reset names environments that are not running (no episode is cut short, nothing is
/// reset twice), and it fails on request like a worker process that died.
struct Watched {
    inner: Box<dyn EnvPool>,
    phases: Vec<EnvPhase>,
    calls: std::rc::Rc<std::cell::RefCell<Vec<(char, usize)>>>,
    fail_at_step: Option<usize>,
    steps: usize,
}

impl EnvPool for Watched {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn len(&self) -> usize {
        self.inner.len()
    }
    fn observation_space(&self) -> ObservationSpace {
        self.inner.observation_space()
    }
    fn action_space(&self) -> ActionSpace {
        self.inner.action_space()
    }
    fn reset(&mut self, which: &[(usize, u64)]) -> Result<Vec<Observation>, PoolError> {
        for &(i, _) in which {
            assert_ne!(
                self.phases[i],
                EnvPhase::Running,
                "reset of running env {i}"
            );
            self.phases[i] = EnvPhase::Running;
        }
        self.calls.borrow_mut().push(('r', which.len()));
        self.inner.reset(which)
    }
    fn step(&mut self, actions: &[(usize, Action)]) -> Result<Vec<Step>, PoolError> {
        self.steps += 1;
        if Some(self.steps) == self.fail_at_step {
            return Err(PoolError::Env(EnvError::Failed {
                id: "corridor".into(),
                cause: "the worker died (simulated)".into(),
                stderr_tail: None,
                hint: "run it again".into(),
            }));
        }
        let steps = self.inner.step(actions)?;
        for (&(i, _), s) in actions.iter().zip(&steps) {
            assert_eq!(self.phases[i], EnvPhase::Running, "step of env {i}");
            if s.done() {
                self.phases[i] = EnvPhase::Ended;
            }
        }
        self.calls.borrow_mut().push(('s', actions.len()));
        Ok(steps)
    }
}

struct WatchedFactory {
    /// The calls of the first pool made (the training pool).
    calls: std::rc::Rc<std::cell::RefCell<Vec<(char, usize)>>>,
    fail_at_step: Option<usize>,
    made: std::cell::Cell<usize>,
}

impl EnvFactory for WatchedFactory {
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, DynError> {
        let first = self.made.replace(self.made.get() + 1) == 0;
        Ok(Box::new(Watched {
            inner: make_env.make_pool(task, seeds)?,
            phases: vec![EnvPhase::Fresh; seeds.len()],
            calls: if first {
                self.calls.clone()
            } else {
                Default::default()
            },
            fail_at_step: if first { self.fail_at_step } else { None },
            steps: 0,
        }))
    }
}

#[test]
fn the_pool_steps_every_environment_at_once_and_resets_only_ended_episodes() {
    let dir = temp_dir("pool");
    let c = config(&["train.envs=3", "train.steps=600"]);
    let factory = WatchedFactory {
        calls: Default::default(),
        fail_at_step: None,
        made: Default::default(),
    };
    let run_dir = RunDir::open(&dir, &c, &provenance()).unwrap();
    let s = train(
        &c,
        &run_dir,
        &mut CountingAgent::new(),
        &factory,
        Hooks::default(),
    )
    .unwrap();
    assert_eq!(s.step, 600);
    let calls = factory.calls.borrow();
    let steps: Vec<usize> = calls.iter().filter(|c| c.0 == 's').map(|c| c.1).collect();
    // One call per round of the loop, naming all three environments.
    assert_eq!(steps, vec![3; 200]);
    // The start resets all three; later resets name the environments whose episodes ended
    // (the phase checks in `Watched`), and together as many as the episodes that ended.
    assert_eq!(calls[0], ('r', 3));
    let later: usize = calls[1..].iter().filter(|c| c.0 == 'r').map(|c| c.1).sum();
    assert_eq!(later as u64, s.train_episodes);
    assert!(s.train_episodes > 600 / MAX as u64);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failing_environment_is_a_run_error_not_a_panic() {
    let dir = temp_dir("pool-fails");
    let c = config(&["train.envs=2", "train.eval_every=0"]);
    let factory = WatchedFactory {
        calls: Default::default(),
        fail_at_step: Some(77),
        made: Default::default(),
    };
    let run_dir = RunDir::open(&dir, &c, &provenance()).unwrap();
    let e = train(
        &c,
        &run_dir,
        &mut CountingAgent::new(),
        &factory,
        Hooks::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&e, ExperimentError::Env { task, .. } if task == "corridor"),
        "{e}"
    );
    let cause = std::error::Error::source(&e).unwrap().to_string();
    assert_eq!(cause, "the worker died (simulated)");
    assert_eq!(e.hint().as_deref(), Some("run it again"));
    assert!(!e.is_usage());
    drop(run_dir);
    // The failure came at step 152, before the first checkpoint (save_every = 200): a re-run
    // starts over and finishes.
    let s = run(&c, &dir, &mut CountingAgent::new()).unwrap();
    assert_eq!(s.step, 1000);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A NaN loss stops the run at once with the step and the term, writes no checkpoint (the
/// last one stays), and the run resumes from that checkpoint.
#[test]
fn a_nan_loss_stops_the_run_and_keeps_the_last_checkpoint() {
    let dir = temp_dir("nan");
    let c = config(&["train.eval_every=0"]);
    let mut agent = CountingAgent::new();
    // Update 70 comes at step 450 (one update at step 100, then two every 10 steps), after
    // the checkpoint of step 400.
    agent.nan_at_update = Some(70);
    let e = run(&c, &dir, &mut agent).unwrap_err();
    assert!(
        matches!(e, ExperimentError::NonFinite { ref term, .. } if term == "model_loss"),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("update 70 (step 450) gave model_loss = NaN"),
        "{text}"
    );
    assert!(
        text.contains("last checkpoint, from step 400, is intact"),
        "{text}"
    );
    assert!(
        e.hint().is_some_and(|h| h.contains("learning rates")),
        "{text}"
    );
    assert!(!e.is_usage());
    let state: serde_json::Value =
        serde_json::from_str(&read(&dir, "checkpoint/state.json")).unwrap();
    assert_eq!(state["step"], 400);
    let s = run(&c, &dir, &mut CountingAgent::new()).unwrap();
    assert_eq!(s.resumed_from, Some(400));
    assert_eq!(s.step, 1000);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A factory that fails as `setup` says: with something for the user to fix, or with a worker
/// that died while starting.
struct FailingFactory {
    setup: bool,
}

impl EnvFactory for FailingFactory {
    fn make_pool(&self, _task: &str, _seeds: &[u64]) -> Result<Box<dyn EnvPool>, DynError> {
        Err(DynError::new(if self.setup {
            StartError {
                class: ExitClass::Usage,
                cause: "Python package `ale-py` is missing".into(),
                hint: Some("pip install ale-py".into()),
            }
        } else {
            StartError {
                class: ExitClass::Failure,
                cause: "the worker died (exit status: 1); its stderr: boom".into(),
                hint: None,
            }
        }))
    }
}

/// What [`FailingFactory`] fails with: a task that cannot start, for the reason `cause`.
#[derive(Debug, thiserror::Error)]
#[error("cannot start task `corridor`")]
struct StartError {
    class: ExitClass,
    #[source]
    cause: Box<dyn std::error::Error + Send + Sync>,
    hint: Option<String>,
}

impl Diagnostic for StartError {
    fn hint(&self) -> Option<String> {
        self.hint.clone()
    }
    fn exit_class(&self) -> ExitClass {
        self.class
    }
}

#[test]
fn a_pool_that_cannot_be_made_keeps_its_exit_class_and_cause() {
    let dir = temp_dir("make-pool");
    let c = config(&["train.eval_every=0"]);
    let run_dir = RunDir::open(&dir, &c, &provenance()).unwrap();
    let fail = |setup| {
        let factory = FailingFactory { setup };
        train(
            &c,
            &run_dir,
            &mut CountingAgent::new(),
            &factory,
            Hooks::default(),
        )
        .unwrap_err()
    };

    // What the user must fix: a usage error with the factory's hint, its cause in the chain.
    let e = fail(true);
    assert!(matches!(e, ExperimentError::MakeEnv { .. }), "{e}");
    assert!(e.is_usage());
    assert_eq!(e.hint().as_deref(), Some("pip install ale-py"));
    assert_eq!(
        maps_error::chain_message(&e),
        "cannot make environment `corridor`: cannot start task `corridor`: Python package \
         `ale-py` is missing"
    );

    // A worker that died: a run failure, and the whole cause chain survives.
    let e = fail(false);
    assert!(!e.is_usage());
    assert_eq!(e.to_string(), "cannot make environment `corridor`");
    assert_eq!(e.hint(), None);
    assert_eq!(
        maps_error::chain_message(&e),
        "cannot make environment `corridor`: cannot start task `corridor`: the worker died \
         (exit status: 1); its stderr: boom"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
