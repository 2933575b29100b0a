//! `maps eval`: evaluation episodes of a run's last checkpoint, greedy by default.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use maps_env::seed::{derive_seed, purpose};
use maps_experiment::checkpoint::agent_dir;
use maps_experiment::eval::EvalEpisode;
use maps_experiment::{evaluate, ActMode, Agent, ReturnStats, RunDir};
use serde_json::json;

use crate::runner::{build_agent, readable_checkpoint};
use crate::tasks::make_pool;
use crate::train::spaces;

#[derive(Args)]
pub struct EvalArgs {
    /// The run directory to evaluate (its last checkpoint), e.g. `--run-dir runs/microgrid`.
    #[arg(long)]
    run_dir: PathBuf,
    /// Number of episodes, e.g. `--episodes 100`.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Seed of the episodes' layouts (default: the run's seed). The episodes are drawn from a
    /// stream apart from the training and in-training evaluation episodes.
    #[arg(long)]
    seed: Option<u64>,
    /// Print JSON (the statistics and every episode) instead of one line of text.
    #[arg(long)]
    json: bool,
    /// The policy: `greedy` (the most likely action, as in-training evaluations) or `sampled`
    /// (actions drawn from the policy, as training episodes), e.g. `--policy sampled` to see
    /// whether a greedy policy that fails is stuck in a loop the sampled one escapes.
    #[arg(long, value_enum, default_value_t = Policy::Greedy)]
    policy: Policy,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Policy {
    Greedy,
    Sampled,
}

/// Runs `maps eval …`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let (config, _) = RunDir::read_config(&args.run_dir)?;
    // A reader: the run may still be training, so nothing in its directory is touched.
    let checkpoint = readable_checkpoint(&args.run_dir)?;
    let (obs_space, action_space) = spaces(&config)?;
    let (mut agent, device) = build_agent(&config, obs_space, action_space)?;
    let dir = agent_dir(&checkpoint);
    agent
        .load(&dir)
        .with_context(|| format!("cannot load the agent from {}", dir.display()))?;

    let seed = args.seed.unwrap_or(config.seed);
    let env_seed = derive_seed(seed, purpose::CLI_EVAL_ENV, 0);
    let mut env = make_pool(&config.env, &config.env.task, &[env_seed])?;
    eprintln!(
        "evaluating {} on {} for {} episodes, {} policy (device {device})",
        args.run_dir.display(),
        config.env.task,
        args.episodes,
        match args.policy {
            Policy::Greedy => "greedy",
            Policy::Sampled => "sampled",
        }
    );
    let episodes = evaluate(
        agent.as_mut(),
        env.as_mut(),
        args.episodes,
        seed,
        purpose::CLI_EVAL,
        0,
        match args.policy {
            Policy::Greedy => ActMode::Eval,
            Policy::Sampled => ActMode::Train,
        },
    )?;
    let stats = ReturnStats::of(&episodes).context("no episodes were run (--episodes 0)")?;
    if args.json {
        let list: Vec<_> = episodes
            .iter()
            .map(|e: &EvalEpisode| json!({ "return": e.ret, "length": e.length }))
            .collect();
        println!(
            "{}",
            json!({ "task": config.env.task, "policy": format!("{:?}", args.policy).to_lowercase(), "stats": stats, "episodes": list })
        );
    } else {
        println!(
            "return {:.4} ± {:.4} (95% CI), std {:.4}, min {:.4}, max {:.4}, mean length {:.1}, {} episodes",
            stats.mean, stats.ci95, stats.std, stats.min, stats.max, stats.mean_length, stats.episodes
        );
    }
    Ok(())
}
