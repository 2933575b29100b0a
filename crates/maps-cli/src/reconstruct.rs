//! `maps reconstruct`: the zero-shot reconstruction figure (thesis Appendix A.3). The world
//! models of one or more runs watch the same episodes of a task (often one they never saw).
//! The figure draws the first episode frame by frame: the observation once, then for each run
//! the decoder's reconstruction from the posterior and its difference, and (unless
//! `--no-open-loop`) the open-loop prediction (the first frames observed, the rest imagined
//! from the recorded actions) and its difference. The mean squared errors over all episodes
//! (mean ± sd per run) go to stdout as JSON and into the row labels.
//!
//! The episodes' actions are drawn uniformly at random from a generator seeded by `--seed`
//! (default: the first run's seed), never by a run's actor, so every run sees the same frames
//! and actions whatever the runs are.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use maps_agent::agent::Dreamer;
use maps_augment::gallery::{mosaic, GalleryRow};
use maps_augment::picture::{difference_of, display, upscale};
use maps_augment::sprites::Painter;
use maps_env::seed::{derive_seed, purpose, Rng};
use maps_env::{Env, ObsKind, Observation};
use maps_eval::stats::MeanSd;
use maps_experiment::reconstruction::Reconstruction;
use maps_experiment::transfer::{Reader, Spaces};
use maps_experiment::{Agent, Source};
use maps_replay::SequenceBatch;
use serde_json::json;

use crate::png_out::{labelled, write_png};
use crate::runner::{build_agent, open_source};
use crate::tasks::make_env;
use crate::usage::UsageError;

#[derive(Args)]
pub struct ReconstructArgs {
    /// A run whose world model reconstructs (its last checkpoint), written by `maps train`,
    /// `pretrain` or `finetune`; repeat to compare runs row by row, e.g.
    /// `--from runs/pre-maps --from runs/pre-naive`.
    #[arg(long, required = true)]
    from: Vec<PathBuf>,
    /// The name of each `--from` run in the figure and the JSON, in the same order (give one
    /// per run or none; default: the run's config `label`, else its directory name), e.g.
    /// `--label maps --label naive`.
    #[arg(long)]
    label: Vec<String>,
    /// The task whose frames they see (default: the first run's own), e.g.
    /// `--task microgrid+exterior-noisy-color-swap`.
    #[arg(long)]
    task: Option<String>,
    /// The PNG to write, e.g. `--out reconstruction.png`.
    #[arg(long)]
    out: PathBuf,
    /// Frames per episode (the figure's columns), e.g. `--steps 16`.
    #[arg(long, default_value_t = 12)]
    steps: usize,
    /// Frames the open loop observes before it imagines the rest (1 to steps − 1), e.g.
    /// `--context 3`.
    #[arg(long, default_value_t = 4)]
    context: usize,
    /// Episodes the MSEs are averaged over (the figure draws the first), e.g. `--episodes 20`.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the episodes (their layouts and the random actions; default: the first run's
    /// seed), e.g. `--seed 7`.
    #[arg(long)]
    seed: Option<u64>,
    /// Pixels per frame pixel in the PNG, e.g. `--scale 4`.
    #[arg(long, default_value_t = 3)]
    scale: usize,
    /// Leave the open-loop rows out of the figure (their MSEs are still reported), e.g.
    /// `--no-open-loop`.
    #[arg(long)]
    no_open_loop: bool,
}

/// Runs `maps reconstruct …`.
pub fn run(args: ReconstructArgs) -> anyhow::Result<()> {
    let done = reconstruct(&args)?;
    for name in &done.rows {
        eprintln!("  {name}");
    }
    println!("{}", done.json);
    Ok(())
}

/// What one call made: the JSON it prints and the figure's row names, top to bottom.
#[derive(Debug)]
struct Done {
    json: serde_json::Value,
    rows: Vec<String>,
}

/// One `--from` run, read but not yet loaded, and its name in the figure and the JSON.
struct Run {
    source: Source,
    label: String,
}

fn reconstruct(args: &ReconstructArgs) -> anyhow::Result<Done> {
    check_args(args)?;
    let runs = read_runs(args)?;

    // The episodes come from the first run's environment settings and seed; every run's
    // world model must read the task's observations and actions.
    let first = &runs[0].source.config;
    let task = args.task.clone().unwrap_or_else(|| first.env.task.clone());
    let seed = args.seed.unwrap_or(first.seed);
    let mut env = make_env(
        &first.env,
        &task,
        derive_seed(seed, purpose::RECONSTRUCT_ENV, 0),
    )?;
    let spaces = Spaces::of_task(&env.observation_space(), &env.action_space());
    for run in &runs {
        let reader = Reader::Reconstruct { label: &run.label };
        run.source.check_spaces(&task, &spaces, reader)?;
    }
    let clips = (0..args.episodes)
        .map(|i| record(env.as_mut(), seed, i, args.steps))
        .collect::<anyhow::Result<Vec<_>>>()?;

    let mut scored = Vec::with_capacity(runs.len());
    for run in &runs {
        let agent = load_agent(&run.source, env.as_ref())?;
        scored.push(score(agent.as_ref(), &clips, args.context));
    }

    let rows = figure_rows(
        &task,
        &clips[0],
        &runs,
        &scored,
        !args.no_open_loop,
        args.scale.max(1),
    );
    let names: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    write_png(&args.out, &labelled(&mosaic(&rows, 2), &names, &names, 2))?;
    eprintln!(
        "wrote {}: episode 1 of {} ({} frames of {task}) through the world models of {}",
        args.out.display(),
        args.episodes,
        args.steps,
        runs.iter()
            .map(|r| format!("{} (step {})", r.label, r.source.state.step))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(Done {
        json: summary_json(args, &task, seed, &runs, &scored),
        rows: rows.into_iter().map(|r| r.name).collect(),
    })
}

/// Usage errors of the flags alone: a context that leaves no frame to imagine, no episodes,
/// labels that do not pair with the runs.
fn check_args(args: &ReconstructArgs) -> Result<(), UsageError> {
    if args.steps < 2 || args.context == 0 || args.context >= args.steps {
        return Err(UsageError::new(
            format!(
                "--steps {} with --context {} leaves no frame to imagine",
                args.steps, args.context
            ),
            "give --context at least 1 and less than --steps (default 4 of 12)",
        ));
    }
    if args.episodes == 0 {
        return Err(UsageError::new("--episodes 0", "give at least one episode"));
    }
    if !args.label.is_empty() && args.label.len() != args.from.len() {
        return Err(UsageError::new(
            format!(
                "{} --label for {} --from",
                args.label.len(),
                args.from.len()
            ),
            "give one --label per --from, in the same order, or none",
        ));
    }
    Ok(())
}

/// Reads every `--from` run; two runs with one label are refused.
fn read_runs(args: &ReconstructArgs) -> anyhow::Result<Vec<Run>> {
    let runs = args
        .from
        .iter()
        .enumerate()
        .map(|(i, dir)| read_run(dir, args.label.get(i)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for (i, a) in runs.iter().enumerate() {
        if let Some(b) = runs[..i].iter().find(|b| b.label == a.label) {
            return Err(UsageError::new(
                format!(
                    "{} and {} are both labelled `{}`",
                    b.source.dir.display(),
                    a.source.dir.display(),
                    a.label
                ),
                "name each run with --label, in the order of --from",
            )
            .into());
        }
    }
    Ok(runs)
}

/// What the command prints on stdout: the episodes' settings and each run's MSEs.
fn summary_json(
    args: &ReconstructArgs,
    task: &str,
    seed: u64,
    runs: &[Run],
    scored: &[Scored],
) -> serde_json::Value {
    let runs: Vec<serde_json::Value> = runs
        .iter()
        .zip(scored)
        .map(|(run, r)| {
            json!({
                "label": run.label,
                "from": run.source.dir.display().to_string(),
                "step": run.source.state.step,
                "posterior_mse": mse_json(&r.posterior),
                "open_loop_mse": mse_json(&r.open_loop),
            })
        })
        .collect();
    json!({
        "task": task,
        "frames": args.steps,
        "context": args.context,
        "episodes": args.episodes,
        "seed": seed,
        "actions": "uniform random",
        "runs": runs,
        "out": args.out.display().to_string(),
    })
}

/// Reads a run's config and checkpoint state; its label is `label`, else its config's, else
/// its directory's name.
fn read_run(dir: &Path, label: Option<&String>) -> anyhow::Result<Run> {
    let source = open_source(dir)?;
    let label = match label {
        Some(l) => l.clone(),
        None if !source.config.label.is_empty() => source.config.label.clone(),
        None => dir_name(dir),
    };
    Ok(Run { source, label })
}

fn dir_name(dir: &Path) -> String {
    let named = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    named(dir)
        .or_else(|| dir.canonicalize().ok().as_deref().and_then(named))
        .unwrap_or_else(|| dir.display().to_string())
}

/// The run's agent, built as the run built it (its frozen components included) and loaded
/// from its checkpoint.
fn load_agent(source: &Source, env: &dyn Env) -> anyhow::Result<Box<Dreamer>> {
    let (obs, actions) = (env.observation_space(), env.action_space());
    let (mut agent, _) = build_agent(&source.config, obs, actions)?;
    let dir = source.agent_dir();
    agent
        .load(&dir)
        .with_context(|| format!("cannot load the agent from {}", dir.display()))?;
    Ok(agent)
}

/// The frames of one episode as the world model reads them.
struct Clip {
    batch: SequenceBatch,
    frames: Vec<Observation>,
}

/// Episode `index`: `steps` frames from a reset seeded by (`seed`, episode purpose, `index`)
/// with uniformly random actions from (`seed`, [`purpose::RECONSTRUCT_ACTION`], `index`); where the
/// episode ends early the environment resets and the frames go on (`is_first` marks it).
/// A seeded reset reseeds the environment and its augmentations completely, so episode `i`
/// is the same whatever episodes came before it.
fn record(env: &mut dyn Env, seed: u64, index: usize, steps: usize) -> anyhow::Result<Clip> {
    let n_actions = env.action_space().n;
    let mut rng = Rng::derive(seed, purpose::RECONSTRUCT_ACTION, index as u64);
    let mut obs = env.reset(Some(derive_seed(
        seed,
        purpose::RECONSTRUCT_EPISODE,
        index as u64,
    )))?;
    let mut batch = SequenceBatch::empty(obs.kind, obs.shape, steps);
    batch.batch = 1;
    batch.task = vec![0];
    let mut frames = Vec::with_capacity(steps);
    let (mut first, mut action, mut reward, mut terminal) = (true, 0, 0.0, false);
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
        action = rng.index(n_actions);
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
    Ok(Clip { batch, frames })
}

/// What reconstructs a sequence: the DreamerV2 agent, or a fake in tests.
trait Reconstructs {
    fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Reconstruction;
}

impl Reconstructs for Dreamer {
    fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Reconstruction {
        let mut one = Agent::reconstruct(self, batch, context).expect("DreamerV2 reconstructs");
        one.swap_remove(0)
    }
}

/// One run's reconstructions: the first episode's (for the figure) and its MSEs over all
/// (mean and sample standard deviation over the episodes, with each episode's).
struct Scored {
    first: Reconstruction,
    posterior: MeanSd,
    open_loop: MeanSd,
}

/// Reconstructs every clip and summarises the MSEs
/// ([`maps_experiment::reconstruction::ReconstructionMse`]).
fn score(model: &dyn Reconstructs, clips: &[Clip], context: usize) -> Scored {
    let mut first = None;
    let (mut posterior, mut open_loop) = (Vec::new(), Vec::new());
    for clip in clips {
        let rec = model.reconstruct(&clip.batch, context);
        let mse = rec.mse(&clip.batch.obs, clip.batch.obs_len());
        posterior.push(mse.posterior);
        open_loop.push(
            mse.open_loop
                .expect("context < steps leaves imagined frames"),
        );
        first.get_or_insert(rec);
    }
    Scored {
        first: first.expect("at least one episode"),
        posterior: MeanSd::of(posterior),
        open_loop: MeanSd::of(open_loop),
    }
}

/// An MSE over episodes as the JSON shows it.
fn mse_json(mse: &MeanSd) -> serde_json::Value {
    json!({"mean": mse.mean, "sd": mse.sd, "per_episode": mse.values})
}

/// `MSE 0.225 ± 0.031 (10 episodes)`, as a row label shows it.
fn mse_text(mse: &MeanSd) -> String {
    format!("MSE {}", mse.text("episode"))
}

/// The figure's rows for the first episode: the observation, then per run its reconstruction
/// and difference and, with `open_loop`, its open-loop prediction and difference.
fn figure_rows(
    task: &str,
    clip: &Clip,
    runs: &[Run],
    scored: &[Scored],
    open_loop: bool,
    scale: usize,
) -> Vec<GalleryRow> {
    let batch = &clip.batch;
    let n = batch.obs_len();
    let as_obs = |bytes: &[u8]| Observation::new(batch.obs_kind, batch.obs_shape, bytes.to_vec());
    let mut painter = Painter::new();
    let mut picture = |o: &Observation| upscale(&display(o, &mut painter), scale);
    let truth: Vec<Observation> = clip.frames.iter().map(&mut picture).collect();
    let diff = |pred: &[Observation], pics: &[Observation]| -> Vec<Observation> {
        (clip.frames.iter().zip(pred))
            .zip(truth.iter().zip(pics))
            .map(|((a, b), (pa, pb))| match batch.obs_kind {
                // A cell picture is drawn at the frame's scale; pictures are scaled already.
                ObsKind::Symbolic => upscale(&difference_of(a, b, pa, pb), scale),
                ObsKind::Rgb | ObsKind::Gray => difference_of(a, b, pa, pb),
            })
            .collect()
    };
    let diff_name = match batch.obs_kind {
        ObsKind::Symbolic => "cells that differ",
        ObsKind::Rgb | ObsKind::Gray => "|difference|",
    };
    let mut rows = vec![row(format!("observation ({task})"), truth.clone())];
    for (run, scored) in runs.iter().zip(scored) {
        let label = &run.label;
        let rec = &scored.first;
        let posterior: Vec<Observation> = rec.posterior.chunks(n).map(as_obs).collect();
        let pics: Vec<Observation> = posterior.iter().map(&mut picture).collect();
        rows.push(row(
            format!("{label}: reconstruction, {}", mse_text(&scored.posterior)),
            pics.clone(),
        ));
        rows.push(row(
            format!("{label}: {diff_name}"),
            diff(&posterior, &pics),
        ));
        if open_loop {
            let imagined: Vec<Observation> = rec.open_loop.chunks(n).map(as_obs).collect();
            let pics: Vec<Observation> = imagined.iter().map(&mut picture).collect();
            rows.push(row(
                format!(
                    "{label}: open loop ({} observed), {}",
                    rec.context,
                    mse_text(&scored.open_loop)
                ),
                pics.clone(),
            ));
            rows.push(row(format!("{label}: {diff_name}"), diff(&imagined, &pics)));
        }
    }
    rows
}

fn row(name: String, frames: Vec<Observation>) -> GalleryRow {
    GalleryRow { name, frames }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::test_support::parse;

    /// A fake world model that is off by `k` in every byte of the `k`-th sequence it sees
    /// (from 1) and by `2k` in every imagined frame of its open loop.
    struct Shift {
        calls: Cell<u8>,
    }

    impl Reconstructs for Shift {
        fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Reconstruction {
            let k = self.calls.get() + 1;
            self.calls.set(k);
            let from = context * batch.obs_len();
            Reconstruction {
                posterior: batch.obs.iter().map(|&b| b + k).collect(),
                open_loop: (batch.obs.iter().enumerate())
                    .map(|(i, &b)| if i < from { b + k } else { b + 2 * k })
                    .collect(),
                context,
            }
        }
    }

    fn microgrid() -> Box<dyn Env> {
        let (config, _) = maps_config::resolve(&[], &[]).unwrap();
        make_env(&config.env, "microgrid", 11).unwrap()
    }

    /// Two episodes through the fake: posterior MSEs 1 and 4 (mean 2.5, sd √4.5), open-loop
    /// MSEs over the imagined frames only 4 and 16 (mean 10, sd √72). Episode 1 is the same
    /// whether episode 0 was recorded before it or not, and differs from episode 0.
    #[test]
    fn mse_mean_and_sd_over_two_episodes_of_a_fake_model() {
        let mut env = microgrid();
        let clips: Vec<Clip> = (0..2)
            .map(|i| record(env.as_mut(), 5, i, 6).unwrap())
            .collect();
        assert_eq!(clips[0].batch.obs.len(), 6 * 7 * 7 * 3);
        let alone = record(microgrid().as_mut(), 5, 1, 6).unwrap();
        assert_eq!(alone.batch.obs, clips[1].batch.obs);
        assert_eq!(alone.batch.action, clips[1].batch.action);
        assert_ne!(clips[0].batch.obs, clips[1].batch.obs);

        let scored = score(
            &Shift {
                calls: Cell::new(0),
            },
            &clips,
            2,
        );
        assert_eq!(scored.posterior.values, vec![1.0, 4.0]);
        assert_eq!(scored.posterior.mean, 2.5);
        assert!((scored.posterior.sd.unwrap() - 4.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(scored.open_loop.values, vec![4.0, 16.0]);
        assert_eq!(scored.open_loop.mean, 10.0);
        assert!((scored.open_loop.sd.unwrap() - 72f64.sqrt()).abs() < 1e-12);
        assert_eq!(scored.first.posterior[0], clips[0].batch.obs[0] + 1);
        assert_eq!(
            mse_text(&scored.posterior),
            "MSE 2.500 ± 2.121 (2 episodes)"
        );
        assert_eq!(mse_text(&scored.open_loop), "MSE 10.0 ± 8.5 (2 episodes)");
        assert_eq!(
            mse_json(&MeanSd::of(vec![0.25])),
            json!({"mean": 0.25, "sd": null, "per_episode": [0.25]})
        );
    }

    fn png_height(path: &Path) -> usize {
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        decoder.read_info().unwrap().info().height as usize
    }

    fn train(dir: &Path, extra: &[&str]) {
        let mut args = vec![
            "--steps",
            "110",
            "--set",
            "train.eval_every=0",
            "--run-dir",
            dir.to_str().unwrap(),
        ];
        args.extend(extra);
        crate::train::run(parse(&args)).unwrap();
    }

    /// Two tiny runs in one figure: the observation row once, then four rows per run, labelled
    /// by `--label`-less defaults (the config's label, else the directory's name), with the
    /// mean ± sd of two episodes; each run's MSEs do not depend on the other run being there.
    /// A run of another observation space is refused by name.
    #[test]
    fn two_runs_one_figure_and_mismatched_spaces_refused() {
        let root = std::env::temp_dir().join(format!("maps-cli-recon-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
        train(&a, &["--preset", "microgrid,tiny", "--label", "alpha"]);
        train(&b, &["--preset", "microgrid,tiny", "--seed", "1"]);
        let png = root.join("fig/recon.png");
        let out = png.to_str().unwrap();
        let (a_s, b_s) = (a.to_str().unwrap(), b.to_str().unwrap());
        let common = [
            "--out",
            out,
            "--steps",
            "4",
            "--context",
            "2",
            "--episodes",
            "2",
            "--scale",
            "1",
        ];
        let call = |extra: &[&str]| {
            let mut args = extra.to_vec();
            args.extend(common);
            reconstruct(&parse::<ReconstructArgs>(&args))
        };

        let done = call(&["--from", a_s, "--from", b_s]).unwrap();
        let runs = done.json["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0]["label"], "alpha");
        assert_eq!(runs[1]["label"], "b");
        assert_eq!(done.json["episodes"], 2);
        assert_eq!(done.json["task"], "microgrid");
        let summary = |run: &serde_json::Value, key: &str| -> MeanSd {
            let values: Vec<f64> = run[key]["per_episode"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(values.len(), 2);
            let s = MeanSd::of(values);
            assert!((run[key]["mean"].as_f64().unwrap() - s.mean).abs() < 1e-12);
            assert!((run[key]["sd"].as_f64().unwrap() - s.sd.unwrap()).abs() < 1e-12);
            assert!(
                s.mean > 0.0,
                "an untrained model reconstructs nothing exactly"
            );
            s
        };
        let mut expected = vec!["observation (microgrid)".to_string()];
        for (run, label) in runs.iter().zip(["alpha", "b"]) {
            let (post, open) = (summary(run, "posterior_mse"), summary(run, "open_loop_mse"));
            expected.extend([
                format!("{label}: reconstruction, {}", mse_text(&post)),
                format!("{label}: cells that differ"),
                format!("{label}: open loop (2 observed), {}", mse_text(&open)),
                format!("{label}: cells that differ"),
            ]);
        }
        assert_eq!(done.rows, expected);
        assert!(done.rows[1].ends_with("(2 episodes)"), "{}", done.rows[1]);
        // 9 rows of 7 cells × 8 pixels, 2-pixel gaps.
        assert_eq!(png_height(&png), 2 + 9 * (7 * 8 + 2));

        // Run a alone sees the same episodes: the same MSEs.
        let alone = call(&["--from", a_s]).unwrap();
        assert_eq!(alone.json["runs"][0], runs[0]);
        assert_eq!(alone.rows.len(), 5);

        // Without the open loop: two rows per run; labels as given.
        let short = call(&[
            "--from",
            a_s,
            "--from",
            b_s,
            "--label",
            "maps",
            "--label",
            "naive",
            "--no-open-loop",
        ])
        .unwrap();
        assert_eq!(short.rows.len(), 5);
        assert!(short.rows[3].starts_with("naive: reconstruction, MSE "));
        assert_eq!(
            short.json["runs"][1]["posterior_mse"],
            runs[1]["posterior_mse"]
        );
        assert_eq!(png_height(&png), 2 + 5 * (7 * 8 + 2));

        let usage = |e: anyhow::Error| -> String {
            crate::usage::usage_text(&e).unwrap_or_else(|| panic!("not a usage error: {e}"))
        };
        let e = usage(call(&["--from", a_s, "--from", b_s, "--label", "x"]).unwrap_err());
        assert!(e.contains("1 --label for 2 --from"), "{e}");
        let e = usage(
            call(&["--from", a_s, "--from", b_s, "--label", "x", "--label", "x"]).unwrap_err(),
        );
        assert!(e.contains("are both labelled `x`"), "{e}");

        // A MacroGrid run (RGB 64×64) among MicroGrid runs: the error names it and both spaces.
        train(&c, &["--preset", "macrogrid,tiny"]);
        let e = usage(call(&["--from", a_s, "--from", c.to_str().unwrap()]).unwrap_err());
        assert!(
            e.contains(&format!(
                "the world model of {} (`c`) reads rgb observations [64, 64, 3] and 7 actions; \
                 `microgrid` has symbolic [7, 7, 3] and 7",
                c.display()
            )),
            "{e}"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
