//! `maps pretrain`: pre-train a world model for transfer — MAPS, naive pre-training or Reptile
//! on one or several tasks (spec §5, §7); re-running the same command resumes it.

use clap::Args;
use maps_config::{Config, PretrainMethod};

use crate::config::resolve_or_usage;
use crate::runner::{announce, build_agent, default_run_dir, run_phase, Job, RunArgs};
use crate::tasks::expand_tasks;
use crate::train::spaces_of;
use crate::usage::UsageError;

#[derive(Args)]
pub struct PretrainArgs {
    /// A pre-training task (sets `pretrain.tasks`; repeatable or comma-separated; groups such
    /// as `atari-similar-multi` expand to their games), e.g. `--task microgrid`.
    #[arg(long = "task", value_delimiter = ',')]
    tasks: Vec<String>,
    /// `maps`, `naive` or `reptile` (sets `pretrain.method`), e.g. `--method reptile`.
    #[arg(long)]
    method: Option<String>,
    /// The augmentation set (sets `pretrain.augment`): groups P, D, S joined by `+`, ids,
    /// `id:weight`, comma-separated, e.g. `--augment P+D` or `--augment hflip:2,random-noop`.
    #[arg(long)]
    augment: Option<String>,
    /// An augmentation left out of the set with its whole family (sets `pretrain.holdout`;
    /// repeatable), e.g. `--holdout exterior-noisy-color-swap` (also drops
    /// `exterior-color-swap`) for a stricter protocol than the thesis', which holds nothing out.
    #[arg(long, value_delimiter = ',')]
    holdout: Vec<String>,
    /// World-model updates in all (sets `pretrain.updates`; Algorithm 4.1's pre-training
    /// steps), e.g. `--updates 20000`. `--steps` is the same flag.
    #[arg(long, alias = "steps")]
    updates: Option<u64>,
    #[command(flatten)]
    run: RunArgs,
}

/// Runs `maps pretrain …`.
pub fn run(args: PretrainArgs) -> anyhow::Result<()> {
    let mut sets = args.run.sets();
    if !args.tasks.is_empty() {
        sets.push(format!("pretrain.tasks={}", toml_list(&args.tasks)));
    }
    if let Some(method) = &args.method {
        sets.push(format!(
            "pretrain.method={}",
            toml::Value::String(method.clone())
        ));
    }
    if let Some(augment) = &args.augment {
        sets.push(format!(
            "pretrain.augment={}",
            toml::Value::String(augment.clone())
        ));
    }
    if !args.holdout.is_empty() {
        sets.push(format!("pretrain.holdout={}", toml_list(&args.holdout)));
    }
    if let Some(updates) = args.updates {
        sets.push(format!("pretrain.updates={updates}"));
    }
    let config = resolve(&args.run.preset, sets)?;
    let p = &config.pretrain;
    let run_dir = args.run.run_dir.clone().unwrap_or_else(|| {
        let what = format!("{}-{}", method_name(p.method), p.tasks.join("+"));
        default_run_dir("pretrain", &args.run.preset, &what, config.seed)
    });

    let (obs_space, action_space) = spaces_of(&config, &p.tasks[0])?;
    let (mut agent, device) = build_agent(&config, obs_space, action_space)?;
    let what = format!(
        "{} pre-training on {}, {} updates",
        method_name(p.method),
        p.tasks.join(", "),
        p.updates
    );
    run_phase(
        &config,
        &run_dir,
        agent.as_mut(),
        &device,
        Job::Pretrain,
        &mut |run| {
            announce(run, &what, &device);
            Ok(())
        },
    )
}

/// The configuration with the task groups of `pretrain.tasks` expanded, and `env.task` set to
/// the first pre-training task (so that `maps eval` and `maps reconstruct` of the run default
/// to it).
fn resolve(presets: &[String], mut sets: Vec<String>) -> anyhow::Result<Config> {
    let config = resolve_or_usage(presets, &sets)?;
    let tasks = expand_tasks(&config.pretrain.tasks);
    if tasks.is_empty() {
        return Err(UsageError::new(
            "no pre-training task",
            "name one with --task, e.g. --task microgrid",
        )
        .into());
    }
    sets.push(format!("pretrain.tasks={}", toml_list(&tasks)));
    sets.push(format!(
        "env.task={}",
        toml::Value::String(tasks[0].clone())
    ));
    resolve_or_usage(presets, &sets)
}

/// A list of strings as a TOML array, for a `--set` value.
fn toml_list(items: &[String]) -> toml::Value {
    toml::Value::Array(
        items
            .iter()
            .map(|t| toml::Value::String(t.clone()))
            .collect(),
    )
}

fn method_name(method: PretrainMethod) -> &'static str {
    match method {
        PretrainMethod::Maps => "maps",
        PretrainMethod::Naive => "naive",
        PretrainMethod::Reptile => "reptile",
    }
}
