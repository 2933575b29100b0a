//! `maps envs`: list the registered environments, show one, or step one with given actions.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use maps_env::doorkey::GridObs;
use maps_env::registry::{self, EnvOptions, RegistryError};
use maps_env::Env;
use serde_json::json;

use crate::png_out::write_png;
use crate::usage::UsageError;

#[derive(Args)]
pub struct EnvsArgs {
    #[command(subcommand)]
    command: EnvsCommand,
}

#[derive(Subcommand)]
enum EnvsCommand {
    /// List every registered environment id with its spaces.
    List,
    /// Reset an environment and print its grid as text; `--png` also writes the rendering.
    ///
    /// Example: `maps envs show MiniGrid-DoorKey-8x8-v0 --seed 7 --png doorkey.png`
    Show(ShowArgs),
    /// Reset an environment and apply actions, printing one JSON object per line on stdout:
    /// `{"reset": …, "obs": "<hex>"}`, then per step
    /// `{"action": a, "reward": r, "terminated": b, "truncated": b, "obs": "<hex>"}`.
    /// Observation bytes are hex in MiniGrid's array order (`[x][y][c]` for symbolic and full,
    /// HWC row-major for RGB). Stepping continues past the end of an episode without a reset,
    /// exactly as a Python loop calling `env.step` would.
    ///
    /// Example: `maps envs rollout microgrid --seed 3 --actions 2,2,1,5 --obs full`
    Rollout(RolloutArgs),
}

#[derive(Args)]
struct ShowArgs {
    /// Environment id, e.g. `microgrid`, `macrogrid`, `MiniGrid-DoorKey-16x16-v0`.
    id: String,
    /// Seed of the reset (Gymnasium's `reset(seed=N)`), a non-negative integer.
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    seed: String,
    /// Also write the full-grid RGB rendering to this PNG file, e.g. `--png grid.png`.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Tile size of the PNG rendering in pixels, e.g. `--tile-size 32`.
    #[arg(long, default_value_t = 32)]
    tile_size: usize,
    /// Do not highlight the cells the agent sees in the PNG.
    #[arg(long)]
    no_highlight: bool,
}

#[derive(Args)]
struct RolloutArgs {
    /// Environment id, e.g. `microgrid`.
    id: String,
    /// Seed of the reset (Gymnasium's `reset(seed=N)`), a non-negative integer.
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    seed: String,
    /// Comma-separated actions, e.g. `2,2,1,5` (0 left, 1 right, 2 forward, 3 pickup, 4 drop,
    /// 5 toggle, 6 done).
    #[arg(long, default_value = "")]
    actions: String,
    /// Which observation to print: the agent's symbolic view, the fully observed encoding, the
    /// full-grid RGB rendering, or the agent-view RGB rendering. Default: the id's own.
    #[arg(long, value_enum)]
    obs: Option<ObsArg>,
    /// RGB tile size in pixels, e.g. `--tile-size 8`.
    #[arg(long, default_value_t = 8)]
    tile_size: usize,
    /// Do not highlight the agent's visible cells in RGB observations.
    #[arg(long)]
    no_highlight: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum ObsArg {
    Symbolic,
    Full,
    Rgb,
    RgbPartial,
}

impl ObsArg {
    fn grid_obs(self) -> GridObs {
        match self {
            ObsArg::Symbolic => GridObs::Symbolic,
            ObsArg::Full => GridObs::Full,
            ObsArg::Rgb => GridObs::Rgb,
            ObsArg::RgbPartial => GridObs::RgbPartial,
        }
    }
}

pub fn run(args: EnvsArgs) -> anyhow::Result<()> {
    match args.command {
        EnvsCommand::List => list(),
        EnvsCommand::Show(a) => show(a),
        EnvsCommand::Rollout(a) => rollout(a),
    }
}

fn parse_seed(text: &str) -> Result<u64, UsageError> {
    text.trim().parse::<u64>().map_err(|_| {
        UsageError::new(
            format!("invalid seed `{text}`"),
            "a seed is a non-negative integer below 2^64, e.g. `--seed 42`",
        )
    })
}

fn parse_actions(text: &str, n: usize) -> Result<Vec<usize>, UsageError> {
    let hint = || {
        format!(
            "actions are integers 0..={} separated by commas, e.g. `--actions 2,2,1,5`",
            n - 1
        )
    };
    text.split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| match t.parse::<usize>() {
            Ok(a) if a < n => Ok(a),
            Ok(a) => Err(UsageError::new(
                format!("action {a} is out of range for this environment's {n} actions"),
                hint(),
            )),
            Err(_) => Err(UsageError::new(format!("invalid action `{t}`"), hint())),
        })
        .collect()
}

fn make(id: &str, seed: u64, options: EnvOptions) -> Result<Box<dyn Env>, RegistryError> {
    registry::make_with(id, seed, options)
}

fn list() -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<28} {:<22} {:>7}  description",
        "id", "observation", "actions"
    )?;
    for spec in registry::SPECS {
        let env = registry::make(spec.id, 0)?;
        let space = env.observation_space();
        let obs = format!(
            "{} {}x{}x{}",
            space.kind.name(),
            space.shape[0],
            space.shape[1],
            space.shape[2]
        );
        writeln!(
            out,
            "{:<28} {:<22} {:>7}  {}",
            spec.id,
            obs,
            env.action_space().n,
            spec.description
        )?;
    }
    Ok(())
}

fn show(args: ShowArgs) -> anyhow::Result<()> {
    let seed = parse_seed(&args.seed)?;
    let options = EnvOptions {
        tile_size: Some(args.tile_size),
        highlight: Some(!args.no_highlight),
        ..Default::default()
    };
    let mut env = make(&args.id, seed, options)?;
    env.reset(Some(seed))?;
    let text = env.render_text().unwrap_or_default();
    print!("{text}");
    if !text.ends_with('\n') {
        println!();
    }
    if let Some(path) = &args.png {
        let frame = env
            .render()
            .context("this environment cannot render an image")?;
        write_png(path, &frame)?;
        eprintln!(
            "wrote {} ({}x{} pixels)",
            path.display(),
            frame.shape[1],
            frame.shape[0]
        );
    }
    Ok(())
}

fn rollout(args: RolloutArgs) -> anyhow::Result<()> {
    let seed = parse_seed(&args.seed)?;
    let options = EnvOptions {
        obs: args.obs.map(ObsArg::grid_obs),
        tile_size: Some(args.tile_size),
        highlight: Some(!args.no_highlight),
        max_steps: None,
    };
    let mut env = make(&args.id, seed, options)?;
    let actions = parse_actions(&args.actions, env.action_space().n)?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let obs = env.reset(Some(seed))?;
    // Written by hand so that the keys keep the documented order.
    let [s0, s1, s2] = obs.shape;
    writeln!(
        out,
        r#"{{"reset": {{"id": {}, "seed": {seed}, "kind": "{}", "shape": [{s0}, {s1}, {s2}]}}, "obs": "{}"}}"#,
        json!(env.id()),
        obs.kind.name(),
        obs.to_hex()
    )?;
    for action in actions {
        let step = env.step(action)?;
        writeln!(
            out,
            r#"{{"action": {action}, "reward": {}, "terminated": {}, "truncated": {}, "obs": "{}"}}"#,
            json!(step.reward),
            step.terminated,
            step.truncated,
            step.obs.to_hex()
        )?;
    }
    out.flush()?;
    Ok(())
}
