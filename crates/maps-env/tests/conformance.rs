//! The conformance check over every registered environment id, with every observation mode.

use maps_env::conformance::check;
use maps_env::doorkey::GridObs;
use maps_env::registry::{self, EnvOptions};
use maps_error::Diagnostic;

#[test]
fn every_registered_id_conforms() {
    for id in registry::ids() {
        for seed in [0, 1, 12345] {
            check(&|s| registry::make(id, s).unwrap(), seed, 10_000)
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

#[test]
fn every_observation_mode_conforms() {
    for obs in [
        GridObs::Symbolic,
        GridObs::Full,
        GridObs::Rgb,
        GridObs::RgbPartial,
    ] {
        for id in ["MiniGrid-DoorKey-5x5-v0", "MiniGrid-DoorKey-8x8-v0"] {
            let options = EnvOptions {
                obs: Some(obs),
                ..Default::default()
            };
            check(&|s| registry::make_with(id, s, options).unwrap(), 3, 10_000)
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

#[test]
fn aliases_have_the_thesis_observations() {
    let micro = registry::make("microgrid", 0).unwrap();
    assert_eq!(micro.id(), "microgrid");
    assert_eq!(micro.observation_space().shape, [7, 7, 3]);
    assert_eq!(micro.observation_space().kind, maps_env::ObsKind::Symbolic);
    assert_eq!(micro.action_space().n, 7);
    let macro_ = registry::make("macrogrid", 0).unwrap();
    assert_eq!(macro_.observation_space().shape, [64, 64, 3]);
    assert_eq!(macro_.observation_space().kind, maps_env::ObsKind::Rgb);
}

#[test]
fn alias_and_full_id_give_the_same_episode() {
    let mut a = registry::make("microgrid", 9).unwrap();
    let mut b = registry::make("MiniGrid-DoorKey-5x5-v0", 9).unwrap();
    assert_eq!(a.reset(None).unwrap(), b.reset(None).unwrap());
    for action in [0, 2, 2, 1, 3, 5, 2, 2] {
        assert_eq!(a.step(action).unwrap(), b.step(action).unwrap());
    }
}

#[test]
fn unknown_ids_suggest_the_closest() {
    let err = registry::make("microgird", 0).err().unwrap();
    assert_eq!(err.to_string(), "unknown environment id `microgird`");
    let hint = err.hint().unwrap();
    assert!(hint.starts_with("did you mean `microgrid`?"), "{hint}");
    assert!(err.is_usage());
    let hint = registry::make("cartpole", 0).err().unwrap().hint().unwrap();
    assert!(hint.contains("known ids: microgrid, macrogrid"), "{hint}");
}

#[test]
fn bad_options_are_refused() {
    let zero_tile = EnvOptions {
        tile_size: Some(0),
        ..Default::default()
    };
    assert!(registry::make_with("macrogrid", 0, zero_tile).is_err());
    let zero_steps = EnvOptions {
        max_steps: Some(0),
        ..Default::default()
    };
    assert!(registry::make_with("macrogrid", 0, zero_steps).is_err());
}

#[test]
fn max_steps_override_truncates() {
    let options = EnvOptions {
        max_steps: Some(3),
        ..Default::default()
    };
    let mut env = registry::make_with("microgrid", 0, options).unwrap();
    env.reset(None).unwrap();
    assert!(!env.step(0).unwrap().truncated);
    assert!(!env.step(0).unwrap().truncated);
    assert!(env.step(0).unwrap().truncated);
}
