//! `maps reconstruct`: the zero-shot reconstruction figure (thesis Appendix A.3). A run's
//! world model watches an episode of a task (often one it never saw) and the figure shows,
//! frame by frame: the observation, the decoder's reconstruction from the posterior, their
//! difference, the open-loop prediction (the first frames observed, the rest imagined from
//! the recorded actions) and its difference. The mean squared errors go to stdout as JSON.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use maps_augment::gallery::{display, mosaic, GalleryRow};
use maps_augment::sprites::Painter;
use maps_env::seed::{derive_seed, purpose};
use maps_env::{ObsKind, Observation};
use maps_experiment::checkpoint::{agent_dir, read_state};
use maps_experiment::{ActMode, Agent, LoopState, RunDir};
use maps_replay::SequenceBatch;
use serde_json::json;

use crate::png_out::{labelled, upscale, write_png};
use crate::runner::{build_agent, experiment_error, readable_checkpoint};
use crate::tasks::make_env;
use crate::train::spaces_of;
use crate::usage::UsageError;

#[derive(Args)]
pub struct ReconstructArgs {
    /// The run whose world model reconstructs (its last checkpoint), written by `maps train`,
    /// `pretrain` or `finetune`, e.g. `--from runs/pretrain-microgrid-cpu-maps-microgrid-seed0`.
    #[arg(long)]
    from: PathBuf,
    /// The task whose frames it sees (default: the run's own), e.g.
    /// `--task microgrid+exterior-noisy-color-swap`.
    #[arg(long)]
    task: Option<String>,
    /// The PNG to write, e.g. `--out reconstruction.png`.
    #[arg(long)]
    out: PathBuf,
    /// Frames in the figure, e.g. `--steps 16`.
    #[arg(long, default_value_t = 12)]
    steps: usize,
    /// Frames the open-loop row observes before it imagines the rest, e.g. `--context 3`.
    #[arg(long, default_value_t = 4)]
    context: usize,
    /// Seed of the episode (its layout and the agent's action samples; default: the run's
    /// seed), e.g. `--seed 7`.
    #[arg(long)]
    seed: Option<u64>,
    /// Pixels per frame pixel in the PNG, e.g. `--scale 4`.
    #[arg(long, default_value_t = 3)]
    scale: usize,
}

/// Runs `maps reconstruct …`.
pub fn run(args: ReconstructArgs) -> anyhow::Result<()> {
    let (config, _) = RunDir::read_config(&args.from).map_err(experiment_error)?;
    let checkpoint = readable_checkpoint(&args.from)?;
    let state: LoopState = read_state(&checkpoint).map_err(experiment_error)?;
    let task = args.task.clone().unwrap_or_else(|| config.env.task.clone());
    let (obs_space, action_space) = spaces_of(&config, &task)?;
    if obs_space.kind.name() != state.obs_kind
        || obs_space.shape != state.obs_shape
        || action_space.n != state.actions
    {
        return Err(UsageError::new(
            format!(
                "the world model of {} reads {} observations {:?} and {} actions; `{task}` has {} {:?} and {}",
                args.from.display(),
                state.obs_kind,
                state.obs_shape,
                state.actions,
                obs_space.kind.name(),
                obs_space.shape,
                action_space.n
            ),
            "reconstruct frames of a task with the run's observations and actions",
        )
        .into());
    }
    let (mut agent, _) = build_agent(&config, obs_space, action_space)?;
    let dir = agent_dir(&checkpoint);
    agent
        .load(&dir)
        .with_context(|| format!("cannot load the agent from {}", dir.display()))?;

    // One episode of the task (restarting if it ends), the agent's sampled actions.
    let seed = args.seed.unwrap_or(config.seed);
    let steps = args.steps.max(2);
    let mut env = make_env(
        &config.env,
        &task,
        derive_seed(seed, purpose::RECONSTRUCT_ENV, 0),
    )?;
    let mut obs = env.reset(Some(derive_seed(seed, purpose::RECONSTRUCT_EPISODE, 0)))?;
    let mut batch = SequenceBatch::empty(obs.kind, obs.shape, steps);
    batch.batch = 1;
    batch.task = vec![0];
    let mut frames = Vec::with_capacity(steps);
    let mut first = true;
    let mut action = 0;
    let mut reward = 0.0;
    let mut terminal = false;
    for t in 0..steps {
        batch.obs.extend_from_slice(&obs.data);
        batch.action.push(if first { 0 } else { action as u32 });
        batch.reward.push(reward);
        batch.is_first.push(first);
        batch.is_terminal.push(terminal);
        batch.is_last.push(false);
        frames.push(obs.clone());
        if t + 1 == steps {
            break;
        }
        action = agent.act(ActMode::Train, std::slice::from_ref(&obs), &[first])[0];
        let step = env.step(action)?;
        (reward, terminal, first) = (step.reward as f32, step.terminated, false);
        obs = if step.done() {
            first = true;
            (reward, terminal) = (0.0, false);
            env.reset(None)?
        } else {
            step.obs
        };
    }
    let rec = agent.reconstruct(&batch, args.context);

    let n = batch.obs_len();
    let as_obs = |bytes: &[u8]| Observation::new(batch.obs_kind, batch.obs_shape, bytes.to_vec());
    let posterior: Vec<Observation> = rec.posterior.chunks(n).map(as_obs).collect();
    let open_loop: Vec<Observation> = rec.open_loop.chunks(n).map(as_obs).collect();
    let mse = |pred: &[Observation]| -> f64 {
        let mut sum = 0.0;
        for (a, b) in frames.iter().zip(pred) {
            for (&x, &y) in a.data.iter().zip(&b.data) {
                sum += (f64::from(x) - f64::from(y)).powi(2);
            }
        }
        sum / (frames.len() * n) as f64
    };
    let (mse_post, mse_open) = (mse(&posterior), mse(&open_loop[rec.context..]));

    let mut painter = Painter::new();
    let mut picture = |o: &Observation| upscale(&display(o, &mut painter), args.scale.max(1));
    let truth: Vec<Observation> = frames.iter().map(&mut picture).collect();
    let post_pics: Vec<Observation> = posterior.iter().map(&mut picture).collect();
    let open_pics: Vec<Observation> = open_loop.iter().map(&mut picture).collect();
    let scale = args.scale.max(1);
    let diff = |pred: &[Observation], pics: &[Observation]| -> Vec<Observation> {
        match batch.obs_kind {
            ObsKind::Symbolic => frames
                .iter()
                .zip(pred)
                .map(|(a, b)| upscale(&cell_difference(a, b), scale))
                .collect(),
            ObsKind::Rgb | ObsKind::Gray => difference(&truth, pics),
        }
    };
    let diff_name = match batch.obs_kind {
        ObsKind::Symbolic => "cells that differ",
        ObsKind::Rgb | ObsKind::Gray => "|difference|",
    };
    let rows = vec![
        row(format!("observation ({task})"), truth.clone()),
        row("reconstruction".into(), post_pics.clone()),
        row(diff_name.into(), diff(&posterior, &post_pics)),
        row(
            format!("open loop ({} observed)", rec.context),
            open_pics.clone(),
        ),
        row(diff_name.into(), diff(&open_loop, &open_pics)),
    ];
    let names: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    write_png(&args.out, &labelled(&mosaic(&rows, 2), &names, &names, 2))?;
    eprintln!(
        "wrote {}: {} frames of {task} through the world model of {} (its step {})",
        args.out.display(),
        steps,
        args.from.display(),
        state.step
    );
    println!(
        "{}",
        json!({
            "task": task,
            "frames": steps,
            "context": rec.context,
            "posterior_mse": mse_post,
            "open_loop_mse": mse_open,
            "out": args.out.display().to_string(),
        })
    );
    Ok(())
}

fn row(name: String, frames: Vec<Observation>) -> GalleryRow {
    GalleryRow { name, frames }
}

/// Where two symbolic views differ, as a picture of their cells (8 pixels each, like
/// [`display`]): black where all three codes agree, red in proportion to how many differ.
fn cell_difference(a: &Observation, b: &Observation) -> Observation {
    const TILE: usize = 8;
    let [w, h, _] = a.shape;
    let mut data = vec![0u8; h * TILE * w * TILE * 3];
    for y in 0..h {
        for x in 0..w {
            let i = (x * h + y) * 3;
            let differ = (0..3).filter(|c| a.data[i + c] != b.data[i + c]).count() as u32;
            let color = [255 * differ / 3, 60 * differ / 3, 60 * differ / 3].map(|v| v as u8);
            for py in y * TILE..(y + 1) * TILE {
                for px in x * TILE..(x + 1) * TILE {
                    let at = (py * w * TILE + px) * 3;
                    data[at..at + 3].copy_from_slice(&color);
                }
            }
        }
    }
    Observation::new(ObsKind::Rgb, [h * TILE, w * TILE, 3], data)
}

/// Per-pixel absolute differences of two rows of pictures.
fn difference(a: &[Observation], b: &[Observation]) -> Vec<Observation> {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let data = x
                .data
                .iter()
                .zip(&y.data)
                .map(|(&p, &q)| p.abs_diff(q))
                .collect();
            Observation::new(ObsKind::Rgb, x.shape, data)
        })
        .collect()
}
