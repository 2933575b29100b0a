//! Task ids as every command takes them: a native id (`microgrid`), a Gymnasium id
//! (`gym:ALE/SpaceInvaders-v5`), either followed by augmentations (`microgrid+hflip`,
//! `gym:ALE/SpaceInvaders-v5+invert`), or a named task group (`atari-similar-multi`).

use anyhow::Context;
use maps_augment::{wrap_task, AugmentParams, TaskId};
use maps_env::Env;

use crate::usage::UsageError;

/// Makes the environment for `task`, seeded with `seed`.
pub fn make_env(task: &str, seed: u64) -> anyhow::Result<Box<dyn Env>> {
    let parsed = TaskId::parse(task).map_err(|e| UsageError::from_error(&e))?;
    let base: Box<dyn Env> = if maps_gym::is_gym_task(&parsed.base) {
        let env = maps_gym::make(&parsed.base, &maps_gym::AtariConfig::default(), seed)
            .with_context(|| format!("cannot start task `{task}`"))?;
        Box::new(env)
    } else {
        maps_env::registry::make(&parsed.base, seed).map_err(|e| UsageError::from_error(&e))?
    };
    Ok(wrap_task(task, base, seed, &AugmentParams::default()).map_err(|e| UsageError::from_error(&e))?)
}

/// Expands task groups in a list of task ids (`atari-similar-multi` → its three games); other
/// ids pass through unchanged.
#[allow(dead_code)] // Used by the multi-task pre-training command.
pub fn expand_tasks(tasks: &[String]) -> Vec<String> {
    tasks.iter().flat_map(|t| maps_gym::task_group(t).unwrap_or_else(|| vec![t.clone()])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn augmented_native_tasks_are_made() {
        let mut env = make_env("microgrid+hflip", 3).unwrap();
        assert_eq!(env.id(), "microgrid+hflip");
        let mut plain = make_env("microgrid", 3).unwrap();
        let (a, b) = (env.reset(None), plain.reset(None));
        assert_eq!(a.shape, b.shape);
        assert_ne!(a, b, "hflip must change the view");
    }

    #[test]
    fn bad_task_ids_are_usage_errors() {
        for bad in ["microgird", "microgrid+hflp"] {
            let err = make_env(bad, 0).err().unwrap();
            assert!(err.downcast_ref::<UsageError>().is_some(), "{bad}: {err}");
        }
    }

    #[test]
    fn groups_expand() {
        let tasks = expand_tasks(&["microgrid".into(), "atari-similar-multi".into()]);
        assert_eq!(tasks.len(), 4);
        assert_eq!(tasks[0], "microgrid");
        assert!(tasks[1].starts_with("gym:ALE/Galaxian"));
    }
}
