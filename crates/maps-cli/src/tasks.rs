//! Task ids as every command takes them: a native id (`microgrid`), a Gymnasium id
//! (`gym:ALE/SpaceInvaders-v5`), either followed by augmentations (`microgrid+hflip`,
//! `gym:ALE/SpaceInvaders-v5+invert`), or a named task group (`atari-similar-multi`).
//!
//! Environments are built with the run's `[env]` settings (`[env.atari]` for `gym:` tasks).
//! Several environments of a plain `gym:` task form a pool of worker processes stepped
//! concurrently ([`maps_gym::VecEnv`]); everything else is stepped one by one in-process.

use maps_augment::{wrap_task, AugmentError, AugmentParams, TaskError, TaskId};
use maps_config::EnvConfig;
use maps_env::registry::RegistryError;
use maps_env::{Action, ActionSpace, Env, EnvError, Observation, ObservationSpace, Step};
use maps_error::{Diagnostic, DynError, ExitClass};
use maps_experiment::{EnvFactory, EnvPool, PoolError, SerialPool};
use maps_gym::{GymError, Transport, VecEnv};

/// Why the environments of a task id could not be made.
#[derive(Debug, thiserror::Error)]
pub enum MakeError {
    /// A group of several tasks where one task is taken.
    #[error("`{group}` is a group of {} tasks ({}), where one task is taken", .members.len(), .members.join(", "))]
    Group { group: String, members: Vec<String> },
    /// A native id the registry does not know, or options it refuses.
    #[error(transparent)]
    Native(#[from] RegistryError),
    /// An augmentation id that does not parse.
    #[error(transparent)]
    Augment(#[from] AugmentError),
    /// Augmentations that do not fit the base environment.
    #[error(transparent)]
    Wrap(#[from] TaskError),
    /// The Gymnasium bridge could not start the task.
    #[error("cannot start task `{task}`")]
    Gym {
        task: String,
        #[source]
        source: GymError,
    },
    /// The environments do not form a pool.
    #[error(transparent)]
    Pool(#[from] PoolError),
}

/// A group, an id, an augmentation or a setting to fix is a usage error (exit code 2), and so
/// is a Gymnasium task whose Python, package or ROM is missing ([`GymError`]'s class); a worker
/// that could not start is a failure (exit code 1). The hint is the cause's.
impl Diagnostic for MakeError {
    fn hint(&self) -> Option<String> {
        match self {
            MakeError::Group { members, .. } => {
                Some(format!("name one of them, e.g. `{}`", members[0]))
            }
            MakeError::Native(e) => e.hint(),
            MakeError::Augment(e) => e.hint(),
            MakeError::Wrap(e) => e.hint(),
            MakeError::Gym { source, .. } => source.hint(),
            MakeError::Pool(e) => e.hint(),
        }
    }

    fn exit_class(&self) -> ExitClass {
        match self {
            MakeError::Group { .. } => ExitClass::Usage,
            MakeError::Native(e) => e.exit_class(),
            MakeError::Augment(e) => e.exit_class(),
            MakeError::Wrap(e) => e.exit_class(),
            MakeError::Gym { source, .. } => source.exit_class(),
            MakeError::Pool(e) => e.exit_class(),
        }
    }
}

/// Makes the environment for `task`, seeded with `seed`, with the settings of `env` (whose
/// own `task` is not used: a command may make other tasks than the run's).
pub fn make_env(env: &EnvConfig, task: &str, seed: u64) -> Result<Box<dyn Env>, MakeError> {
    let parsed = parse(task)?;
    let base: Box<dyn Env> = if maps_gym::is_gym_task(&parsed.base) {
        let env = maps_gym::make(&parsed.base, &env.atari, seed).map_err(|e| gym_error(task, e))?;
        Box::new(env)
    } else {
        maps_env::registry::make(&parsed.base, seed)?
    };
    Ok(wrap_task(task, base, seed, &AugmentParams::default())?)
}

/// Makes `seeds.len()` environments of `task`, environment `i` seeded with `seeds[i]`, as one
/// pool. A plain `gym:` task gets one worker process per environment, all stepped at once; an
/// augmented or native task gets in-process environments stepped one by one.
pub fn make_pool(
    env: &EnvConfig,
    task: &str,
    seeds: &[u64],
) -> Result<Box<dyn EnvPool>, MakeError> {
    let parsed = parse(task)?;
    if maps_gym::is_gym_task(&parsed.base) && parsed.augs.is_empty() {
        let tasks = vec![parsed.base.clone(); seeds.len()];
        let envs = VecEnv::with_seeds(&tasks, &env.atari, seeds, Transport::default())
            .map_err(|e| gym_error(task, e))?;
        return Ok(Box::new(GymPool {
            task: task.to_string(),
            envs,
        }));
    }
    let envs = seeds
        .iter()
        .map(|&seed| make_env(env, task, seed))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Box::new(SerialPool::new(envs)?))
}

/// The environment factory of a run: [`make_pool`] with the run's `[env]` settings. Its
/// [`MakeError`] says whether the user must fix something (an unknown id, a missing package
/// or ROM, a bad setting: exit code 2) or a worker could not start (exit code 1).
#[derive(Debug)]
pub struct TaskEnvs<'a>(pub &'a EnvConfig);

impl EnvFactory for TaskEnvs<'_> {
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, DynError> {
        make_pool(self.0, task, seeds).map_err(DynError::new)
    }
}

/// Expands task groups in a list of task ids (`atari-similar-multi` → its three games); other
/// ids pass through unchanged.
pub fn expand_tasks(tasks: &[String]) -> Vec<String> {
    tasks
        .iter()
        .flat_map(|t| maps_gym::task_group(t).unwrap_or_else(|| vec![t.clone()]))
        .collect()
}

/// Splits a task id, replacing a group of one task (`atari-target`) by that task; a group of
/// several is refused where one task is taken.
fn parse(task: &str) -> Result<TaskId, MakeError> {
    let mut parsed = TaskId::parse(task)?;
    if let Some(members) = maps_gym::task_group(&parsed.base) {
        match members.as_slice() {
            [one] => parsed.base = one.clone(),
            _ => {
                return Err(MakeError::Group {
                    group: parsed.base,
                    members,
                })
            }
        }
    }
    Ok(parsed)
}

/// A bridge error with the task as context.
fn gym_error(task: &str, source: GymError) -> MakeError {
    MakeError::Gym {
        task: task.to_string(),
        source,
    }
}

/// Gymnasium environments in worker processes, stepped concurrently: every action is sent
/// before any reply is read. Worker failures come back as [`EnvError`]s, as from any other
/// environment (a dead worker: [`EnvError::Failed`] with its exit status and stderr tail).
struct GymPool {
    task: String,
    envs: VecEnv,
}

impl EnvPool for GymPool {
    fn id(&self) -> &str {
        &self.task
    }

    fn len(&self) -> usize {
        self.envs.len()
    }

    fn observation_space(&self) -> ObservationSpace {
        self.envs.observation_space()
    }

    fn action_space(&self) -> ActionSpace {
        self.envs.action_space()
    }

    fn reset(&mut self, which: &[(usize, u64)]) -> Result<Vec<Observation>, PoolError> {
        let which: Vec<(usize, Option<u64>)> = which.iter().map(|&(i, s)| (i, Some(s))).collect();
        Ok(self.envs.reset_some(&which).map_err(EnvError::from)?)
    }

    fn step(&mut self, actions: &[(usize, Action)]) -> Result<Vec<Step>, PoolError> {
        Ok(self.envs.step_some(actions).map_err(EnvError::from)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_config() -> EnvConfig {
        maps_config::resolve(&[], &[]).unwrap().0.env
    }

    #[test]
    fn augmented_native_tasks_are_made() {
        let c = env_config();
        let mut env = make_env(&c, "microgrid+hflip", 3).unwrap();
        assert_eq!(env.id(), "microgrid+hflip");
        let mut plain = make_env(&c, "microgrid", 3).unwrap();
        let (a, b) = (env.reset(None).unwrap(), plain.reset(None).unwrap());
        assert_eq!(a.shape, b.shape);
        assert_ne!(a, b, "hflip must change the view");
    }

    #[test]
    fn native_pools_step_in_process() {
        let mut pool = make_pool(&env_config(), "microgrid", &[1, 2]).unwrap();
        assert_eq!(
            (pool.id(), pool.len(), pool.action_space().n),
            ("microgrid", 2, 7)
        );
        let obs = pool.reset(&[(0, 5), (1, 5)]).unwrap();
        assert_eq!(obs[0], obs[1], "the same seed gives the same layout");
        assert_eq!(pool.step(&[(1, 2)]).unwrap().len(), 1);
    }

    #[test]
    fn bad_task_ids_are_usage_errors() {
        for bad in ["microgird", "microgrid+hflp", "atari-similar-multi", "gym:"] {
            let err = make_env(&env_config(), bad, 0).err().unwrap();
            assert!(err.is_usage(), "{bad}: {err}");
            assert!(err.hint().is_some(), "{bad}: {err}");
        }
        let err = make_pool(&env_config(), "atari-similar-multi", &[0])
            .err()
            .unwrap();
        assert!(err.to_string().contains("group of 3 tasks"), "{err}");
        assert!(err.hint().unwrap().contains("gym:ALE/Galaxian-v5"), "{err}");
    }

    #[test]
    fn the_run_factory_keeps_usage_errors_apart() {
        let c = env_config();
        let e = TaskEnvs(&c).make_pool("microgird", &[0]).err().unwrap();
        assert!(e.is_usage(), "{e}");
        assert!(
            matches!(e.downcast_ref(), Some(MakeError::Native(RegistryError::UnknownId { id, .. })) if id == "microgird"),
            "{e}"
        );
        assert!(
            e.hint().unwrap().contains("did you mean `microgrid`"),
            "{e}"
        );
        assert!(TaskEnvs(&c).make_pool("microgrid", &[0, 1]).is_ok());
    }

    #[test]
    fn groups_expand() {
        let tasks = expand_tasks(&["microgrid".into(), "atari-similar-multi".into()]);
        assert_eq!(tasks.len(), 4);
        assert_eq!(tasks[0], "microgrid");
        assert!(tasks[1].starts_with("gym:ALE/Galaxian"));
        assert_eq!(
            parse("atari-target+invert").unwrap().base,
            "gym:ALE/SpaceInvaders-v5"
        );
    }
}
