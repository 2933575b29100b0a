//! `maps augment`: the augmentation catalog (`list`) and its picture gallery (`gallery`).

use std::path::PathBuf;

use anyhow::Context;
use maps_augment::gallery::{gallery, mosaic, GalleryRow};
use maps_augment::{AugId, AugmentParams, Augmentation, TaskInfo};
use maps_env::{Env, ObsKind, Observation};

/// Arguments of `maps augment`.
#[derive(clap::Args, Debug)]
pub struct AugmentArgs {
    #[command(subcommand)]
    command: AugmentCommand,
}

#[derive(clap::Subcommand, Debug)]
enum AugmentCommand {
    /// List every augmentation: id, kind, whether it draws every step, what it does, and
    /// whether it fits an environment (`maps augment list --env macrogrid`).
    List {
        /// Mark which augmentations fit this environment (any task id).
        #[arg(long)]
        env: Option<String>,
    },
    /// Render the original and every augmentation that fits an environment to PNG, a short
    /// episode each (`maps augment gallery --env macrogrid --out gallery/`).
    Gallery(GalleryArgs),
}

/// Arguments of `maps augment gallery`.
#[derive(clap::Args, Debug)]
struct GalleryArgs {
    /// Environment: microgrid, macrogrid, any registered id, or a Gymnasium image task
    /// (`gym:ALE/SpaceInvaders-v5`, needs Python with gymnasium and ale-py).
    #[arg(long)]
    env: String,
    /// Output folder (created): one `NN-<id>.png` strip per augmentation and `gallery.png`,
    /// every row labelled with its augmentation id.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the episode and of the augmentations' draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frames per strip (the reset observation and steps − 1 actions).
    #[arg(long, default_value_t = 6)]
    steps: usize,
    /// Integer upscaling of every frame (nearest neighbour), e.g. 2 or 4 for small grids.
    #[arg(long, default_value_t = 2)]
    scale: usize,
    /// Augmentation parameters as TOML, the config's `[augment]` table
    /// (e.g. `--params 'black-flicker.p = 0.5'`).
    #[arg(long)]
    params: Option<String>,
}

/// Runs `maps augment …`.
pub fn run(args: AugmentArgs) -> anyhow::Result<()> {
    match args.command {
        AugmentCommand::List { env } => list(env.as_deref()),
        AugmentCommand::Gallery(g) => run_gallery(g),
    }
}

/// Builds any task id (native, `gym:`, augmented, a group of one) with the default `[env]`
/// settings.
fn make_env(id: &str, seed: u64) -> anyhow::Result<Box<dyn Env>> {
    let defaults = crate::config::resolve_or_usage(&[], &[])?;
    Ok(crate::tasks::make_env(&defaults.env, id, seed)?)
}

fn list(env: Option<&str>) -> anyhow::Result<()> {
    let info = match env {
        Some(id) => Some(TaskInfo::of_env(make_env(id, 0)?.as_ref())),
        None => None,
    };
    let params = AugmentParams::default();
    println!("{:<26} {:<4} {:<9} what it does", "id", "kind", "per-step");
    for id in AugId::ALL {
        let fits = match &info {
            Some(i) => match Augmentation::new(id, &params).check(i) {
                Ok(()) => "  [fits]".to_string(),
                Err(_) => "  [does not fit]".to_string(),
            },
            None => String::new(),
        };
        let step = if id.per_step() { "yes" } else { "no" };
        println!(
            "{:<26} {:<4} {:<9} {}{}",
            id.name(),
            id.kind().letter(),
            step,
            id.summary(),
            fits
        );
    }
    Ok(())
}

fn run_gallery(args: GalleryArgs) -> anyhow::Result<()> {
    let params: AugmentParams = match &args.params {
        Some(text) => {
            let value: toml::Value = toml::from_str(text).context("--params is not valid TOML")?;
            value.try_into().context(
                "--params has an unknown key or a wrong type (see docs/augmentations.md)",
            )?
        }
        None => AugmentParams::default(),
    };
    // Fail early, with the registry's message, on an unknown id.
    make_env(&args.env, args.seed)?;
    let id = args.env.clone();
    let seed = args.seed;
    let mut failure = None;
    let mut make = || match make_env(&id, seed) {
        Ok(env) => env,
        Err(e) => {
            failure = Some(e);
            Box::new(Dead) as Box<dyn Env>
        }
    };
    let mut rows = gallery(&mut make, args.seed, args.steps.max(1), &params)?;
    if let Some(e) = failure {
        return Err(e);
    }
    for row in &mut rows {
        for f in &mut row.frames {
            *f = maps_augment::picture::upscale(f, args.scale.max(1));
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let names: Vec<&str> = rows.iter().map(|r: &GalleryRow| r.name.as_str()).collect();
    for (i, row) in rows.iter().enumerate() {
        let path = args.out.join(format!("{i:02}-{}.png", row.name));
        let strip = mosaic(std::slice::from_ref(row), 2);
        crate::png_out::write_png(
            &path,
            &crate::png_out::labelled(&strip, &names, &[row.name.as_str()], 2),
        )?;
    }
    let all = args.out.join("gallery.png");
    crate::png_out::write_png(
        &all,
        &crate::png_out::labelled(&mosaic(&rows, 2), &names, &names, 2),
    )?;
    eprintln!(
        "wrote {} strips and {} (rows: {})",
        rows.len(),
        all.display(),
        names.join(", ")
    );
    Ok(())
}

/// Stands in for an environment that failed to start after the first one did; its failure is
/// reported instead of its (empty) pictures.
struct Dead;

impl Env for Dead {
    fn id(&self) -> &str {
        "unavailable"
    }
    fn observation_space(&self) -> maps_env::ObservationSpace {
        maps_env::ObservationSpace {
            kind: ObsKind::Rgb,
            shape: [1, 1, 3],
            high: 255,
        }
    }
    fn action_space(&self) -> maps_env::ActionSpace {
        maps_env::ActionSpace { n: 1 }
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Observation, maps_env::EnvError> {
        Ok(Observation::zeros(ObsKind::Rgb, [1, 1, 3]))
    }
    fn step(&mut self, _action: maps_env::Action) -> Result<maps_env::Step, maps_env::EnvError> {
        Err(maps_env::EnvError::NotReset)
    }
}
