//! The `maps` binary: a thin layer over the library crates. Data goes to stdout, logs and
//! progress to stderr. Exit codes: 0 success, 1 a run failed, 2 usage or config error.

mod augment;
mod config;
mod envs;
mod eval;
mod finetune;
mod png_out;
mod pretrain;
mod reconstruct;
mod report;
mod runner;
mod slurm;
mod sweep;
mod tasks;
mod train;
mod usage;

/// What the commands' tests share.
#[cfg(test)]
mod test_support {
    use clap::{Args, FromArgMatches};

    /// Parses a subcommand's arguments as the binary would (`args` without the program name).
    pub fn parse<T: Args + FromArgMatches>(args: &[&str]) -> T {
        let cmd = T::augment_args(clap::Command::new("maps"));
        let matches = cmd
            .try_get_matches_from(std::iter::once("maps").chain(args.iter().copied()))
            .unwrap();
        T::from_arg_matches(&matches).unwrap()
    }
}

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
    /// The zero-shot reconstruction figure: runs' world models on the same episodes of a task,
    /// a row per run (`maps reconstruct --from RUN_A --from RUN_B --task microgrid+hflip --out
    /// recon.png`).
    Reconstruct(reconstruct::ReconstructArgs),
    /// Print, run (`--jobs N`) or submit to Slurm (`--backend slurm`) an experiment file's
    /// runs (`maps sweep configs/experiments/ablation-same-task.toml --jobs 2`).
    Sweep(sweep::SweepArgs),
    /// Greedy evaluation episodes of a run's last checkpoint (`maps eval --run-dir DIR`).
    Eval(eval::EvalArgs),
    /// Show resolved configurations and list presets (`maps config show --preset atari`).
    Config(config::ConfigArgs),
    /// Tables and figures of every run under some folders: learning curves, transfer metrics,
    /// bootstrap intervals (`maps report runs/ --out report/`).
    Report(report::ReportArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => usage::report(&err),
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Envs(args) => envs::run(args),
        Command::Augment(args) => augment::run(args),
        Command::Train(args) => train::run(args),
        Command::Pretrain(args) => pretrain::run(args),
        Command::Finetune(args) => finetune::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Reconstruct(args) => reconstruct::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Config(args) => config::run(args),
        Command::Report(args) => report::run(args),
    }
}

/// Runs the command that `args` (subcommand first, as typed after `maps`) name, in this
/// process: how `maps sweep --index I` runs one run of an experiment.
pub fn dispatch(args: &[String]) -> anyhow::Result<()> {
    let argv = std::iter::once("maps".to_string()).chain(args.iter().cloned());
    let cli = Cli::try_parse_from(argv).map_err(|e| {
        usage::UsageError::new(
            format!("the run's arguments do not parse: {}", e.to_string().trim()),
            "check the experiment file's fields",
        )
    })?;
    run(cli.command)
}
