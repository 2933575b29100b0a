//! The `maps` binary: a thin layer over the library crates. Data goes to stdout, logs and
//! progress to stderr. Exit codes: 0 success, 1 a run failed, 2 usage or config error.

mod augment;
mod config;
mod envs;
mod eval;
mod finetune;
mod png_out;
mod pretrain;
mod runner;
mod tasks;
mod train;
mod usage;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Pre-training model-based RL agents (DreamerV2 + MAPS) so that they transfer to new tasks.
#[derive(Parser)]
#[command(name = "maps", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List, show and step environments (`maps envs list`, `maps envs show microgrid --seed 3`).
    Envs(envs::EnvsArgs),
    /// List augmentations and render their gallery (`maps augment gallery --env macrogrid --out DIR`).
    Augment(augment::AugmentArgs),
    /// Train an agent on one task; re-running the same command resumes
    /// (`maps train --preset microgrid-cpu --task microgrid`).
    Train(train::TrainArgs),
    /// Pre-train a world model for transfer with MAPS, naively or with Reptile, on one or
    /// several tasks (`maps pretrain --preset microgrid-cpu --task microgrid --method maps
    /// --augment P+D`).
    Pretrain(pretrain::PretrainArgs),
    /// Fine-tune a fresh agent on a task with components transferred from a run
    /// (`maps finetune --from RUN --components S+P+R --task microgrid+hflip`).
    Finetune(finetune::FinetuneArgs),
    /// Greedy evaluation episodes of a run's last checkpoint (`maps eval --run-dir DIR`).
    Eval(eval::EvalArgs),
    /// Show resolved configurations and list presets (`maps config show --preset atari`).
    Config(config::ConfigArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envs(args) => envs::run(args),
        Command::Augment(args) => augment::run(args),
        Command::Train(args) => train::run(args),
        Command::Pretrain(args) => pretrain::run(args),
        Command::Finetune(args) => finetune::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Config(args) => config::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => usage::report(&err),
    }
}
