//! The grid record and the tile painter reproduce the environment's own frames exactly, so a
//! redrawn frame differs from the original only where an augmentation changes it.

mod common;

use maps_augment::sprites::{FrameSpec, Painter};
use maps_env::doorkey::{DoorKey, DoorKeyConfig, GridObs};
use maps_env::grid_aux::GridAux;
use maps_env::Env;

fn check(size: usize, obs: GridObs, seeds: std::ops::Range<u64>) {
    let mut painter = Painter::new();
    for seed in seeds {
        let mut env = DoorKey::new(DoorKeyConfig::new(size, obs), seed);
        let mut frame = env.reset(Some(seed)).unwrap();
        for (t, &a) in common::random_actions(120, seed).iter().enumerate() {
            let aux = GridAux::decode(&env.grid_aux().encode()).unwrap();
            assert_eq!(
                aux.view_grid(),
                env.view_grid().0,
                "view grid, seed {seed} step {t}"
            );
            let spec = FrameSpec::of_aux(&aux).unwrap();
            let mut out = vec![0u8; spec.frame_len()];
            painter.paint(&spec, &mut out);
            assert!(
                out == frame.data,
                "{obs:?} frame differs at seed {seed} step {t}"
            );
            let step = env.step(a).unwrap();
            frame = if step.done() {
                env.reset(None).unwrap()
            } else {
                step.obs
            };
        }
    }
}

#[test]
fn full_rgb_frames_are_reproduced_from_the_record() {
    check(8, GridObs::Rgb, 0..6);
}

#[test]
fn agent_view_rgb_frames_are_reproduced_from_the_record() {
    check(5, GridObs::RgbPartial, 0..4);
}

#[test]
fn record_length_is_fixed_per_world() {
    let mut env = common::macrogrid(1);
    env.reset(None).unwrap();
    let n = env.aux().unwrap().len();
    assert_eq!(n, GridAux::encoded_len(8, 8, 7));
    assert_eq!(n, 223);
    env.step(2).unwrap();
    assert_eq!(env.aux().unwrap().len(), n);
}
