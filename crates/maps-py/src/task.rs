//! Task ids as the CLI takes them — native ids (`microgrid`, `MiniGrid-DoorKey-8x8-v0`)
//! followed by any augmentations (`microgrid+hflip`, `macrogrid+sprite-set`) — made into
//! environments, with the CLI's observation modes.

use maps_augment::{wrap_task, AugmentParams, TaskError, TaskId, TaskInfo};
use maps_env::doorkey::GridObs;
use maps_env::registry::{self, EnvOptions};
use maps_env::{Env, ObservationSpace};

use crate::error::ApiError;

/// The observation modes, as the CLI's `--obs` names them.
pub const OBS_MODES: [&str; 4] = ["symbolic", "full", "rgb", "rgb-partial"];

/// Parses an observation mode: the agent's symbolic view (`ImgObsWrapper`), the fully observed
/// encoding (`FullyObsWrapper`), the full grid rendered (`RGBImgObsWrapper`) or the agent's
/// view rendered (`RGBImgPartialObsWrapper`).
pub fn parse_obs(name: &str) -> Result<GridObs, ApiError> {
    Ok(match name {
        "symbolic" => GridObs::Symbolic,
        "full" => GridObs::Full,
        "rgb" => GridObs::Rgb,
        "rgb-partial" => GridObs::RgbPartial,
        _ => {
            return Err(ApiError::UnknownObs {
                name: name.to_string(),
                suggestion: maps_env::suggest::closest(name, OBS_MODES),
                known: &OBS_MODES,
            })
        }
    })
}

/// Makes task `id`, seeded with `seed` (its first unseeded reset gives the layout of
/// `reset(seed=seed)`), with observation `obs` (`None`: the base id's own), wrapped in its
/// augmentations with their default parameters — as the CLI makes it.
pub fn make(id: &str, seed: u64, obs: Option<GridObs>) -> Result<Box<dyn Env>, ApiError> {
    if id.starts_with("gym:") {
        return Err(ApiError::GymTask {
            task: id.to_string(),
        });
    }
    let parsed = TaskId::parse(id).map_err(|error| TaskError::Augment {
        task: id.to_string(),
        error,
    })?;
    let options = EnvOptions {
        obs,
        ..Default::default()
    };
    let base = registry::make_with(&parsed.base, seed, options).map_err(TaskError::Base)?;
    Ok(wrap_task(id, base, seed, &AugmentParams::default())?)
}

/// What a task offers, learnt from one environment of it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TaskSpec {
    /// What the augmentations need to know (its `target` says whether it records grid aux).
    pub info: TaskInfo,
    pub observation_space: ObservationSpace,
    pub n_actions: usize,
    /// Bytes of the per-step grid record ([`Env::aux`]); 0 when the task has none.
    pub aux_len: usize,
}

impl TaskSpec {
    /// The spec of task `id` with observation `obs`.
    pub fn of(id: &str, obs: Option<GridObs>) -> Result<TaskSpec, ApiError> {
        let env = make(id, 0, obs)?;
        Ok(TaskSpec::of_env(env.as_ref()))
    }

    /// The spec of a task, from one of its environments.
    pub fn of_env(env: &dyn Env) -> TaskSpec {
        TaskSpec {
            info: TaskInfo::of_env(env),
            observation_space: env.observation_space(),
            n_actions: env.action_space().n,
            aux_len: env.aux().map_or(0, |a| a.len()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maps_env::ObsKind;

    #[test]
    fn every_native_id_and_augmented_id_is_made() {
        for id in registry::ids() {
            let spec = TaskSpec::of(id, None).unwrap();
            assert_eq!(spec.n_actions, 7, "{id}");
            assert!(spec.aux_len > 0, "{id}");
            for aug in maps_augment::augmented_ids(id).unwrap() {
                let mut env = make(&aug, 3, None).unwrap();
                assert_eq!(env.id(), aug);
                env.reset(None).unwrap();
            }
        }
    }

    #[test]
    fn observation_modes_are_the_clis() {
        let spec = |obs| {
            TaskSpec::of("microgrid", Some(obs))
                .unwrap()
                .observation_space
        };
        assert_eq!(spec(GridObs::Symbolic).shape, [7, 7, 3]);
        assert_eq!(spec(GridObs::Full).shape, [5, 5, 3]);
        assert_eq!(spec(GridObs::Rgb).shape, [40, 40, 3]);
        assert_eq!(spec(GridObs::Rgb).kind, ObsKind::Rgb);
        assert_eq!(spec(GridObs::RgbPartial).shape, [56, 56, 3]);
        let macro_ = TaskSpec::of("macrogrid+hflip", None).unwrap();
        assert_eq!(macro_.observation_space.shape, [64, 64, 3]);
        for name in OBS_MODES {
            assert!(parse_obs(name).is_ok());
        }
        let e = parse_obs("symbolc").unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown observation `symbolc`; did you mean `symbolic`?"
        );
    }

    #[test]
    fn gymnasium_tasks_are_refused_with_a_hint() {
        let e = make("gym:ALE/Pong-v5+invert", 0, None).err().unwrap();
        assert!(matches!(e, ApiError::GymTask { .. }));
        assert!(
            maps_error::Diagnostic::hint(&e)
                .unwrap()
                .contains("gymnasium.make(\"ALE/Pong-v5\")"),
            "{e}"
        );
    }

    #[test]
    fn augmentations_that_do_not_fit_are_refused() {
        let e = make("microgrid+invert", 0, None).err().unwrap();
        assert!(e.to_string().contains("cannot be applied"), "{e}");
    }
}
