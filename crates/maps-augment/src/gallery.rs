//! Pictures of every augmentation on a real episode, like thesis Figs. B.1–B.3: the data of
//! `maps augment gallery`, and rows of frames laid out as one picture ([`mosaic`], which the
//! reconstruction figure uses too). Pure: the CLI writes the
//! PNGs.

use maps_env::{Env, EnvError, ObsKind, Observation};
use maps_replay::Rng;

use crate::augmentation::{Augmentation, TaskInfo};
use crate::error::AugmentError;
use crate::params::AugmentParams;
use crate::picture::display;
use crate::sprites::Painter;
use crate::wrapper::AugmentedEnv;

/// One row of the gallery: a name and the RGB frames of a short episode.
#[derive(Clone, Debug, PartialEq)]
pub struct GalleryRow {
    /// `original` or the augmentation id.
    pub name: String,
    pub frames: Vec<Observation>,
}

/// The original and every augmentation that fits the environment, each shown as the first
/// `steps` observations of the same episode (same seed, same actions), so per-step
/// augmentations visibly change from frame to frame and dynamical ones visibly act
/// differently. Augmentations run in their wrapper form (the sequence form gives the same
/// frames; see tests/forms.rs). Symbolic views are drawn as pictures
/// ([`crate::picture::display`]).
/// A row ends early where its environment refuses a step past the episode's end; an
/// environment that fails is an [`AugmentError::Env`].
pub fn gallery(
    make: &mut dyn FnMut() -> Box<dyn Env>,
    seed: u64,
    steps: usize,
    params: &AugmentParams,
) -> Result<Vec<GalleryRow>, AugmentError> {
    let probe = make();
    let info = TaskInfo::of_env(probe.as_ref());
    let n = info.n_actions;
    let mut rng = Rng::derive(seed, maps_env::seed::purpose::GALLERY_ACTIONS, 0);
    // MiniGrid: mostly forward so that something happens in a few steps.
    let actions: Vec<usize> = (0..steps.saturating_sub(1))
        .map(|_| {
            if n == 7 {
                [0, 1, 2, 2, 2, 2, 3, 5][rng.index(8)]
            } else {
                rng.index(n)
            }
        })
        .collect();
    let mut painter = Painter::new();
    let mut play = |env: &mut dyn Env| -> Result<Vec<Observation>, AugmentError> {
        let mut frames = vec![display(&env.reset(Some(seed))?, &mut painter)];
        for &a in &actions {
            match env.step(a) {
                Ok(step) => frames.push(display(&step.obs, &mut painter)),
                Err(EnvError::NotReset) => break,
                Err(e) => return Err(e.into()),
            }
        }
        Ok(frames)
    };
    let mut rows = vec![GalleryRow {
        name: "original".into(),
        frames: play(make().as_mut())?,
    }];
    for aug in Augmentation::fitting(&info, params) {
        let id = aug.id;
        let mut env = AugmentedEnv::new(make(), format!("{}+{id}", info.id), vec![aug], seed)?;
        rows.push(GalleryRow {
            name: id.name().into(),
            frames: play(&mut env)?,
        });
    }
    Ok(rows)
}

/// Rows of frames laid out as one picture: one row per [`GalleryRow`], frames left to right,
/// `pad` white pixels between frames and rows.
pub fn mosaic(rows: &[GalleryRow], pad: usize) -> Observation {
    let fh = rows
        .iter()
        .flat_map(|r| &r.frames)
        .map(|f| f.shape[0])
        .max()
        .unwrap_or(0);
    let fw = rows
        .iter()
        .flat_map(|r| &r.frames)
        .map(|f| f.shape[1])
        .max()
        .unwrap_or(0);
    let cols = rows.iter().map(|r| r.frames.len()).max().unwrap_or(0);
    let (h, w) = (rows.len() * (fh + pad) + pad, cols * (fw + pad) + pad);
    let mut data = vec![255u8; h * w * 3];
    for (r, row) in rows.iter().enumerate() {
        for (c, f) in row.frames.iter().enumerate() {
            let (oy, ox) = (pad + r * (fh + pad), pad + c * (fw + pad));
            for y in 0..f.shape[0] {
                let src = &f.data[y * f.shape[1] * 3..(y + 1) * f.shape[1] * 3];
                let o = ((oy + y) * w + ox) * 3;
                data[o..o + src.len()].copy_from_slice(src);
            }
        }
    }
    Observation::new(ObsKind::Rgb, [h, w, 3], data)
}
