//! The two forms of each augmentation agree: the sequence form applied to a recorded episode
//! gives what the environment-wrapper form shows, and relabelled actions replayed in the
//! wrapped environment reproduce the recorded observations.

mod common;

use maps_augment::{
    apply_to_sequence, AugId, AugmentParams, Augmentation, AugmentedEnv, SequenceWorkspace,
    TaskInfo,
};
use maps_env::{Action, ActionSpace, Env, EnvError, ObsKind, Observation, ObservationSpace, Step};

/// An Atari-like image world without aux: a blob moved by 18 actions over a gradient.
struct Blobs {
    pos: (usize, usize),
    gray: bool,
}

impl Blobs {
    fn frame(&self) -> Observation {
        let c = if self.gray { 1 } else { 3 };
        let mut d = vec![0u8; 64 * 64 * c];
        for y in 0..64 {
            for x in 0..64 {
                for k in 0..c {
                    let blob = (x / 8 == self.pos.0 && y / 8 == self.pos.1) as u8 * 150;
                    d[(y * 64 + x) * c + k] = ((x + 2 * y + 30 * k) as u8).wrapping_add(blob);
                }
            }
        }
        Observation::new(
            if self.gray {
                ObsKind::Gray
            } else {
                ObsKind::Rgb
            },
            [64, 64, c],
            d,
        )
    }
}

impl Env for Blobs {
    fn id(&self) -> &str {
        "blobs"
    }
    fn observation_space(&self) -> ObservationSpace {
        let c = if self.gray { 1 } else { 3 };
        ObservationSpace {
            kind: if self.gray {
                ObsKind::Gray
            } else {
                ObsKind::Rgb
            },
            shape: [64, 64, c],
            high: 255,
        }
    }
    fn action_space(&self) -> ActionSpace {
        ActionSpace { n: 18 }
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        self.pos = (seed.unwrap_or(0) as usize % 8, 3);
        Ok(self.frame())
    }
    fn step(&mut self, a: Action) -> Result<Step, EnvError> {
        match a % 5 {
            1 => self.pos.0 = (self.pos.0 + 1) % 8,
            2 => self.pos.0 = (self.pos.0 + 7) % 8,
            3 => self.pos.1 = (self.pos.1 + 1) % 8,
            4 => self.pos.1 = (self.pos.1 + 7) % 8,
            _ => {}
        }
        Ok(Step {
            obs: self.frame(),
            reward: (a == 1) as u8 as f64,
            terminated: false,
            truncated: false,
        })
    }
}

type MakeEnv = Box<dyn Fn(u64) -> Box<dyn Env>>;

fn worlds() -> Vec<(&'static str, MakeEnv)> {
    vec![
        ("microgrid", Box::new(common::microgrid)),
        ("macrogrid", Box::new(common::macrogrid)),
        (
            "macrogrid-agent-view",
            Box::new(|s| common::doorkey(5, maps_env::doorkey::GridObs::RgbPartial, s)),
        ),
        (
            "blobs-rgb",
            Box::new(|_| {
                Box::new(Blobs {
                    pos: (0, 0),
                    gray: false,
                })
            }),
        ),
        (
            "blobs-gray",
            Box::new(|_| {
                Box::new(Blobs {
                    pos: (0, 0),
                    gray: true,
                })
            }),
        ),
    ]
}

#[test]
fn sequence_form_equals_wrapper_form_for_observation_augmentations() {
    let params = AugmentParams::default();
    let mut checked = 0;
    for (name, make) in worlds() {
        for id in AugId::ALL.into_iter().filter(|a| !a.changes_actions()) {
            let aug = Augmentation::new(id, &params);
            let info = TaskInfo::of_env(make(0).as_ref());
            if aug.check(&info).is_err() {
                continue;
            }
            for seed in [7u64, 8] {
                let actions = common::random_actions(40, seed);
                let mut wrapped =
                    AugmentedEnv::new(make(seed), format!("{name}+{id}"), vec![aug.clone()], 99)
                        .unwrap();
                let mut shown = vec![wrapped.reset(Some(seed)).unwrap().data];
                let draw_seed = wrapped.draw_seed(0);
                for &a in &actions {
                    let step = wrapped.step(a).unwrap();
                    let done = step.done();
                    shown.push(step.obs.data);
                    if done {
                        break;
                    }
                }
                let mut seq = common::record(make(seed).as_mut(), seed, &actions);
                apply_to_sequence(
                    &aug,
                    &mut seq,
                    &info,
                    draw_seed,
                    &mut SequenceWorkspace::default(),
                )
                .unwrap();
                for (t, frame) in shown.iter().enumerate() {
                    assert!(
                        seq.obs_at(t) == &frame[..],
                        "{id} on {name}: forms differ at step {t} (seed {seed})"
                    );
                }
                checked += 1;
            }
        }
    }
    // 13 on MicroGrid (less its 3 dynamical ones: 10), 14 on each RGB grid, 7 and 6 on images.
    assert_eq!(checked, 2 * (10 + 14 + 14 + 7 + 6), "{checked}");
}

#[test]
fn relabelled_swapped_actions_replayed_in_the_wrapped_env_reproduce_the_observations() {
    let params = AugmentParams::default();
    for (name, make) in worlds() {
        let info = TaskInfo::of_env(make(0).as_ref());
        let aug = Augmentation::new(AugId::SwapActions, &params);
        for seed in [1u64, 2, 3] {
            let recorded =
                common::record(make(seed).as_mut(), seed, &common::random_actions(60, seed));
            let mut wrapped = AugmentedEnv::new(
                make(seed),
                format!("{name}+swap-actions"),
                vec![aug.clone()],
                5,
            )
            .unwrap();
            let first = wrapped.reset(Some(seed)).unwrap();
            let mut relabelled = recorded.clone();
            let draw = apply_to_sequence(
                &aug,
                &mut relabelled,
                &info,
                wrapped.draw_seed(0),
                &mut SequenceWorkspace::default(),
            )
            .unwrap();
            assert_eq!(&draw, &wrapped.draws()[0]);
            assert_ne!(
                relabelled.action, recorded.action,
                "a non-identity permutation relabels something"
            );
            assert_eq!(&first.data[..], recorded.obs_at(0));
            for t in 1..recorded.length {
                if recorded.is_first[t] {
                    break;
                }
                let step = wrapped.step(relabelled.action[t] as usize).unwrap();
                assert!(
                    &step.obs.data[..] == recorded.obs_at(t),
                    "swap-actions on {name}: step {t} differs (seed {seed})"
                );
                assert_eq!(step.reward as f32, recorded.reward[t]);
            }
        }
    }
}

#[test]
fn inserted_noop_frames_are_what_an_ignored_action_shows() {
    let params = AugmentParams::default();
    let aug = Augmentation::new(AugId::RandomNoop, &params);
    for (name, make) in worlds() {
        let info = TaskInfo::of_env(make(0).as_ref());
        let noop = info.noop_action(&params);
        let seed = 4;
        let recorded = common::record(make(seed).as_mut(), seed, &common::random_actions(80, seed));
        let mut seq = recorded.clone();
        apply_to_sequence(&aug, &mut seq, &info, 17, &mut SequenceWorkspace::default()).unwrap();
        assert_eq!(seq.length, recorded.length);
        // Replaying in the base world, a repeated zero-reward frame is an ignored action.
        let mut env = make(seed);
        assert_eq!(&env.reset(Some(seed)).unwrap().data[..], seq.obs_at(0));
        let mut inserted = 0;
        for t in 1..seq.length {
            if seq.is_first[t] {
                break;
            }
            let repeat = seq.obs_at(t) == seq.obs_at(t - 1) && seq.reward[t] == 0.0;
            let step = env
                .step(if repeat { noop } else { seq.action[t] as usize })
                .unwrap();
            assert!(
                &step.obs.data[..] == seq.obs_at(t),
                "random-noop on {name}: step {t} differs"
            );
            inserted += usize::from(repeat);
        }
        assert!(
            inserted >= 5,
            "{name}: only {inserted} repeated frames in 80 steps at p = 0.25"
        );
    }
}

#[test]
fn wrapper_random_noop_with_certainty_freezes_the_world() {
    let mut params = AugmentParams::default();
    params.random_noop.p = 1.0;
    let mut env = AugmentedEnv::new(
        common::macrogrid(3),
        "macrogrid+random-noop".into(),
        vec![Augmentation::new(AugId::RandomNoop, &params)],
        0,
    )
    .unwrap();
    let first = env.reset(Some(3)).unwrap();
    for a in [2, 2, 0, 1, 2] {
        assert_eq!(env.step(a).unwrap().obs, first);
    }
}

#[test]
fn wrapper_episodes_draw_afresh_and_reseeding_repeats_them() {
    let params = AugmentParams::default();
    let aug = Augmentation::new(AugId::ColorStatic, &params);
    let mut env = AugmentedEnv::new(
        common::macrogrid(1),
        "macrogrid+color-static".into(),
        vec![aug],
        0,
    )
    .unwrap();
    env.reset(Some(10)).unwrap();
    let a = env.draws().to_vec();
    env.reset(None).unwrap();
    let b = env.draws().to_vec();
    env.reset(Some(10)).unwrap();
    assert_ne!(a, b);
    assert_eq!(env.draws(), &a[..]);
}
