//! The conformance check and the environment fuzz (`maps_env::conformance`,
//! `maps_env::fuzz`) over every augmented task id: every augmentation that fits each native
//! environment, alone, and all of them chained (`maps_augment::augmented_ids`).
//!
//! The fuzz makes 2 000 calls per id here (about 170 000 in all, a few seconds in the dev
//! profile); the 10⁶-step fuzz is `cargo run --release -p maps-augment --example env_fuzz`,
//! which scripts/test.sh runs.

use maps_augment::{augmented_ids, make_task, wrap_task, AugmentParams, TaskId};
use maps_env::conformance::check;
use maps_env::fuzz::fuzz;
use maps_env::registry::{self, EnvOptions};
use maps_env::Env;

fn all_ids() -> Vec<String> {
    let ids: Vec<String> = registry::ids()
        .into_iter()
        .flat_map(|base| augmented_ids(base).unwrap())
        .collect();
    // Every base has grid augmentations, and the chains are there.
    assert!(ids.len() > 6 * 8, "{ids:?}");
    assert!(ids.contains(&"macrogrid+sprite-set".to_string()), "{ids:?}");
    assert!(ids
        .iter()
        .any(|id| id.starts_with("microgrid+") && id.matches('+').count() > 3));
    ids
}

/// Task `id` with its base's episodes cut at 250 steps (MicroGrid's limit), so that the
/// check's seven random-action episodes on the 8x8 and 16x16 grids (640 and 2 560 steps
/// otherwise) take no longer than on the small ones; the contract is the same.
fn capped(id: &str, seed: u64) -> Box<dyn Env> {
    let base = TaskId::parse(id).unwrap().base;
    let options = EnvOptions {
        max_steps: Some(250),
        ..Default::default()
    };
    let env = registry::make_with(&base, seed, options).unwrap();
    wrap_task(id, env, seed, &AugmentParams::default()).unwrap()
}

#[test]
fn every_augmented_id_conforms() {
    for (k, id) in all_ids().iter().enumerate() {
        check(&|s| capped(id, s), 100 + k as u64, 10_000).unwrap_or_else(|e| panic!("{e}"));
    }
    // And one uncapped, with the real 16x16 limit.
    let id = "MiniGrid-DoorKey-16x16-v0+hflip+random-noop";
    check(&|s| make_task(id, s).unwrap(), 5, 10_000).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn every_augmented_id_survives_the_fuzz() {
    for (k, id) in all_ids().iter().enumerate() {
        let report = fuzz(
            &|s| make_task(id, s).unwrap(),
            200 + k as u64,
            2_000,
            10_000,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            report.invalid_actions > 30 && report.resets > 0,
            "{id}: {report:?}"
        );
        // Augmentations never change when an episode ends: any truncation comes at the
        // base's time limit (`10 * size²`).
        let limit = registry::spec(&TaskId::parse(id).unwrap().base)
            .unwrap()
            .max_steps();
        assert!(
            report.truncation_lengths.iter().all(|&l| l == limit as u64),
            "{id}: {report:?}"
        );
    }
}
