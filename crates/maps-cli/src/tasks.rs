//! Task ids as every command takes them: a native id (`microgrid`), a Gymnasium id
//! (`gym:ALE/SpaceInvaders-v5`), either followed by augmentations (`microgrid+hflip`,
//! `gym:ALE/SpaceInvaders-v5+invert`), or a named task group (`atari-similar-multi`).
//!
//! Environments are built with the run's `[env]` settings (`[env.atari]` for `gym:` tasks).
//! Several environments of a plain `gym:` task form a pool of worker processes stepped
//! concurrently ([`maps_gym::VecEnv`]); everything else is stepped one by one in-process.

use maps_augment::{wrap_task, AugmentParams, TaskId};
use maps_config::EnvConfig;
use maps_env::{Action, ActionSpace, Env, EnvError, Observation, ObservationSpace, Step};
use maps_experiment::{EnvFactory, EnvPool, MakePoolError, SerialPool};
use maps_gym::{GymError, Transport, VecEnv};

use crate::usage::UsageError;

/// Makes the environment for `task`, seeded with `seed`, with the settings of `env` (whose
/// own `task` is not used: a command may make other tasks than the run's).
pub fn make_env(env: &EnvConfig, task: &str, seed: u64) -> anyhow::Result<Box<dyn Env>> {
    let parsed = parse(task)?;
    let base: Box<dyn Env> = if maps_gym::is_gym_task(&parsed.base) {
        let env = maps_gym::make(&parsed.base, &env.atari, seed).map_err(|e| gym_error(task, e))?;
        Box::new(env)
    } else {
        maps_env::registry::make(&parsed.base, seed).map_err(|e| UsageError::from_error(&e))?
    };
    Ok(wrap_task(task, base, seed, &AugmentParams::default())
        .map_err(|e| UsageError::from_error(&e))?)
}

/// Makes `seeds.len()` environments of `task`, environment `i` seeded with `seeds[i]`, as one
/// pool. A plain `gym:` task gets one worker process per environment, all stepped at once; an
/// augmented or native task gets in-process environments stepped one by one.
pub fn make_pool(env: &EnvConfig, task: &str, seeds: &[u64]) -> anyhow::Result<Box<dyn EnvPool>> {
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
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Box::new(SerialPool::new(envs)?))
}

/// The environment factory of a run: [`make_pool`] with the run's `[env]` settings. Usage
/// errors (an unknown id, a missing package or ROM, a bad setting) become
/// [`MakePoolError::Setup`], so that the run reports them with exit code 2; everything else (a
/// worker that could not start or died) [`MakePoolError::Failed`], with its cause chain.
#[derive(Debug)]
pub struct TaskEnvs<'a>(pub &'a EnvConfig);

impl EnvFactory for TaskEnvs<'_> {
    fn make_pool(&self, task: &str, seeds: &[u64]) -> Result<Box<dyn EnvPool>, MakePoolError> {
        make_pool(self.0, task, seeds).map_err(|e| match e.downcast::<UsageError>() {
            Ok(usage) => MakePoolError::Setup {
                message: usage.message,
                hint: usage.hint,
            },
            Err(e) => MakePoolError::Failed(e),
        })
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
fn parse(task: &str) -> anyhow::Result<TaskId> {
    let mut parsed = TaskId::parse(task).map_err(|e| UsageError::from_error(&e))?;
    if let Some(members) = maps_gym::task_group(&parsed.base) {
        match members.as_slice() {
            [one] => parsed.base = one.clone(),
            many => {
                return Err(UsageError::new(
                    format!(
                        "`{}` is a group of {} tasks ({}), where one task is taken",
                        parsed.base,
                        many.len(),
                        many.join(", ")
                    ),
                    format!("name one of them, e.g. `{}`", many[0]),
                )
                .into())
            }
        }
    }
    Ok(parsed)
}

/// A bridge error: what the user must fix ([`GymError::is_usage`]: Python, a package, a ROM,
/// an id, a setting) is a usage error; anything else (a worker that could not start or died)
/// a failure with the task as context and the bridge's error as its cause.
fn gym_error(task: &str, e: GymError) -> anyhow::Error {
    if e.is_usage() {
        UsageError::new(
            format!("cannot start task `{task}`: {}", e.message()),
            e.hint(),
        )
        .into()
    } else {
        anyhow::Error::new(e).context(format!("cannot start task `{task}`"))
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

    fn reset(&mut self, which: &[(usize, u64)]) -> anyhow::Result<Vec<Observation>> {
        let which: Vec<(usize, Option<u64>)> = which.iter().map(|&(i, s)| (i, Some(s))).collect();
        Ok(self.envs.reset_some(&which).map_err(EnvError::from)?)
    }

    fn step(&mut self, actions: &[(usize, Action)]) -> anyhow::Result<Vec<Step>> {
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
            assert!(err.downcast_ref::<UsageError>().is_some(), "{bad}: {err}");
        }
        let err = make_pool(&env_config(), "atari-similar-multi", &[0])
            .err()
            .unwrap();
        let usage = err.downcast_ref::<UsageError>().unwrap();
        assert!(usage.message.contains("group of 3 tasks"), "{usage}");
        assert!(usage.hint.contains("gym:ALE/Galaxian-v5"), "{usage}");
    }

    #[test]
    fn the_run_factory_keeps_usage_errors_apart() {
        let c = env_config();
        let e = TaskEnvs(&c).make_pool("microgird", &[0]).err().unwrap();
        assert!(
            matches!(&e, MakePoolError::Setup { message, hint }
                if message.contains("`microgird`") && hint.contains("did you mean `microgrid`")),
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
