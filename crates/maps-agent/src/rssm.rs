//! The recurrent state-space model: deterministic GRU state `h` and stochastic categorical
//! state `z` (spec §2).

use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::dist::{sample_index, sample_onehot, sample_onehot_st, straight_through};
use crate::nets::gru::GruValues;
use crate::nets::{Compute, LayerNormGru, Linear, OneHotTable, PreparedLinear};

mod fused;
mod tape;
pub use tape::Tape;

/// Sizes of the RSSM.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RssmSizes {
    pub hidden: i64,
    pub deter: i64,
    pub stoch: i64,
    pub classes: i64,
    pub actions: i64,
    pub embed: i64,
}

impl RssmSizes {
    /// Width of the flattened stochastic state.
    pub fn stoch_flat(&self) -> i64 {
        self.stoch * self.classes
    }

    /// Width of the features `[z flat, h]` that the heads read.
    pub fn feat(&self) -> i64 {
        self.stoch_flat() + self.deter
    }
}

/// A batch of model states.
#[derive(Debug)]
pub struct State {
    /// `[N, deter]`.
    pub deter: Tensor,
    /// `[N, stoch·classes]` one-hot samples (straight-through where they came from logits).
    pub stoch: Tensor,
}

impl State {
    /// The all-zero initial state.
    pub fn zeros(n: i64, sizes: &RssmSizes, device: tch::Device) -> Self {
        State {
            deter: Tensor::zeros([n, sizes.deter], (tch::Kind::Float, device)),
            stoch: Tensor::zeros([n, sizes.stoch_flat()], (tch::Kind::Float, device)),
        }
    }

    /// `[z flat, h]`.
    pub fn feat(&self) -> Tensor {
        Tensor::cat(&[&self.stoch, &self.deter], -1)
    }

    pub fn detach(&self) -> Self {
        State {
            deter: self.deter.detach(),
            stoch: self.stoch.detach(),
        }
    }
}

/// What [`Rssm::observe`] returns for a whole sequence (time-major).
#[derive(Debug)]
pub struct Observed {
    /// `[T, B, deter]`.
    pub deter: Tensor,
    /// `[T, B, stoch·classes]` posterior samples.
    pub stoch: Tensor,
    /// `[T, B, stoch, classes]`.
    pub post_logits: Tensor,
    /// `[T, B, stoch, classes]`.
    pub prior_logits: Tensor,
}

impl Observed {
    /// `[T, B, feat]`.
    pub fn feat(&self) -> Tensor {
        Tensor::cat(&[&self.stoch, &self.deter], -1)
    }
}

/// The `img_in` columns and GRU weights prepared once for a whole imagination.
#[derive(Debug)]
pub struct ImagWeights {
    img_in: OneHotTable,
    gru: PreparedLinear,
}

/// Parameters: `img_in`, `gru.{linear,norm}`, `prior.{hidden,logits}`,
/// `posterior.{hidden,logits}`.
#[derive(Debug)]
pub struct Rssm {
    pub sizes: RssmSizes,
    img_in: Linear,
    gru: LayerNormGru,
    prior_hidden: Linear,
    prior_logits: Linear,
    post_hidden: Linear,
    post_logits: Linear,
}

impl Rssm {
    pub fn new(p: &Path, sizes: RssmSizes, layer_norm_eps: f64, compute: Compute) -> Self {
        let s = sizes;
        let prior = p / "prior";
        let post = p / "posterior";
        Rssm {
            img_in: Linear::new(
                &(p / "img_in"),
                s.stoch_flat() + s.actions,
                s.hidden,
                compute,
            ),
            gru: LayerNormGru::new(&(p / "gru"), s.hidden, s.deter, layer_norm_eps, compute),
            prior_hidden: Linear::new(&(&prior / "hidden"), s.deter, s.hidden, compute),
            prior_logits: Linear::new(&(&prior / "logits"), s.hidden, s.stoch_flat(), compute),
            post_hidden: Linear::new(&(&post / "hidden"), s.deter + s.embed, s.hidden, compute),
            post_logits: Linear::new(&(&post / "logits"), s.hidden, s.stoch_flat(), compute),
            sizes,
        }
    }

    /// Prior logits from deterministic states.
    ///
    /// # Shapes
    /// `deter: [..., deter]` → `[..., stoch, classes]`.
    pub fn prior(&self, deter: &Tensor) -> Tensor {
        let h = self.prior_hidden.forward(deter).elu();
        self.unflatten(self.prior_logits.forward(&h))
    }

    fn unflatten(&self, logits: Tensor) -> Tensor {
        let mut shape = logits.size();
        shape.pop();
        shape.extend([self.sizes.stoch, self.sizes.classes]);
        logits.reshape(shape)
    }

    /// The deterministic transition `h_t = GRU(ELU(img_in([z_{t-1}, a_{t-1}])), h_{t-1})`.
    ///
    /// # Shapes
    /// `prev.stoch: [N, S·C]`, `prev.deter: [N, D]`, `action: [N, A]` → `[N, D]`.
    pub fn deter_step(&self, prev: &State, action: &Tensor) -> Tensor {
        let x = self
            .img_in
            .forward(&Tensor::cat(&[&prev.stoch, action], -1))
            .elu();
        self.gru.forward(&x, &prev.deter)
    }

    /// The class index of each group of a one-hot stochastic state.
    ///
    /// # Shapes
    /// `stoch: [..., S·C]` → `[..., S]` (int64).
    pub fn stoch_index(&self, stoch: &Tensor) -> Tensor {
        let mut shape = stoch.size();
        shape.pop();
        shape.extend([self.sizes.stoch, self.sizes.classes]);
        stoch.reshape(shape).argmax(-1, false)
    }

    /// The one-hot stochastic state of class indices.
    ///
    /// # Shapes
    /// `index: [..., S]` → `[..., S·C]`.
    pub fn stoch_onehot(&self, index: &Tensor) -> Tensor {
        index
            .one_hot(self.sizes.classes)
            .to_kind(Kind::Float)
            .flatten(-2, -1)
    }

    /// What [`Self::img_step_index`] reuses from step to step.
    pub fn imagination_weights(&self) -> ImagWeights {
        ImagWeights {
            img_in: self
                .img_in
                .onehot_table(self.sizes.stoch, self.sizes.classes),
            gru: self.gru.linear.prepare(),
        }
    }

    /// One imagination step without gradients: transition, then a sample from the prior. The
    /// stochastic state is given by its class indices, and `img_in` reads it by look-up (see
    /// [`Linear::forward_onehot`]): the same values as the dense one-hot product.
    ///
    /// # Shapes
    /// `deter: [N, D]`, `index: [N, S]`, `action: [N, A]`, `uniform: [N, S]` →
    /// `([N, D], [N, S])`.
    pub fn img_step_index(
        &self,
        weights: &ImagWeights,
        deter: &Tensor,
        index: &Tensor,
        action: &Tensor,
        uniform: &Tensor,
    ) -> (Tensor, Tensor) {
        let x = self
            .img_in
            .forward_onehot(&weights.img_in, index, action)
            .elu();
        let deter = self.gru.forward_prepared(&weights.gru, &x, deter);
        let probs = self.prior(&deter).softmax(-1, Kind::Float);
        (deter, sample_index(&probs, uniform))
    }

    /// One observation step: transition, then a sample from the posterior given the embedding.
    /// Returns the posterior state and its logits `[N, S, C]`.
    pub fn obs_step(
        &self,
        prev: &State,
        action: &Tensor,
        embed: &Tensor,
        uniform: &Tensor,
    ) -> (State, Tensor) {
        let deter = self.deter_step(prev, action);
        let h = self
            .post_hidden
            .forward(&Tensor::cat(&[&deter, embed], -1))
            .elu();
        let logits = self.unflatten(self.post_logits.forward(&h));
        let n = deter.size()[0];
        let stoch = sample_onehot_st(&logits, uniform).reshape([n, self.sizes.stoch_flat()]);
        (State { deter, stoch }, logits)
    }

    /// Filters a sequence from the zero state. Where `is_first[t, b]` is 1 the previous state
    /// and previous action are reset to zero before step `t`, so sequences may cross episode
    /// boundaries.
    ///
    /// The parts of `img_in` and `posterior.hidden` that read the action and the embedding do
    /// not depend on the recurrence; they are computed for the whole sequence at once, and the
    /// prior (not needed inside the recurrence) after the loop. Gradients flow by autograd;
    /// [`Self::observe_taped`] computes the same pass with a hand-written backward.
    ///
    /// # Shapes
    /// `embed: [T, B, E]`, `action: [T, B, A]` (one-hot), `is_first: [T, B]` (0/1),
    /// `uniform: [T, B, S]`.
    pub fn observe(
        &self,
        embed: &Tensor,
        action: &Tensor,
        is_first: &Tensor,
        uniform: &Tensor,
    ) -> Observed {
        let s = self.sizes;
        let w = self.sequence_weights(embed, action, is_first);
        let b = embed.size()[1];
        let mut state = State::zeros(b, &s, embed.device());
        let (mut deters, mut stochs, mut logits) = (vec![], vec![], vec![]);
        for t in 0..w.len() {
            let v = self.filter_step(&w, t, &state, &uniform.get(t as i64));
            let flat = [b, s.stoch_flat()];
            let stoch = straight_through(&v.onehot, &v.probs.reshape(flat));
            deters.push(v.gru.out.shallow_clone());
            stochs.push(stoch.shallow_clone());
            logits.push(v.logits);
            state = State {
                deter: v.gru.out,
                stoch,
            };
        }
        let deter = Tensor::stack(&deters, 0);
        let prior_logits = self.prior(&deter);
        Observed {
            deter,
            stoch: Tensor::stack(&stochs, 0),
            post_logits: Tensor::stack(&logits, 0),
            prior_logits,
        }
    }

    /// What the observation pass computes once per sequence (see [`Self::observe`]).
    fn sequence_weights(&self, embed: &Tensor, action: &Tensor, is_first: &Tensor) -> SeqWeights {
        let s = self.sizes;
        let keep = (is_first.neg() + 1.0).unsqueeze(-1);
        let action = action * &keep;
        // Steps where some sequence starts a new episode (read once on the host); elsewhere
        // the state needs no masking.
        let resets: Vec<bool> = Vec::<f32>::try_from(
            is_first
                .sum_dim_intlist(1, false, Kind::Float)
                .to_device(tch::Device::Cpu),
        )
        .expect("is_first counts")
        .into_iter()
        .map(|c| c > 0.0)
        .collect();
        SeqWeights {
            action_part: self
                .img_in
                .forward_cols(&action, s.stoch_flat(), s.actions, true),
            embed_part: self.post_hidden.forward_cols(embed, s.deter, s.embed, true),
            stoch_w: self.img_in.cols_t(0, s.stoch_flat()),
            deter_w: self.post_hidden.cols_t(0, s.deter),
            gru: self.gru.linear.prepare(),
            post_logits: self.post_logits.prepare(),
            action,
            keep,
            resets,
        }
    }

    /// One step of the observation pass from `prev` (reset first where `is_first`).
    fn filter_step(&self, w: &SeqWeights, t: usize, prev: &State, uniform: &Tensor) -> ObsStep {
        let s = self.sizes;
        let (prev_stoch, prev_deter) = if t > 0 && w.resets[t] {
            let keep = w.keep.get(t as i64);
            (&prev.stoch * &keep, &prev.deter * &keep)
        } else {
            (prev.stoch.shallow_clone(), prev.deter.shallow_clone())
        };
        let t = t as i64;
        let x = self
            .img_in
            .addmm_cols(&w.action_part.get(t), &prev_stoch, &w.stoch_w)
            .elu();
        let xh = Tensor::cat(&[&x, &prev_deter], -1);
        let gru = self.gru.cell(&w.gru.forward(&xh), &prev_deter);
        let hp = self
            .post_hidden
            .addmm_cols(&w.embed_part.get(t), &gru.out, &w.deter_w)
            .elu();
        let b = hp.size()[0];
        let logits = w.post_logits.forward(&hp).reshape([b, s.stoch, s.classes]);
        let probs = logits.softmax(-1, Kind::Float);
        let onehot = tch::no_grad(|| sample_onehot(&probs, uniform)).reshape([b, s.stoch_flat()]);
        ObsStep {
            prev_stoch,
            prev_deter,
            x,
            xh,
            gru,
            hp,
            logits,
            probs,
            onehot,
        }
    }
}

/// What [`Rssm::observe`] computes once per sequence.
struct SeqWeights {
    /// `img_in`'s action part with its bias, `[T, B, hidden]`.
    action_part: Tensor,
    /// `posterior.hidden`'s embedding part with its bias, `[T, B, hidden]`.
    embed_part: Tensor,
    stoch_w: Tensor,
    deter_w: Tensor,
    gru: PreparedLinear,
    post_logits: PreparedLinear,
    /// The actions with the first step of each episode zeroed, `[T, B, A]`.
    action: Tensor,
    /// `1 − is_first`, `[T, B, 1]`.
    keep: Tensor,
    /// Whether some sequence starts an episode at step `t`.
    resets: Vec<bool>,
}

impl SeqWeights {
    fn len(&self) -> usize {
        self.resets.len()
    }
}

/// One step of the observation pass: what the taped backward reads.
#[derive(Debug)]
struct ObsStep {
    /// The previous state after the reset, `[B, S·C]` and `[B, D]`.
    prev_stoch: Tensor,
    prev_deter: Tensor,
    /// `ELU(img_in([z, a]))`, `[B, hidden]`, and `[x, h]`, the GRU's input.
    x: Tensor,
    xh: Tensor,
    gru: GruValues,
    /// `ELU(posterior.hidden([h', e]))`, `[B, hidden]`.
    hp: Tensor,
    /// `[B, S, C]`.
    logits: Tensor,
    probs: Tensor,
    /// The sample, `[B, S·C]`.
    onehot: Tensor,
}
