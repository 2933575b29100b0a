//! What a world model makes of sequences it is shown ([`crate::Agent::reconstruct`]): the
//! posterior reconstruction decodes the states filtered from every observation; the open-loop
//! prediction observes the first `context` steps, then imagines the rest from the prior with
//! the sequence's own actions and decodes that. `maps reconstruct` scores them
//! ([`Reconstruction::mse`]) on episodes of a task; training draws replay sequences and their
//! open-loop predictions as TensorBoard's `train/openl_image` ([`open_loop_image`]), as
//! DreamerV2 logs its `openl` video.

use maps_augment::gallery::{mosaic, GalleryRow};
use maps_augment::picture::{difference_of, display};
use maps_augment::sprites::Painter;
use maps_env::Observation;
use maps_replay::SequenceBatch;

/// Steps the open loop of the TensorBoard image observes before it imagines the rest
/// (DreamerV2's 5).
pub const OPEN_LOOP_CONTEXT: usize = 5;

/// Replay sequences in the TensorBoard image (DreamerV2's 6).
pub const OPEN_LOOP_SEQUENCES: usize = 6;

/// The TensorBoard tag of the open-loop image (DreamerV2's `openl_image` under `train/`).
pub const OPEN_LOOP_TAG: &str = "train/openl_image";

/// The decoded observations of one sequence, as u8 observations of the sequence's kind and
/// shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Reconstruction {
    /// `[T, obs_len]`: the decoder's mean on the posterior state of each step.
    pub posterior: Vec<u8>,
    /// `[T, obs_len]`: the first `context` steps as `posterior`, then the decoder's mean on
    /// the prior's most likely states, imagined with the sequence's actions.
    pub open_loop: Vec<u8>,
    pub context: usize,
}

/// How far a [`Reconstruction`] is from the observations it was made from, as mean squared
/// errors in observation bytes (symbolic codes for symbolic views, 0–255 pixel values for
/// images): the squared difference of every byte of every frame counted, averaged over the
/// bytes and frames named below.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReconstructionMse {
    /// Over all `T` frames of `posterior`.
    pub posterior: f64,
    /// Over the imagined frames `context..T` of `open_loop` only (the observed first
    /// `context` are the posterior's); `None` when every frame was observed.
    pub open_loop: Option<f64>,
}

impl Reconstruction {
    /// The mean squared errors of this reconstruction against `observed`, the `[T, obs_len]`
    /// bytes of the sequence it was made from (see [`ReconstructionMse`]).
    ///
    /// # Panics
    /// When `observed` is not as long as `posterior` (another sequence), or not a whole
    /// number of `obs_len` frames.
    pub fn mse(&self, observed: &[u8], obs_len: usize) -> ReconstructionMse {
        assert_eq!(observed.len(), self.posterior.len(), "another sequence");
        assert_eq!(observed.len(), self.open_loop.len(), "another sequence");
        assert!(
            obs_len > 0 && observed.len().is_multiple_of(obs_len),
            "whole frames"
        );
        let mse = |a: &[u8], b: &[u8]| -> f64 {
            let sum: f64 = a
                .iter()
                .zip(b)
                .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
                .sum();
            sum / a.len() as f64
        };
        let from = self.context * obs_len;
        ReconstructionMse {
            posterior: mse(observed, &self.posterior),
            open_loop: (from < observed.len())
                .then(|| mse(&observed[from..], &self.open_loop[from..])),
        }
    }
}

/// The open-loop image of `batch`'s sequences and the world model's reconstructions of them
/// (one per sequence, in order): per sequence three rows of its steps left to right — the
/// observations, the open-loop prediction (the first `context` steps observed, the rest
/// imagined) and where the two differ (the cells that differ for symbolic views, drawn red;
/// the pixels' absolute difference for images), as DreamerV2's truth | model | error. Symbolic
/// views are drawn with MiniGrid's sprites (as `maps reconstruct` draws them); 2 white pixels
/// between frames and rows. An RGB picture.
///
/// # Panics
/// When `reconstructions` do not pair with the batch's sequences.
pub fn open_loop_image(batch: &SequenceBatch, reconstructions: &[Reconstruction]) -> Observation {
    assert_eq!(
        reconstructions.len(),
        batch.batch,
        "one reconstruction per sequence"
    );
    let n = batch.obs_len();
    let as_obs = |bytes: &[u8]| Observation::new(batch.obs_kind, batch.obs_shape, bytes.to_vec());
    let mut painter = Painter::new();
    let mut rows = Vec::with_capacity(3 * batch.batch);
    for (i, rec) in reconstructions.iter().enumerate() {
        let sequence = &batch.obs[i * batch.length * n..(i + 1) * batch.length * n];
        assert_eq!(rec.open_loop.len(), sequence.len(), "another sequence");
        let truth: Vec<Observation> = sequence.chunks(n).map(as_obs).collect();
        let model: Vec<Observation> = rec.open_loop.chunks(n).map(as_obs).collect();
        let truth_pics: Vec<Observation> = truth.iter().map(|o| display(o, &mut painter)).collect();
        let model_pics: Vec<Observation> = model.iter().map(|o| display(o, &mut painter)).collect();
        let error = (truth.iter().zip(&model))
            .zip(truth_pics.iter().zip(&model_pics))
            .map(|((a, b), (pa, pb))| difference_of(a, b, pa, pb))
            .collect();
        rows.extend([
            GalleryRow {
                name: format!("sequence {i}: truth"),
                frames: truth_pics,
            },
            GalleryRow {
                name: format!("sequence {i}: model"),
                frames: model_pics,
            },
            GalleryRow {
                name: format!("sequence {i}: error"),
                frames: error,
            },
        ]);
    }
    mosaic(&rows, 2)
}

#[cfg(test)]
mod tests {
    use maps_env::ObsKind;

    use super::*;

    /// Two frames of two bytes, the first observed: the posterior is off by 1 in every byte of
    /// frame 0 and by 2 in one byte of frame 1; the open loop's frame 0 (observed) is far off
    /// but not counted, its frame 1 is off by 3 in both bytes.
    #[test]
    fn mse_counts_every_byte_and_only_imagined_frames_open_loop() {
        let rec = Reconstruction {
            posterior: vec![1, 1, 2, 0],
            open_loop: vec![200, 200, 3, 3],
            context: 1,
        };
        let mse = rec.mse(&[0, 0, 0, 0], 2);
        assert_eq!(mse.posterior, (1.0 + 1.0 + 4.0 + 0.0) / 4.0);
        assert_eq!(mse.open_loop, Some(9.0));
        let all_observed = Reconstruction { context: 2, ..rec };
        assert_eq!(all_observed.mse(&[0, 0, 0, 0], 2).open_loop, None);
    }

    /// Two sequences of three 2 × 2 RGB frames: six rows of three frames; the truth row is the
    /// frames, the model row the open loop, the error row their absolute difference.
    #[test]
    fn the_open_loop_image_stacks_truth_model_and_error_per_sequence() {
        let (length, n) = (3, 2 * 2 * 3);
        let mut batch = SequenceBatch::empty(ObsKind::Rgb, [2, 2, 3], length);
        batch.grow(2);
        batch.obs = (0..2 * length * n).map(|v| (v * 3) as u8).collect();
        let recs: Vec<Reconstruction> = (0..2)
            .map(|i| {
                let seq = &batch.obs[i * length * n..(i + 1) * length * n];
                Reconstruction {
                    posterior: seq.to_vec(),
                    open_loop: seq.iter().map(|&v| v.saturating_add(10)).collect(),
                    context: 1,
                }
            })
            .collect();
        let image = open_loop_image(&batch, &recs);
        // 6 rows and 3 columns of 2-pixel frames, 2 pixels apart and around.
        assert_eq!(image.shape, [2 + 6 * (2 + 2), 2 + 3 * (2 + 2), 3]);
        assert_eq!(image.kind, ObsKind::Rgb);
        let pixel = |row: usize, col: usize| {
            let (y, x) = (2 + row * 4, 2 + col * 4);
            let at = (y * image.shape[1] + x) * 3;
            image.data[at..at + 3].to_vec()
        };
        // Sequence 1, step 2: its truth, the model's (+10) and the error (10 in each channel).
        let first = (length + 2) * n;
        let truth: Vec<u8> = batch.obs[first..first + 3].to_vec();
        assert_eq!(pixel(3, 2), truth);
        assert_eq!(
            pixel(4, 2),
            truth.iter().map(|v| v + 10).collect::<Vec<_>>()
        );
        assert_eq!(pixel(5, 2), [10, 10, 10]);
    }
}
