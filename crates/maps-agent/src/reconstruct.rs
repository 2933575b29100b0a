//! What the world model makes of a sequence it has never seen: the zero-shot reconstruction
//! figure of thesis Appendix A.3. The posterior reconstruction decodes the states filtered
//! from every observation; the open-loop prediction observes the first `context` steps, then
//! imagines the rest from the prior with the sequence's own actions and decodes that.

use maps_replay::SequenceBatch;
use tch::{Kind, Tensor};

use crate::agent::{derive_seed, scale_symbolic, Dreamer, PURPOSE_RECONSTRUCT, SYMBOLIC_SCALE};
use crate::rssm::State;
use crate::world_model::{ObsLayout, WorldModelBatch};

/// The decoded observations of one sequence, as u8 observations of the batch's kind and shape.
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

impl Dreamer {
    /// Reconstructs sequence 0 of `batch` (see the module docs). Deterministic given the
    /// agent's seed: the posterior samples are drawn from a generator of their own, the
    /// prior's states are its modes.
    pub fn reconstruct(&self, batch: &SequenceBatch, context: usize) -> Reconstruction {
        let t_len = batch.length as i64;
        let context = context.clamp(1, batch.length);
        let mut one = batch.clone();
        one.batch = 1;
        let n = batch.obs_len() * batch.length;
        one.obs.truncate(n);
        for v in [&mut one.is_first, &mut one.is_last, &mut one.is_terminal] {
            v.truncate(batch.length);
        }
        one.action.truncate(batch.length);
        one.reward.truncate(batch.length);
        one.task.truncate(1);
        if self.symbolic {
            scale_symbolic(&mut one.obs);
        }
        let wm = &self.world_model;
        let sizes = wm.rssm.sizes;
        tch::manual_seed(derive_seed(self.seed, PURPOSE_RECONSTRUCT, 0));
        let (posterior, open_loop) = tch::no_grad(|| {
            let data = WorldModelBatch::from_batch(&one, self.actions(), self.device);
            let embed = wm.encode(&wm.preprocess(&data.obs));
            let action = data.action.transpose(0, 1);
            let is_first = data.is_first.transpose(0, 1);
            let uniform = Tensor::rand([t_len, 1, sizes.stoch], (Kind::Float, self.device));
            let post = wm.rssm.observe(&embed, &action, &is_first, &uniform);
            let posterior = wm.decode(&post.feat());

            // From the last observed state, the prior's modes with the recorded actions.
            let c = context as i64;
            let mut state = State {
                deter: post.deter.get(c - 1),
                stoch: post.stoch.get(c - 1),
            };
            let mut feats = vec![post.feat().narrow(0, 0, c)];
            for t in c..t_len {
                let deter = wm.rssm.deter_step(&state, &action.get(t));
                let logits = wm.rssm.prior(&deter);
                let index = logits.argmax(-1, false);
                let stoch = wm.rssm.stoch_onehot(&index);
                state = State { deter, stoch };
                feats.push(state.feat().unsqueeze(0));
            }
            let open_loop = wm.decode(&Tensor::cat(&feats, 0));
            (posterior, open_loop)
        });
        let to_bytes = |mean: Tensor| self.observation_bytes(&mean, batch.obs_shape);
        Reconstruction {
            posterior: to_bytes(posterior),
            open_loop: to_bytes(open_loop),
            context,
        }
    }

    /// Decoder means `[T, 1, …]` (preprocessed layout) back to u8 observations `[T, obs_len]`:
    /// `(x + 0.5) · 255`, rounded and clamped; symbolic codes divided by their scale again.
    fn observation_bytes(&self, mean: &Tensor, shape: [usize; 3]) -> Vec<u8> {
        let t = mean.size()[0];
        let [d0, d1, d2] = shape.map(|d| d as i64);
        let hwc = match self.world_model.config.obs {
            ObsLayout::Flat { .. } => mean.reshape([t, d0, d1, d2]),
            ObsLayout::Image { .. } => mean.squeeze_dim(1).permute([0, 2, 3, 1]),
        };
        let mut values = (hwc + 0.5) * 255.0;
        if self.symbolic {
            values /= f64::from(SYMBOLIC_SCALE);
        }
        let values = values.round().clamp(0.0, 255.0).to_kind(Kind::Uint8);
        Vec::<u8>::try_from(values.flatten(0, -1).to_device(tch::Device::Cpu))
            .expect("u8 observations")
    }
}

#[cfg(test)]
mod tests {
    use super::Reconstruction;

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
}
