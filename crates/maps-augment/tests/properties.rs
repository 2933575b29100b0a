//! Property tests over the whole catalog on every kind of observation: shapes kept,
//! deterministic given the seed, one parameter draw per sequence, identity at zero strength.

mod common;

use maps_augment::{
    apply_to_sequence, AugId, AugmentParams, Augmentation, SequenceWorkspace, Target, TaskInfo,
};
use maps_env::ObsKind;
use maps_replay::Sequence;

/// The four targets: MicroGrid (symbolic + aux), MacroGrid (RGB + aux), Atari-like RGB and
/// grayscale images without aux, each with a sequence of 40 steps.
fn scenarios() -> Vec<(TaskInfo, Sequence)> {
    let mut micro = common::microgrid(3);
    let micro_seq = common::record(micro.as_mut(), 3, &common::random_actions(39, 3));
    let mut macro_ = common::macrogrid(4);
    let macro_seq = common::record(macro_.as_mut(), 4, &common::random_actions(39, 4));
    let image = |kind| {
        let seq = common::image_sequence(kind, 40, 5);
        let info = TaskInfo {
            id: format!("image-{}", kind.name()),
            n_actions: 18,
            obs_shape: seq.obs_shape,
            target: Target {
                kind,
                grid_aux: false,
            },
        };
        (info, seq)
    };
    vec![
        (TaskInfo::of_env(micro.as_ref()), micro_seq),
        (TaskInfo::of_env(macro_.as_ref()), macro_seq),
        image(ObsKind::Rgb),
        image(ObsKind::Gray),
    ]
}

fn applicable(info: &TaskInfo, params: &AugmentParams) -> Vec<Augmentation> {
    AugId::ALL
        .iter()
        .map(|&id| Augmentation::new(id, params))
        .filter(|a| a.check(info).is_ok())
        .collect()
}

fn apply(aug: &Augmentation, seq: &Sequence, info: &TaskInfo, seed: u64) -> Sequence {
    let mut out = seq.clone();
    apply_to_sequence(aug, &mut out, info, seed, &mut SequenceWorkspace::default()).unwrap();
    out
}

#[test]
fn every_augmentation_applies_somewhere_and_grid_ones_to_both_grids() {
    let params = AugmentParams::default();
    let sc = scenarios();
    let ids = |i: usize| {
        applicable(&sc[i].0, &params)
            .iter()
            .map(|a| a.id)
            .collect::<Vec<_>>()
    };
    assert_eq!(
        ids(1).len(),
        17,
        "MacroGrid takes every augmentation: {:?}",
        ids(1)
    );
    assert_eq!(
        ids(0).len(),
        13,
        "MicroGrid takes all but the pixel-value ones: {:?}",
        ids(0)
    );
    assert_eq!(
        ids(2).len(),
        10,
        "images take the world-free ones: {:?}",
        ids(2)
    );
    assert_eq!(
        ids(3).len(),
        9,
        "grayscale lacks channel-shuffle: {:?}",
        ids(3)
    );
}

#[test]
fn shapes_and_spaces_are_preserved() {
    let params = AugmentParams::default();
    for (info, seq) in scenarios() {
        for aug in applicable(&info, &params) {
            let out = apply(&aug, &seq, &info, 11);
            assert_eq!(
                (out.length, out.obs_kind, out.obs_shape, out.aux_len),
                (seq.length, seq.obs_kind, seq.obs_shape, seq.aux_len),
                "{} on {}",
                aug.id,
                info.id
            );
            assert_eq!(out.obs.len(), seq.obs.len());
            assert_eq!(out.action.len(), seq.length);
            assert!(
                out.action.iter().all(|&a| (a as usize) < info.n_actions),
                "{} on {}",
                aug.id,
                info.id
            );
            if seq.obs_kind == ObsKind::Symbolic {
                // Every cell stays a valid MiniGrid code triple.
                for cell in out.obs.chunks_exact(3) {
                    assert!(
                        cell[0] <= 10 && cell[1] <= 5 && cell[2] <= 3,
                        "{} gave {cell:?}",
                        aug.id
                    );
                }
            }
        }
    }
}

#[test]
fn deterministic_given_the_seed() {
    let params = AugmentParams::default();
    for (info, seq) in scenarios() {
        for aug in applicable(&info, &params) {
            let a = apply(&aug, &seq, &info, 21);
            let b = apply(&aug, &seq, &info, 21);
            assert_eq!(a, b, "{} on {}", aug.id, info.id);
            // Seeds matter for everything random (hflip and invert have nothing to draw).
            if !matches!(aug.id, AugId::HFlip | AugId::Invert) {
                let differs = (22..30).any(|s| apply(&aug, &seq, &info, s) != a);
                assert!(differs, "{} on {} ignores its seed", aug.id, info.id);
            }
        }
    }
}

/// A sequence whose every step repeats step 0 (same frame, same aux, same action).
fn frozen(seq: &Sequence) -> Sequence {
    let mut f = seq.clone();
    let (n, a) = (f.obs_len(), f.aux_len);
    for t in 1..f.length {
        f.obs.copy_within(0..n, t * n);
        f.aux.copy_within(0..a, t * a);
        f.action[t] = 2;
        f.is_first[t] = false;
    }
    f.action[0] = 0;
    f
}

#[test]
fn static_augmentations_draw_once_per_sequence_and_per_step_ones_every_step() {
    let params = AugmentParams::default();
    for (info, seq) in scenarios() {
        let still = frozen(&seq);
        for aug in applicable(&info, &params) {
            if aug.id == AugId::RandomNoop {
                continue; // it inserts frames: checked in forms.rs
            }
            let out = apply(&aug, &still, &info, 31);
            let frames_equal = (1..out.length).all(|t| out.obs_at(t) == out.obs_at(1));
            let actions_equal = out.action[1..].iter().all(|&x| x == out.action[1]);
            let constant = frames_equal && actions_equal;
            assert_eq!(
                constant,
                !aug.id.per_step(),
                "{} on {}: constant over a frozen sequence = {constant}",
                aug.id,
                info.id
            );
        }
    }
}

#[test]
fn zero_strength_is_the_identity() {
    let mut params = AugmentParams::default();
    params.black_flicker.p = 0.0;
    params.random_noop.p = 0.0;
    params.random_action.p = 0.0;
    params.floor_noise.amplitude = 0;
    params.gaussian_noise.sigma = 0.0;
    params.occlusion.min_size = 0.0;
    params.occlusion.max_size = 0.0;
    params.color_jitter.brightness = 0.0;
    params.color_jitter.contrast = 0.0;
    params.color_jitter.saturation = 0.0;
    params.color_jitter.hue = 0.0;
    let with_strength = [
        AugId::BlackFlicker,
        AugId::RandomNoop,
        AugId::RandomAction,
        AugId::FloorNoise,
        AugId::GaussianNoise,
        AugId::Occlusion,
        AugId::ColorJitter,
    ];
    for (info, seq) in scenarios() {
        for aug in applicable(&info, &params)
            .into_iter()
            .filter(|a| with_strength.contains(&a.id))
        {
            assert_eq!(
                apply(&aug, &seq, &info, 41),
                seq,
                "{} at zero strength on {}",
                aug.id,
                info.id
            );
        }
    }
}

#[test]
fn augmentations_change_what_they_say() {
    let params = AugmentParams::default();
    for (info, seq) in scenarios() {
        for aug in applicable(&info, &params) {
            // Over a few seeds: one occlusion may fall on cells that are unseen anyway.
            let outs: Vec<Sequence> = (51..55).map(|s| apply(&aug, &seq, &info, s)).collect();
            let obs_changed = outs.iter().any(|o| o.obs != seq.obs);
            let actions_changed = outs.iter().any(|o| o.action != seq.action);
            match aug.id {
                AugId::SwapActions | AugId::RandomAction => {
                    assert!(actions_changed && !obs_changed, "{} on {}", aug.id, info.id)
                }
                AugId::RandomNoop => {
                    assert!(obs_changed || actions_changed, "{} on {}", aug.id, info.id)
                }
                _ => assert!(
                    obs_changed && !actions_changed,
                    "{} on {} changed obs={obs_changed} actions={actions_changed}",
                    aug.id,
                    info.id
                ),
            }
        }
    }
}
