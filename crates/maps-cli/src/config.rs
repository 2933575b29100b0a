//! `maps config`: print the resolved configuration of a preset stack, or list the presets.

use std::io::Write;

use anyhow::Context;
use clap::{Args, Subcommand};
use maps_config::{preset_names, preset_text, resolve, to_toml_string, Config};

#[derive(Args)]
pub struct ConfigArgs {
    #[command(subcommand)]
    command: ConfigCommand,
}

#[derive(Subcommand)]
enum ConfigCommand {
    /// Print the resolved configuration (every key) as TOML on stdout.
    ///
    /// Example: `maps config show --preset macrogrid,cpu --set train.steps=5000`
    Show(ShowArgs),
    /// List the built-in presets with what each is for.
    ///
    /// Example: `maps config list`
    List,
}

#[derive(Args)]
struct ShowArgs {
    /// Presets applied left to right over the defaults: built-in names or paths to .toml
    /// files, comma-separated or repeated, e.g. `--preset microgrid,cpu`.
    #[arg(long, value_delimiter = ',')]
    preset: Vec<String>,
    /// Override one key after the presets, e.g. `--set agent.optim.model_lr=3e-4`
    /// (repeatable; the value is TOML, bare words are strings).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// Runs `maps config …`.
pub fn run(args: ConfigArgs) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match args.command {
        ConfigCommand::Show(a) => {
            let config = resolve_or_usage(&a.preset, &a.set)?;
            let header = if a.preset.is_empty() {
                "defaults".to_string()
            } else {
                a.preset.join(",")
            };
            writeln!(out, "# maps config show: presets {header}")?;
            for s in &a.set {
                writeln!(out, "# --set {s}")?;
            }
            writeln!(out)?;
            write!(out, "{}", to_toml_string(&config))?;
        }
        ConfigCommand::List => {
            for name in preset_names() {
                let text = preset_text(name).expect("listed presets exist");
                writeln!(out, "{name:<18} {}", summary(text))?;
            }
        }
    }
    out.flush().context("cannot write to stdout")?;
    Ok(())
}

/// Resolves presets and overrides; a configuration mistake is a usage error (exit code 2, the
/// class of every [`maps_config::ConfigError`]).
pub fn resolve_or_usage(presets: &[String], sets: &[String]) -> anyhow::Result<Config> {
    let names: Vec<&str> = presets.iter().map(String::as_str).collect();
    Ok(resolve(&names, sets)?.0)
}

/// The first sentence of a preset file's leading comment.
fn summary(text: &str) -> String {
    let comment: Vec<&str> = text
        .lines()
        .take_while(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim())
        .collect();
    let joined = comment.join(" ");
    joined
        .split(". ")
        .next()
        .unwrap_or("")
        .trim_end_matches('.')
        .to_string()
}
