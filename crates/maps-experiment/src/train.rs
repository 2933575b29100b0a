//! `maps train`: DreamerV2 on one task. A random prefill, then the agent acts, every
//! `train_every` steps `train_steps` updates, evaluations, metric lines, open-loop images and
//! checkpoints on named clocks. Re-running it on the same run directory resumes from the last checkpoint and
//! continues exactly as an uninterrupted run would (same episodes, same batches, same files).
//! Fine-tuning (`maps finetune`) is this loop with an agent that starts from transferred
//! components.

use maps_config::Config;

use crate::agent::{Agent, UpdateKind};
use crate::batches::Batches;
use crate::clock::Every;
use crate::error::ExperimentError;
use crate::pool::EnvFactory;
use crate::run_dir::RunDir;
use crate::session::{Hooks, Phase, Policy, Session, SessionSpec, Summary, Unit};
use crate::state::Clocks;

/// Trains `agent` on `config.env.task` in the run directory `run`, resuming from its last
/// checkpoint if it has one. Returns when `config.train.steps` agent steps are done (or when
/// [`Hooks::stop`] is set), after a final evaluation and checkpoint.
///
/// `envs` builds the environments: a pool of `train.envs` for training, stepped together, and
/// a pool of one for evaluation. Any `Fn(task, seed) -> Result<Box<dyn Env>, E>` with a
/// library error `E` ([`maps_error::Diagnostic`]) will do.
pub fn train<'a>(
    config: &'a Config,
    run: &'a RunDir,
    agent: &'a mut dyn Agent,
    envs: &dyn EnvFactory,
    hooks: Hooks<'a>,
) -> Result<Summary, ExperimentError> {
    let t = &config.train;
    let spec = SessionSpec {
        phase: "train",
        tasks: vec![config.env.task.clone()],
        aux: false,
        clocks: Clocks {
            // Updates keep their rate when steps advance by several at once (catch up).
            train: Every::new(t.train_every, t.prefill + t.train_every, true),
            eval: Every::new(t.eval_every, 0, false),
            log: Every::new(t.log_every, t.log_every, false),
            save: Every::new(t.save_every, t.save_every, false),
            video: Some(Every::new(t.video_every, t.video_every, false)),
        },
        total: t.steps,
        unit: Unit::Steps,
    };
    let mut s = Session::open(config, run, agent, envs, spec, hooks)?;
    let mut batches = Batches::Replay { seed: config.seed };

    while s.step() < t.steps {
        // The greedy policy at step 0 and every `eval_every` steps.
        s.maybe_evaluate(s.step())?;

        // Act: uniformly random during the prefill, then the agent's sampled policy.
        let prefill = s.step() < t.prefill;
        s.collect(if prefill {
            Policy::Random
        } else {
            Policy::Agent
        })?;

        // Train: `prefill_updates` updates when the prefill is done, then `train_steps`
        // updates every `train_every` steps.
        if s.step() >= t.prefill {
            let updates = if s.prefill_updates_due() {
                t.prefill_updates
            } else if s.train_due() {
                t.train_steps
            } else {
                0
            };
            for _ in 0..updates {
                s.update(&mut batches, UpdateKind::Full)?;
            }
        }

        // What the world model makes of a few replay sequences, for TensorBoard.
        s.maybe_open_loop_image(s.step())?;

        let phase = if prefill {
            Phase::Prefill
        } else {
            Phase::Train
        };
        if s.tick(s.step(), phase)? {
            return Ok(s.stopped());
        }
    }
    let at = s.step();
    s.finish(at, t.eval_every > 0)
}
