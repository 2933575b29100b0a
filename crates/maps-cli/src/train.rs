//! `maps train`: train a DreamerV2 agent on one task in a run directory; re-running the same
//! command resumes it.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use maps_config::Config;
use maps_env::{ActionSpace, Env, ObservationSpace};
use maps_experiment::{
    train, Agent, ExperimentError, Phase, Progress, Provenance, RunDir, TrainHooks,
};
use serde_json::json;

use crate::config::resolve_or_usage;
use crate::tasks::{make_env, TaskEnvs};
use crate::usage::UsageError;

#[derive(Args)]
pub struct TrainArgs {
    /// Presets applied left to right over the defaults: built-in names (`maps config list`)
    /// or paths to .toml files, comma-separated or repeated, e.g. `--preset microgrid,cpu`.
    #[arg(long, value_delimiter = ',')]
    preset: Vec<String>,
    /// The task to train on (sets `env.task`), e.g. `--task microgrid` or
    /// `--task gym:ALE/SpaceInvaders-v5`.
    #[arg(long)]
    task: Option<String>,
    /// Agent steps in total (sets `train.steps`), e.g. `--steps 50000`. Raising it on a
    /// finished run extends the run.
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the run (sets `seed`), e.g. `--seed 3`.
    #[arg(long)]
    seed: Option<u64>,
    /// The run directory; an existing one is resumed. Default:
    /// `runs/<presets>-<task>-seed<seed>`, so that re-running the same command resumes.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Override one key after the presets, e.g. `--set train.batch=16` (repeatable; the value
    /// is TOML, bare words are strings).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// Runs `maps train …`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    // The flags are shorthands for `--set`, applied after the explicit ones.
    let mut sets = args.set.clone();
    if let Some(task) = &args.task {
        sets.push(format!("env.task={}", toml::Value::String(task.clone())));
    }
    if let Some(steps) = args.steps {
        sets.push(format!("train.steps={steps}"));
    }
    if let Some(seed) = args.seed {
        sets.push(format!("seed={seed}"));
    }
    let config = resolve_or_usage(&args.preset, &sets)?;
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| default_run_dir(&args.preset, &config));

    let (obs_space, action_space) = spaces(&config)?;
    let (mut agent, device) = build_agent(&config, obs_space, action_space)?;
    let provenance = Provenance::current(env!("CARGO_PKG_VERSION"), &device);
    let run = RunDir::open(&run_dir, &config, &provenance).map_err(experiment_error)?;
    eprintln!(
        "{} run {} on {} ({} steps, device {device})",
        match run.start() {
            maps_experiment::RunStart::Fresh => "starting",
            maps_experiment::RunStart::Resumed => "resuming",
        },
        run_dir.display(),
        config.env.task,
        config.train.steps,
    );

    // Ctrl-C asks the loop to checkpoint and stop; a second Ctrl-C ends the process at once.
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::Relaxed) {
                std::process::exit(130);
            }
            eprintln!("\nstopping: writing a checkpoint (Ctrl-C again to quit at once)");
        });
    }

    let bar = progress_bar(config.train.steps);
    let mut first = true;
    let mut on_progress = |p: &Progress| {
        if first {
            bar.set_position(p.step);
            bar.reset_eta();
            first = false;
        }
        bar.set_position(p.step);
        bar.set_prefix(phase_name(p.phase));
        bar.set_message(progress_message(p));
    };
    let hooks = TrainHooks {
        progress: Some(&mut on_progress),
        stop: Some(&stop),
    };
    let summary = train(&config, &run, agent.as_mut(), &TaskEnvs(&config.env), hooks)
        .map_err(experiment_error)?;
    bar.finish_and_clear();

    let eval = summary
        .last_eval
        .map(|e| json!({ "mean": e.mean, "std": e.std, "episodes": e.episodes }));
    let line = json!({
        "run_dir": run_dir.display().to_string(),
        "step": summary.step,
        "updates": summary.updates,
        "train_episodes": summary.train_episodes,
        "eval_return": eval,
        "stopped": summary.stopped,
    });
    println!("{line}");
    if summary.stopped {
        eprintln!(
            "stopped at step {}; run the same command again to resume",
            summary.step
        );
        // As for any program stopped by Ctrl-C, so that scripts and schedulers do not take
        // the run for finished.
        std::process::exit(130);
    }
    Ok(())
}

/// The task's spaces, from one environment made for the purpose.
pub fn spaces(config: &Config) -> anyhow::Result<(ObservationSpace, ActionSpace)> {
    let env = make_env(&config.env, &config.env.task, config.seed)?;
    Ok((env.observation_space(), env.action_space()))
}

/// The DreamerV2 agent for `config` and the task's spaces, with a description of its device.
///
/// A configuration the agent cannot build (CUDA requested where there is none, a conv encoder
/// for symbolic observations) is a usage error.
pub fn build_agent(
    config: &Config,
    obs_space: ObservationSpace,
    action_space: ActionSpace,
) -> anyhow::Result<(Box<dyn Agent>, String)> {
    let dreamer =
        maps_agent::agent::Dreamer::new(&config.agent, &obs_space, &action_space, config.seed)
            .map_err(|e| UsageError::from_error(&e))?;
    let device = format!(
        "{:?}, {} parameters",
        dreamer.device,
        dreamer.parameter_count()
    );
    Ok((Box::new(dreamer), device))
}

/// `runs/<presets>-<task>-seed<seed>`, with characters unsafe in file names replaced.
fn default_run_dir(presets: &[String], config: &Config) -> PathBuf {
    let presets = if presets.is_empty() {
        "defaults".to_string()
    } else {
        presets.join("+")
    };
    let name = format!("{presets}-{}-seed{}", config.env.task, config.seed);
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_+.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    Path::new("runs").join(safe)
}

fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>7} [{bar:30}] {human_pos}/{human_len} {msg} ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar
}

fn phase_name(phase: Phase) -> &'static str {
    match phase {
        Phase::Prefill => "prefill",
        Phase::Train => "train",
        Phase::Eval => "eval",
        Phase::Done => "done",
    }
}

fn progress_message(p: &Progress) -> String {
    let mut msg = format!(
        "| {:.0} steps/s | {:.1} updates/s",
        p.env_steps_per_s, p.updates_per_s
    );
    if let Some(r) = p.last_return {
        msg.push_str(&format!(" | return {r:.2}"));
    }
    if let Some(r) = p.last_eval_return {
        msg.push_str(&format!(" | eval {r:.2}"));
    }
    msg
}

/// Usage errors of the experiment layer (a changed config, a wrong directory) exit with 2.
pub fn experiment_error(e: ExperimentError) -> anyhow::Error {
    if e.is_usage() {
        UsageError::from_error(&e).into()
    } else {
        anyhow::Error::new(e)
    }
}

#[cfg(test)]
mod tests {
    use clap::{Args, FromArgMatches};

    fn parse<T: Args + FromArgMatches>(args: &[&str]) -> T {
        let cmd = T::augment_args(clap::Command::new("maps"));
        let matches = cmd
            .try_get_matches_from(std::iter::once("maps").chain(args.iter().copied()))
            .unwrap();
        T::from_arg_matches(&matches).unwrap()
    }

    /// The whole command with the real agent at smoke-test scale: train, re-run (a finished
    /// run does nothing more), a changed configuration refused as a usage error, then eval.
    #[test]
    fn train_resume_refuse_and_eval_at_tiny_scale() {
        let dir = std::env::temp_dir().join(format!("maps-cli-train-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        // Evaluation is exercised by `maps eval` below; episodes of an untrained agent run to
        // the 250-step limit, so the run itself skips them to stay fast.
        let args = [
            "--preset",
            "microgrid,tiny",
            "--steps",
            "150",
            "--set",
            "train.eval_every=0",
            "--run-dir",
            d,
        ];
        super::run(parse(&args)).unwrap();
        for f in [
            "config.toml",
            "run.json",
            "metrics.jsonl",
            "episodes.csv",
            "log.txt",
            "checkpoint/state.json",
        ] {
            assert!(dir.join(f).exists(), "{f} missing");
        }
        let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        assert!(metrics.contains("\"train/model_loss\""), "{metrics}");

        super::run(parse(&args)).unwrap();
        assert!(std::fs::read_to_string(dir.join("log.txt"))
            .unwrap()
            .contains("resumed at step 150"));

        let mut changed = args.to_vec();
        changed.extend(["--set", "train.batch=8"]);
        let e = super::run(parse(&changed)).unwrap_err();
        let usage = e
            .downcast_ref::<crate::usage::UsageError>()
            .expect("a usage error");
        assert!(usage.message.contains("train.batch: 4 -> 8"), "{usage}");

        crate::eval::run(parse(&["--run-dir", d, "--episodes", "1"])).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// True when the Gymnasium bridge can start Space Invaders. Otherwise the calling test is
    /// skipped with a printed reason, unless `MAPS_REQUIRE_ALE=1` (CI) makes it a failure.
    fn ale_available() -> bool {
        let config = maps_gym::AtariConfig::default();
        match maps_gym::GymEnv::new("gym:ALE/SpaceInvaders-v5", &config, 0) {
            Ok(_) => true,
            Err(e) if e.is_missing_dependency() => {
                if std::env::var("MAPS_REQUIRE_ALE").as_deref() == Ok("1") {
                    panic!("MAPS_REQUIRE_ALE=1 but {e}");
                }
                eprintln!("skipped: {e}");
                false
            }
            Err(e) => panic!("{e}"),
        }
    }

    /// `maps train --preset atari,tiny` on Space Invaders: two worker processes stepped
    /// together, a few hundred agent steps with updates, evaluations and checkpoints, then an
    /// extension that resumes by replaying both running episodes through the pool. The
    /// `[env.atari]` frame limit makes episodes end within the run (400 frames: at most 100
    /// agent steps).
    #[test]
    fn atari_training_smoke_run() {
        if !ale_available() {
            return;
        }
        let dir = std::env::temp_dir().join(format!("maps-cli-atari-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        let mut args = vec![
            "--preset",
            "atari,tiny",
            "--task",
            "gym:ALE/SpaceInvaders-v5",
            "--set",
            "train.envs=2",
            "--set",
            "env.atari.max_frames=400",
            "--set",
            "train.eval_episodes=1",
            // One libtorch thread: the workers need the other cores.
            "--set",
            "agent.threads=1",
            "--run-dir",
            d,
        ];
        super::run(parse(&args)).unwrap();

        let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(read("config.toml").contains("max_frames = 400"));
        let metrics: Vec<serde_json::Value> = read("metrics.jsonl")
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        // tiny: 300 steps, a line every 50, 1 pretrain update at the end of the 100-step
        // prefill and one every 20 steps after it.
        let logged: Vec<(u64, f64)> = metrics
            .iter()
            .filter_map(|m| Some((m["step"].as_u64()?, m.get("progress/updates")?.as_f64()?)))
            .collect();
        let steps: Vec<u64> = logged.iter().map(|l| l.0).collect();
        assert_eq!(steps, [50, 100, 150, 200, 250, 300]);
        assert_eq!(logged.last().unwrap().1, 11.0);
        assert!(metrics.iter().any(|m| m.get("train/model_loss").is_some()));
        let eval_steps: Vec<u64> = metrics
            .iter()
            .filter(|m| m.get("eval/return_mean").is_some())
            .map(|m| m["step"].as_u64().unwrap())
            .collect();
        assert_eq!(eval_steps, [0, 150, 300]);

        let episodes = read("episodes.csv");
        let train: Vec<Vec<&str>> = episodes
            .lines()
            .filter(|l| l.contains(",train,"))
            .map(|l| l.split(',').collect())
            .collect();
        // Each environment ran 150 steps: one whole episode of at most 100 steps each.
        assert_eq!(train.len(), 2, "{episodes}");
        for e in &train {
            let length: u64 = e[3].parse().unwrap();
            assert!((90..=100).contains(&length), "{episodes}");
            assert_eq!(e[4], "gym:ALE/SpaceInvaders-v5");
        }
        let state: serde_json::Value =
            serde_json::from_str(&read("checkpoint/state.json")).unwrap();
        assert_eq!(state["step"], 300);
        assert_eq!(state["driver"]["slots"].as_array().unwrap().len(), 2);

        // Extending the run replays both running episodes (ALE is deterministic given the
        // episode's seed) and goes on.
        args.extend(["--steps", "340"]);
        super::run(parse(&args)).unwrap();
        let log = read("log.txt");
        assert!(log.contains("resumed at step 300"), "{log}");
        assert!(!log.contains("did not replay"), "{log}");
        assert!(log.contains("finished: 340 steps"), "{log}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
