//! What `train`, `pretrain` and `finetune` share: resolving the flags into a configuration,
//! the default run directory, building the agent, the stop signals, the progress bar, and the
//! summary line printed at the end.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use maps_config::Config;
use maps_env::{ActionSpace, ObservationSpace};
use maps_experiment::{
    Agent, Build, Hooks, Phase, Progress, Provenance, RunDir, RunStart, Source, Transferable,
};
use serde_json::json;

/// The flags every training command takes.
#[derive(Args, Clone, Debug, Default)]
pub struct RunArgs {
    /// Presets applied left to right over the defaults: built-in names (`maps config list`)
    /// or paths to .toml files, comma-separated or repeated, e.g. `--preset microgrid,cpu`.
    #[arg(long, value_delimiter = ',')]
    pub preset: Vec<String>,
    /// Seed of the run (sets `seed`), e.g. `--seed 3`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// The run directory; an existing one is resumed. Default: under `runs/`, named after
    /// the presets, task and seed, so that re-running the same command resumes.
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// The run's method as `maps report` names it (sets `label`), e.g. `--label maps-P+D`.
    #[arg(long)]
    pub label: Option<String>,
    /// Override one key after the presets, e.g. `--set train.batch=16` (repeatable; the value
    /// is TOML, bare words are strings).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl RunArgs {
    /// The `--set` list with the shared flags appended (they win over explicit sets).
    pub fn sets(&self) -> Vec<String> {
        let mut sets = self.set.clone();
        if let Some(seed) = self.seed {
            sets.push(format!("seed={seed}"));
        }
        if let Some(label) = &self.label {
            sets.push(format!("label={}", toml::Value::String(label.clone())));
        }
        sets
    }
}

/// `runs/<prefix>-<presets>-<what>-seed<seed>`, with characters unsafe in file names replaced.
pub fn default_run_dir(prefix: &str, presets: &[String], what: &str, seed: u64) -> PathBuf {
    let presets = if presets.is_empty() {
        "defaults".to_string()
    } else {
        presets.join("+")
    };
    let name = if prefix.is_empty() {
        format!("{presets}-{what}-seed{seed}")
    } else {
        format!("{prefix}-{presets}-{what}-seed{seed}")
    };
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

/// The DreamerV2 agent for `config` and the task's spaces, with a description of its device:
/// built as the run's configuration says, its `finetune.freeze` components frozen (before any
/// checkpoint is loaded, whose optimizers then have no moments for them).
///
/// A configuration the agent cannot build (CUDA requested where there is none, a conv encoder
/// for symbolic observations) is a usage error.
pub fn build_agent(
    config: &Config,
    obs_space: ObservationSpace,
    action_space: ActionSpace,
) -> anyhow::Result<(Box<maps_agent::agent::Dreamer>, String)> {
    let mut dreamer =
        maps_agent::agent::Dreamer::new(&config.agent, &obs_space, &action_space, config.seed)?;
    dreamer.freeze_components(&config.finetune.freeze);
    let device = format!(
        "{:?}, {} parameters",
        dreamer.device,
        dreamer.parameter_count()
    );
    Ok((Box::new(dreamer), device))
}

/// Which loop a command runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Job {
    /// `maps_experiment::train` (`maps train`, `maps finetune`), counted in agent steps.
    Train,
    /// `maps_experiment::pretrain` (`maps pretrain`), counted in updates.
    Pretrain,
}

/// Opens (or resumes) the run directory and runs `job`'s loop in it with a progress bar,
/// stopping cleanly on Ctrl-C or SIGTERM (a checkpoint, then the error
/// [`Stopped`](crate::usage::Stopped): exit 130); prints the summary line on stdout. `before`
/// runs once the directory is open and before the loop: the command announces the run there,
/// and a fine-tuning run whose agent took its components writes `transfer.json` (the
/// components were loaded before, when the agent was prepared).
pub fn run_phase(
    config: &Config,
    run_dir: &Path,
    agent: &mut dyn Agent,
    device: &str,
    job: Job,
    before: &mut dyn FnMut(&RunDir) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let kind = match job {
        Job::Pretrain => "pretrain",
        Job::Train if config.finetune.from.is_empty() => "train",
        Job::Train => "finetune",
    };
    let provenance = Provenance::current(env!("CARGO_PKG_VERSION"), build(), device, kind);
    let run = RunDir::open(run_dir, config, &provenance)?;
    before(&run)?;

    // Ctrl-C and SIGTERM (what Slurm, systemd and `timeout` send) ask the loop to checkpoint
    // and stop; a second signal ends the process at once.
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::Relaxed) {
                std::process::exit(130);
            }
            eprintln!("\nstopping: writing a checkpoint (signal again to quit at once)");
        });
    }

    let total = match job {
        Job::Train => config.train.steps,
        Job::Pretrain => config.pretrain.updates,
    };
    let bar = progress_bar(total);
    let mut first = true;
    let mut on_progress = |p: &Progress| {
        if first {
            bar.set_position(p.position());
            bar.reset_eta();
            first = false;
        }
        bar.set_position(p.position());
        bar.set_prefix(phase_name(p.phase));
        bar.set_message(progress_message(p));
    };
    let hooks = Hooks {
        progress: Some(&mut on_progress),
        stop: Some(&stop),
    };
    let envs = crate::tasks::TaskEnvs(&config.env);
    let result = match job {
        Job::Train => maps_experiment::train(config, &run, agent, &envs, hooks),
        Job::Pretrain => maps_experiment::pretrain(config, &run, agent, &envs, hooks),
    };
    let summary = match result {
        Ok(summary) => summary,
        Err(e) => {
            // log.txt says why the run ended, with the whole cause chain and the hint.
            let e = anyhow::Error::new(e);
            let line = format!("failed: {}", crate::usage::describe(&e).log_line());
            let _ = run.append_log(&line);
            return Err(e);
        }
    };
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
        let at = match job {
            Job::Train => format!("step {}", summary.step),
            Job::Pretrain => format!("update {}", summary.updates),
        };
        return Err(crate::usage::Stopped { at }.into());
    }
    Ok(())
}

/// Prints whether the run starts or resumes.
pub fn announce(run: &RunDir, what: &str, device: &str) {
    eprintln!(
        "{} run {}: {what} (device {device})",
        match run.start() {
            RunStart::Fresh => "starting",
            RunStart::Resumed => "resuming",
        },
        run.root().display(),
    );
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
        Phase::Pretrain => "update",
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

/// Reads a run that a command only reads (the source of a fine-tuning run, a run to
/// reconstruct with) and warns on stderr when its newest checkpoint failed verification and
/// the previous one is used.
pub fn open_source(dir: &Path) -> anyhow::Result<Source> {
    let source = Source::open(dir)?;
    warn_fallback(&source.warnings);
    Ok(source)
}

/// The newest checkpoint of a run that verifies, for `maps eval`; warns on stderr as
/// [`open_source`] does.
pub fn readable_checkpoint(dir: &Path) -> anyhow::Result<PathBuf> {
    let found = maps_experiment::checkpoint::readable(dir)?;
    warn_fallback(&found.warnings);
    Ok(found.dir)
}

fn warn_fallback(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}; using the previous checkpoint");
    }
}

/// The commit this binary was built from, as its build script read it.
fn build() -> Build {
    let some = |s: &'static str| (!s.is_empty()).then(|| s.to_string());
    Build {
        commit: some(env!("MAPS_GIT_COMMIT")),
        dirty: some(env!("MAPS_GIT_DIRTY")).map(|d| d == "true"),
    }
}
