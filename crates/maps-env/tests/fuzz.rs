//! The environment fuzz over every registered id and observation mode: random valid and
//! out-of-range actions, steps past episode ends and resets, each checked against the
//! declared spaces and the `Env` contract (`maps_env::fuzz`).
//!
//! 20 000 calls per id here (120 000 in all, about a second in the dev profile); the
//! 10⁶-step fuzz over these ids and every augmented task id is
//! `cargo run --release -p maps-augment --example env_fuzz`, which scripts/test.sh runs.

use maps_env::doorkey::GridObs;
use maps_env::fuzz::fuzz;
use maps_env::registry::{self, EnvOptions};

/// MiniGrid's time limit of a DoorKey id, `10 * size²`.
fn max_steps(id: &str) -> u64 {
    registry::spec(id).unwrap().max_steps() as u64
}

#[test]
fn every_registered_id_survives_the_fuzz() {
    for (k, id) in registry::ids().into_iter().enumerate() {
        let report = fuzz(
            &|s| registry::make(id, s).unwrap(),
            1000 + k as u64,
            20_000,
            10_000,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            report.invalid_actions > 500 && report.resets > 10,
            "{id}: {report:?}"
        );
        // Episodes are truncated, and always at MiniGrid's step limit (even the 2 560 steps
        // of DoorKey-16x16: resets in mid-episode are rare).
        assert_eq!(
            report.truncation_lengths,
            [max_steps(id)],
            "{id}: {report:?}"
        );
    }
}

#[test]
fn every_observation_mode_survives_the_fuzz() {
    for obs in [
        GridObs::Symbolic,
        GridObs::Full,
        GridObs::Rgb,
        GridObs::RgbPartial,
    ] {
        let options = EnvOptions {
            obs: Some(obs),
            max_steps: Some(60),
            ..Default::default()
        };
        let report = fuzz(
            &|s| registry::make_with("MiniGrid-DoorKey-6x6-v0", s, options).unwrap(),
            7,
            5_000,
            100,
        )
        .unwrap_or_else(|e| panic!("{obs:?}: {e}"));
        assert_eq!(report.truncation_lengths, [60], "{obs:?}: {report:?}");
    }
}
