//! `maps pretrain`: pre-training a world model for transfer (spec §5, §7; thesis Algorithm
//! 4.1). A random-policy prefill of every pre-training task into one replay (each sequence
//! knows its task), then `pretrain.updates` updates on batches from it:
//!
//! - `maps`: each sequence gets one augmentation drawn from the task's set (the identity
//!   included), mixed across the batch;
//! - `naive`: the same tasks, no augmentation;
//! - `reptile`: first-order Reptile — pick a (task, augmentation) pair, remember θ, take
//!   `inner_steps` updates on batches of that pair only, then θ ← θ + ε(θ' − θ) with ε
//!   annealed linearly; the same number of updates as the other methods.
//!
//! The world model alone trains unless `pretrain.behavior` is set; with `collect = "online"`
//! the agent keeps collecting `train.train_every` steps (all tasks together) before each
//! update. Re-running the command resumes exactly, like `maps train`.

use maps_augment::{
    AugId, AugmentParams, AugmentationSet, MapsBatchBuilder, Plan, Target, TaskInfo,
};
use maps_config::{Config, PretrainCollect, PretrainMethod};
use maps_env::grid_aux::GridAux;
use maps_env::seed::purpose;
use maps_replay::Rng;

use crate::agent::{Agent, UpdateKind};
use crate::batches::Batches;
use crate::clock::Every;
use crate::error::ExperimentError;
use crate::pool::{EnvFactory, EnvPool};
use crate::run_dir::RunDir;
use crate::session::{Hooks, Phase, Policy, Session, SessionSpec, Summary, Unit};
use crate::state::Clocks;

/// Pre-trains `agent` on `config.pretrain.tasks` in the run directory `run`, resuming from its
/// last checkpoint if it has one (see the module docs). Returns after `pretrain.updates`
/// updates (or when [`Hooks::stop`] is set), with a final checkpoint.
pub fn pretrain<'a>(
    config: &'a Config,
    run: &'a RunDir,
    agent: &'a mut dyn Agent,
    envs: &dyn EnvFactory,
    hooks: Hooks<'a>,
) -> Result<Summary, ExperimentError> {
    let (t, p) = (&config.train, &config.pretrain);
    let spec = SessionSpec {
        phase: "pretrain",
        tasks: p.tasks.clone(),
        aux: p.method != PretrainMethod::Naive,
        clocks: Clocks {
            train: Every::new(0, 0, false),
            eval: Every::new(p.eval_every, 0, false),
            log: Every::new(p.log_every, p.log_every, false),
            save: Every::new(p.save_every, p.save_every, false),
            video: None,
        },
        total: p.updates,
        unit: Unit::Updates,
    };
    let mut s = Session::open(config, run, agent, envs, spec, hooks)?;
    let mut batches = Batches::Augmented {
        builder: Box::new(builder(config, &s)?),
        plan: Plan::Mixed,
    };
    let kind = if p.behavior {
        UpdateKind::Full
    } else {
        UpdateKind::WorldModel
    };

    let prefill = p.prefill * s.drivers().len() as u64;
    if run_prefill(&mut s, prefill)? {
        return Ok(s.stopped());
    }

    // Lines 7-14: the updates. Reptile groups them into outer steps of `inner_steps`.
    let inner = match p.method {
        PretrainMethod::Reptile => p.reptile.inner_steps,
        PretrainMethod::Maps | PretrainMethod::Naive => 1,
    };
    let reptile = p.method == PretrainMethod::Reptile;
    let outer_total = p.updates.div_ceil(inner);
    while s.updates() < p.updates {
        let at = s.updates();
        s.maybe_evaluate(at)?;
        if reptile {
            let Batches::Augmented { builder, plan } = &mut batches else {
                unreachable!("pre-training batches are augmented batches")
            };
            *plan = reptile_plan(config.seed, s.outer_steps(), builder);
            s.snapshot(kind);
        }
        for _ in 0..inner.min(p.updates - at) {
            if p.collect == PretrainCollect::Online {
                while s.step() < prefill + (s.updates() + 1) * t.train_every {
                    s.collect(Policy::Agent)?;
                }
            }
            if !s.update(&mut batches, kind)? {
                return Err(ExperimentError::NoSequences {
                    length: t.length,
                    prefill: p.prefill,
                    envs: t.envs,
                });
            }
        }
        if reptile {
            let r = &p.reptile;
            let epsilon =
                reptile_epsilon(s.outer_steps(), outer_total, r.epsilon_start, r.epsilon_end);
            s.outer_step(epsilon)?;
        }
        if s.tick(s.updates(), Phase::Pretrain)? {
            return Ok(s.stopped());
        }
    }
    let at = s.updates();
    s.finish(at, p.eval_every > 0)
}

/// Algorithm 4.1, lines 3-5: a random-policy prefill of every task (all tasks together,
/// `steps` in all), then a checkpoint so that it is never redone. True when a stop request
/// ended it (after writing a checkpoint).
fn run_prefill(s: &mut Session<'_>, steps: u64) -> Result<bool, ExperimentError> {
    while s.step() < steps {
        s.collect(Policy::Random)?;
        s.report(Phase::Prefill, false);
        if s.stop_requested() {
            s.stop()?;
            return Ok(true);
        }
    }
    if !s.prefill_saved() {
        let line = format!(
            "prefill done: {} random steps, {} in the replay",
            s.step(),
            s.replay().len()
        );
        s.save_prefill(&line)?;
    }
    Ok(false)
}

/// Reptile's step size at outer step `outer` of `total`: linear from `start` at the first to
/// `end` at the end of pre-training, `start + (end − start) · outer / total` (Nichol et al.'s
/// schedule, so the last outer step still moves by `(end − start) / total` above `end`).
pub fn reptile_epsilon(outer: u64, total: u64, start: f64, end: f64) -> f64 {
    let frac = outer as f64 / total.max(1) as f64;
    start + (end - start) * frac
}

/// The (task, augmentation) pair of Reptile's outer step `outer`: a task uniformly, then one
/// outcome of its augmentation set (the identity included, with the set's weights).
pub fn reptile_plan(seed: u64, outer: u64, builder: &MapsBatchBuilder) -> Plan {
    let mut rng = Rng::derive(seed, purpose::REPTILE_TASK, outer);
    let task = rng.index(builder.tasks()) as u16;
    let set = builder.set(task).expect("a task of the builder");
    let aug = set.draw(&mut rng).map(|a| {
        set.entries
            .iter()
            .position(|(e, _)| e.id == a.id)
            .expect("a drawn augmentation is in its set")
    });
    Plan::Fixed { task, aug }
}

/// The MAPS batch builder of the run's tasks: each task's augmentation set (none for naive
/// pre-training), with the hold-outs left out and the identity's weight scaled.
fn builder(config: &Config, s: &Session<'_>) -> Result<MapsBatchBuilder, ExperimentError> {
    let p = &config.pretrain;
    let params = AugmentParams::default();
    let holdout = p
        .holdout
        .iter()
        .map(|h| AugId::parse(h))
        .collect::<Result<Vec<_>, _>>()
        .map_err(ExperimentError::Augment)?;
    let mut infos = Vec::new();
    let mut sets = Vec::new();
    for (k, _) in s.drivers().iter().enumerate() {
        let info = task_info(s.pool(k));
        let set = match p.method {
            PretrainMethod::Naive => AugmentationSet::none(),
            PretrainMethod::Maps | PretrainMethod::Reptile => {
                let set = AugmentationSet::parse(&p.augment, &info, &params)
                    .map_err(ExperimentError::Augment)?
                    .holdout(&holdout);
                let w = set.identity_weight * p.identity_weight;
                set.with_identity_weight(w)
            }
        };
        infos.push(info);
        sets.push(set);
    }
    Ok(MapsBatchBuilder::new(infos, sets, config.seed))
}

/// What the augmentations need to know about a task, from its environments.
fn task_info(pool: &dyn EnvPool) -> TaskInfo {
    let space = pool.observation_space();
    let grid_aux = pool.aux(0).is_some_and(|a| GridAux::decode(&a).is_ok());
    TaskInfo {
        id: pool.id().to_string(),
        n_actions: pool.action_space().n,
        obs_shape: space.shape,
        target: Target {
            kind: space.kind,
            grid_aux,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epsilon_anneals_linearly_from_start_towards_end() {
        assert_eq!(reptile_epsilon(0, 4, 1.0, 0.0), 1.0);
        assert_eq!(reptile_epsilon(1, 4, 1.0, 0.0), 0.75);
        assert_eq!(reptile_epsilon(3, 4, 1.0, 0.0), 0.25);
        assert_eq!(reptile_epsilon(2, 4, 0.5, 0.1), 0.3);
        assert_eq!(reptile_epsilon(0, 0, 0.5, 0.1), 0.5);
    }
}
