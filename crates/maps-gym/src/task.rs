//! Task ids (`gym:<Gymnasium id>`) and the named Atari task groups.

use crate::config::AtariConfig;
use crate::error::GymError;
use crate::gym_env::GymEnv;
use crate::id::TASK_PREFIX;

/// The named task groups (spec §3.2). Pepsi Invaders and Pigs in Space, the thesis'
/// pre-training games, are not in ALE; these are the documented substitutes (docs/atari.md).
pub const TASK_GROUPS: &[(&str, &[&str])] = &[
    // The fine-tuning target of the thesis' Atari experiments.
    ("atari-target", &["gym:ALE/SpaceInvaders-v5"]),
    // Single-task pre-training (the thesis: Pepsi Invaders).
    ("atari-similar-single", &["gym:ALE/Galaxian-v5"]),
    // Multi-task pre-training (the thesis: Pepsi Invaders, Galaxian, Pigs in Space).
    (
        "atari-similar-multi",
        &[
            "gym:ALE/Galaxian-v5",
            "gym:ALE/Phoenix-v5",
            "gym:ALE/DemonAttack-v5",
        ],
    ),
];

/// True for task ids the bridge handles (`gym:…`).
pub fn is_gym_task(task: &str) -> bool {
    task.starts_with(TASK_PREFIX)
}

/// The Gymnasium id inside a task id: `gym:ALE/Pong-v5` → `ALE/Pong-v5`.
pub fn gym_id(task: &str) -> Result<&str, GymError> {
    match task.strip_prefix(TASK_PREFIX) {
        Some(id) if !id.is_empty() => Ok(id),
        _ => Err(GymError::InvalidTask { task: task.into() }),
    }
}

/// The task ids of a named group, e.g. `atari-similar-multi`; `None` for an unknown name.
pub fn task_group(name: &str) -> Option<Vec<String>> {
    TASK_GROUPS
        .iter()
        .find(|(group, _)| *group == name)
        .map(|(_, tasks)| tasks.iter().map(|t| t.to_string()).collect())
}

/// Builds the environment of a `gym:` task id, seeded with `seed`.
pub fn make(task: &str, config: &AtariConfig, seed: u64) -> Result<GymEnv, GymError> {
    gym_id(task)?;
    GymEnv::new(task, config, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_ids_carry_the_gymnasium_id() {
        assert!(is_gym_task("gym:ALE/SpaceInvaders-v5"));
        assert!(!is_gym_task("microgrid"));
        assert_eq!(gym_id("gym:my_pkg:Pepsi-v0").unwrap(), "my_pkg:Pepsi-v0");
        assert!(gym_id("gym:").is_err());
        let e = gym_id("ALE/Pong-v5").unwrap_err();
        assert!(maps_error::Diagnostic::hint(&e).is_some_and(|h| h.contains("gym:ALE/")));
        assert!(make("microgrid", &AtariConfig::default(), 0).is_err());
    }

    #[test]
    fn groups_are_the_documented_substitutes() {
        assert_eq!(
            task_group("atari-similar-single").unwrap(),
            ["gym:ALE/Galaxian-v5"]
        );
        let multi = task_group("atari-similar-multi").unwrap();
        assert_eq!(
            multi,
            [
                "gym:ALE/Galaxian-v5",
                "gym:ALE/Phoenix-v5",
                "gym:ALE/DemonAttack-v5"
            ]
        );
        assert_eq!(
            task_group("atari-target").unwrap(),
            ["gym:ALE/SpaceInvaders-v5"]
        );
        assert!(task_group("atari-similar").is_none());
        for (_, tasks) in TASK_GROUPS {
            assert!(tasks.iter().all(|t| is_gym_task(t)));
        }
    }
}
