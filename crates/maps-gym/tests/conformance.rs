//! The conformance check (`maps_env::conformance`) and the environment fuzz (`maps_env::fuzz`)
//! over `gym:` task ids: ALE games through the bridge, plain and augmented, with a 400-frame
//! limit (at most 100 agent steps an episode) so that random-action episodes end quickly.

mod common;

use common::ale_available;
use maps_augment::{wrap_task, AugmentParams, TaskId};
use maps_env::conformance::check;
use maps_env::fuzz::fuzz;
use maps_env::Env;
use maps_gym::{AtariConfig, GymEnv};

fn config() -> AtariConfig {
    AtariConfig {
        max_frames: 400,
        ..AtariConfig::default()
    }
}

/// Task `id` (`gym:<id>` and optional augmentations) built on a bridged environment.
fn make(id: &str, seed: u64) -> Box<dyn Env> {
    let base = TaskId::parse(id).unwrap().base;
    let env = GymEnv::new(&base, &config(), seed).unwrap_or_else(|e| panic!("{e}"));
    wrap_task(id, Box::new(env), seed, &AugmentParams::default()).unwrap()
}

#[test]
fn gym_ids_conform_and_survive_the_fuzz() {
    if !ale_available() {
        return;
    }
    for (k, id) in [
        "gym:ALE/Pong-v5",
        "gym:ALE/SpaceInvaders-v5",
        "gym:ALE/Breakout-v5+random-noop+invert",
    ]
    .into_iter()
    .enumerate()
    {
        check(&|s| make(id, s), 10 + k as u64, 200).unwrap_or_else(|e| panic!("{e}"));
    }
    // The fuzz: out-of-range actions are refused before they reach the worker, and a step past
    // an episode's end is refused with NotReset (Gymnasium's order enforcing) through the
    // augmentation wrapper too.
    let id = "gym:ALE/SpaceInvaders-v5+hflip";
    let report = fuzz(&|s| make(id, s), 3, 700, 200).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        report.truncated > 3 && report.invalid_actions > 10,
        "{report:?}"
    );
    assert!(
        report.refused_after_end > 0 && report.steps > 600,
        "{report:?}"
    );
    // No-op starts count towards the 400 frames: episodes of at most 100 agent steps.
    assert_eq!(report.truncation_lengths.last(), Some(&100), "{report:?}");
}
