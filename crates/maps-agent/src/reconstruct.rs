//! What the world model makes of sequences: [`Agent::reconstruct`] for DreamerV2 (the zero-shot
//! reconstruction figure of thesis Appendix A.3, TensorBoard's open-loop image). The posterior
//! reconstruction decodes the states filtered from every observation; the open-loop prediction
//! observes the first `context` steps, then imagines the rest from the prior with the
//! sequence's own actions and decodes that ([`Reconstruction`]).
//!
//! [`Agent::reconstruct`]: maps_experiment::Agent::reconstruct

use maps_experiment::reconstruction::Reconstruction;
use maps_replay::SequenceBatch;
use tch::{Kind, Tensor};

use crate::agent::{derive_seed, scale_symbolic, Dreamer, PURPOSE_RECONSTRUCT, SYMBOLIC_SCALE};
use crate::rssm::State;
use crate::world_model::{ObsLayout, WorldModelBatch};

impl Dreamer {
    /// Every sequence of `batch` reconstructed alone (see the module docs), so that a
    /// sequence's reconstruction does not depend on the others: [`Agent::reconstruct`]'s body.
    /// Deterministic given the agent's seed: the posterior samples are drawn after libtorch's
    /// generator is seeded from (seed, reconstruct), the prior's states are its modes. Acting
    /// and updates reseed the generator before they draw, so nothing that trains the agent
    /// sees that this ran.
    ///
    /// [`Agent::reconstruct`]: maps_experiment::Agent::reconstruct
    pub(crate) fn reconstructions(
        &self,
        batch: &SequenceBatch,
        context: usize,
    ) -> Vec<Reconstruction> {
        (0..batch.batch)
            .map(|i| self.reconstruct_one(&batch.sequence(i), context))
            .collect()
    }

    /// Reconstructs sequence 0 of `batch`.
    fn reconstruct_one(&self, batch: &SequenceBatch, context: usize) -> Reconstruction {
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
