//! The world model: encoder, RSSM, decoder, reward and discount heads, and its loss (spec §2).

use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::dist::{bernoulli_log_prob, categorical_kl, normal_log_prob};
use crate::nets::{Compute, ConvDecoder, ConvEncoder, Mlp};
use crate::rssm::{Observed, Rssm, RssmSizes, Tape};

mod heads;
mod kl;

/// How observations enter the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObsLayout {
    /// Any u8 array flattened to `len` values (MiniGrid's symbolic 7×7×3 → 147).
    Flat { len: i64 },
    /// An HWC u8 image, fed to the networks as CHW.
    Image {
        height: i64,
        width: i64,
        channels: i64,
    },
}

impl ObsLayout {
    /// Values in one observation.
    pub fn len(&self) -> i64 {
        match *self {
            ObsLayout::Flat { len } => len,
            ObsLayout::Image {
                height,
                width,
                channels,
            } => height * width * channels,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Architecture of the world model.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldModelConfig {
    pub obs: ObsLayout,
    pub actions: i64,
    pub rssm: maps_config::RssmConfig,
    pub encoder: maps_config::EncoderConfig,
    pub decoder: maps_config::DecoderConfig,
    pub heads: maps_config::HeadsConfig,
}

/// Weights and constants of the world-model loss.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldModelLossConfig {
    pub loss: maps_config::LossConfig,
    /// γ: the discount head learns `γ · (1 − is_terminal)`.
    pub discount: f64,
}

#[derive(Debug)]
enum Encoder {
    Mlp(Mlp),
    Conv(ConvEncoder),
}

#[derive(Debug)]
enum Decoder {
    Mlp(Mlp),
    Conv(ConvDecoder),
}

/// The tensors of one training batch, batch-major as in [`maps_replay::SequenceBatch`].
#[derive(Debug)]
pub struct WorldModelBatch {
    /// `[B, T, obs...]` u8 (`obs...` = the observation's three dimensions).
    pub obs: Tensor,
    /// `[B, T, A]` one-hot (all-zero rows are fine where `is_first`).
    pub action: Tensor,
    /// `[B, T]` raw rewards.
    pub reward: Tensor,
    /// `[B, T]` 0/1.
    pub is_first: Tensor,
    /// `[B, T]` 0/1.
    pub is_terminal: Tensor,
}

impl WorldModelBatch {
    /// Copies a replay batch to `device`.
    pub fn from_batch(
        batch: &maps_replay::SequenceBatch,
        actions: i64,
        device: tch::Device,
    ) -> Self {
        let (b, t) = (batch.batch as i64, batch.length as i64);
        let [d0, d1, d2] = batch.obs_shape.map(|d| d as i64);
        let obs = Tensor::from_slice(&batch.obs)
            .reshape([b, t, d0, d1, d2])
            .to_device(device);
        let index: Vec<i64> = batch.action.iter().map(|&a| a as i64).collect();
        let action = Tensor::from_slice(&index)
            .reshape([b, t])
            .to_device(device)
            .one_hot(actions)
            .to_kind(Kind::Float);
        let flags = |v: &[bool]| {
            let f: Vec<f32> = v.iter().map(|&x| f32::from(u8::from(x))).collect();
            Tensor::from_slice(&f).reshape([b, t]).to_device(device)
        };
        WorldModelBatch {
            obs,
            action,
            reward: Tensor::from_slice(&batch.reward)
                .reshape([b, t])
                .to_device(device),
            is_first: flags(&batch.is_first),
            is_terminal: flags(&batch.is_terminal),
        }
    }
}

/// Everything the world-model loss computed, time-major.
#[derive(Debug)]
pub struct WorldModelOutput {
    /// The scalar model loss.
    pub loss: Tensor,
    /// The balanced KL loss term (before `kl_scale`).
    pub kl_loss: Tensor,
    /// Mean `KL(post ‖ prior)` summed over the stochastic variables.
    pub kl_value: Tensor,
    /// Negative log-likelihoods (means over batch and time).
    pub image_loss: Tensor,
    pub reward_loss: Tensor,
    pub discount_loss: Tensor,
    /// The same per step, `[T, B]`, for [`WorldModelOutput::per_sequence`], and each step's
    /// `KL(post ‖ prior)` summed over the stochastic variables (detached).
    nll: [Tensor; 3],
    kl_steps: Tensor,
    /// The posterior states.
    pub post: Observed,
    /// The reward head's mean (in the transformed scale) and the discount head's Bernoulli
    /// mean, `[T, B]`, detached: what the model believes of the batch (`crate::beliefs`).
    pub reward_pred: Tensor,
    pub discount_prob: Tensor,
    /// The RSSM's hand-written backward, where the loss was computed with it.
    tape: Option<Tape>,
}

impl WorldModelOutput {
    /// Each sequence's loss terms, averaged over its steps and detached: `image_loss`,
    /// `reward_loss`, `discount_loss` (negative log-likelihoods) and `model_kl`
    /// (`KL(post ‖ prior)` summed over the stochastic variables). MAPS reports them per
    /// augmentation.
    ///
    /// # Shapes
    /// Each `[B]`.
    pub fn per_sequence(&self) -> Vec<(&'static str, Tensor)> {
        let over_time = |t: &Tensor| t.detach().mean_dim(0, false, Kind::Float);
        let [image, reward, discount] = &self.nll;
        vec![
            ("image_loss", over_time(image)),
            ("reward_loss", over_time(reward)),
            ("discount_loss", over_time(discount)),
            ("model_kl", over_time(&self.kl_steps)),
        ]
    }
}

/// Encoder (`encoder`), RSSM (`rssm`), decoder (`decoder`), reward and discount heads
/// (`reward`, `discount`).
#[derive(Debug)]
pub struct WorldModel {
    pub config: WorldModelConfig,
    encoder: Encoder,
    pub rssm: Rssm,
    decoder: Decoder,
    pub reward: Mlp,
    pub discount: Mlp,
    /// Whether [`Self::loss`] runs the RSSM with its hand-written backward
    /// ([`Rssm::observe_taped`]): in f32. Mixed precision keeps autograd.
    taped: bool,
}

impl WorldModel {
    pub fn new(p: &Path, config: &WorldModelConfig, compute: Compute) -> Self {
        let c = config;
        let enc_p = p / "encoder";
        let (encoder, embed) = match (c.encoder.kind, c.obs) {
            (
                maps_config::EncoderKind::Conv,
                ObsLayout::Image {
                    height, channels, ..
                },
            ) => {
                let e = ConvEncoder::new(
                    &enc_p,
                    channels,
                    height,
                    c.encoder.conv_depth as i64,
                    &c.encoder.conv_kernels,
                    compute,
                );
                let size = e.embed_size();
                (Encoder::Conv(e), size)
            }
            _ => {
                let units = c.encoder.mlp_units as i64;
                let e = Mlp::new(
                    &enc_p,
                    c.obs.len(),
                    c.encoder.mlp_layers,
                    units,
                    None,
                    compute,
                );
                let size = if c.encoder.mlp_layers == 0 {
                    c.obs.len()
                } else {
                    units
                };
                (Encoder::Mlp(e), size)
            }
        };
        let sizes = RssmSizes {
            hidden: c.rssm.hidden as i64,
            deter: c.rssm.deter as i64,
            stoch: c.rssm.stoch as i64,
            classes: c.rssm.classes as i64,
            actions: c.actions,
            embed,
        };
        let rssm = Rssm::new(&(p / "rssm"), sizes, c.rssm.layer_norm_eps, compute);
        let feat = sizes.feat();
        let dec_p = p / "decoder";
        let decoder = match (&encoder, c.obs) {
            (Encoder::Conv(_), ObsLayout::Image { channels, .. }) => {
                Decoder::Conv(ConvDecoder::new(
                    &dec_p,
                    feat,
                    channels,
                    c.decoder.conv_depth as i64,
                    &c.decoder.conv_kernels,
                    compute,
                ))
            }
            _ => Decoder::Mlp(Mlp::new(
                &dec_p,
                feat,
                c.decoder.mlp_layers,
                c.decoder.mlp_units as i64,
                Some(c.obs.len()),
                compute,
            )),
        };
        let (layers, units) = (c.heads.layers, c.heads.units as i64);
        let reward = Mlp::new(&(p / "reward"), feat, layers, units, Some(1), compute);
        let discount = Mlp::new(&(p / "discount"), feat, layers, units, Some(1), compute);
        WorldModel {
            config: c.clone(),
            encoder,
            rssm,
            decoder,
            reward,
            discount,
            taped: compute == Compute::F32,
        }
    }

    /// `x / 255 − 0.5`, time-major, in the layout the encoder reads.
    ///
    /// # Shapes
    /// `obs: [B, T, d0, d1, d2]` u8 → `[T, B, len]` (flat) or `[T, B, C, H, W]` (image).
    pub fn preprocess(&self, obs: &Tensor) -> Tensor {
        let x = obs.transpose(0, 1).to_kind(Kind::Float) / 255.0 - 0.5;
        match self.config.obs {
            ObsLayout::Flat { .. } => x.flatten(2, -1),
            ObsLayout::Image { .. } => x.permute([0, 1, 4, 2, 3]).contiguous(),
        }
    }

    /// # Shapes
    /// preprocessed `[T, B, ...]` → `[T, B, embed]`.
    pub fn encode(&self, x: &Tensor) -> Tensor {
        match &self.encoder {
            Encoder::Mlp(m) => m.forward(x),
            Encoder::Conv(c) => {
                let (t, b) = (x.size()[0], x.size()[1]);
                c.forward(&x.flatten(0, 1)).reshape([t, b, -1])
            }
        }
    }

    /// Mean of the observation distribution.
    ///
    /// # Shapes
    /// `feat: [T, B, F]` → `[T, B, ...]` like [`Self::preprocess`].
    pub fn decode(&self, feat: &Tensor) -> Tensor {
        match &self.decoder {
            Decoder::Mlp(m) => m.forward(feat),
            Decoder::Conv(c) => {
                let (t, b) = (feat.size()[0], feat.size()[1]);
                let img = c.forward(&feat.flatten(0, 1));
                let mut shape = vec![t, b];
                shape.extend(&img.size()[1..]);
                img.reshape(shape)
            }
        }
    }

    /// The world-model loss on a batch. `uniform` `[T, B, S]` is the noise of the posterior
    /// samples.
    pub fn loss(
        &self,
        batch: &WorldModelBatch,
        uniform: &Tensor,
        cfg: &WorldModelLossConfig,
    ) -> WorldModelOutput {
        let l = &cfg.loss;
        let x = self.preprocess(&batch.obs);
        let embed = self.encode(&x);
        let tm = |t: &Tensor| t.transpose(0, 1);
        let (action, is_first) = (tm(&batch.action), tm(&batch.is_first));
        let (post, tape) = if self.taped {
            let (post, tape) = self.rssm.observe_taped(&embed, &action, &is_first, uniform);
            (post, Some(tape))
        } else {
            (self.rssm.observe(&embed, &action, &is_first, uniform), None)
        };
        let mut hand = HandGrads::default();
        let (kl_loss, kl_value, kl_steps) = self.kl_loss(&post, l, &mut hand);
        let feat = post.feat();

        let image_nll = match &self.decoder {
            Decoder::Mlp(m) => {
                self.head_nll(m, &feat, &x, true, l.image_scale, &mut hand)
                    .0
            }
            Decoder::Conv(_) => {
                let mean = self.decode(&feat);
                let event_dims: Vec<i64> = (2..x.dim() as i64).collect();
                -normal_log_prob(&mean, &x).sum_dim_intlist(
                    event_dims.as_slice(),
                    false,
                    Kind::Float,
                )
            }
        };
        let image_loss = image_nll.mean(Kind::Float);

        let reward = tm(&batch.reward);
        let reward = match l.reward_transform {
            maps_config::RewardTransform::Tanh => reward.tanh(),
            maps_config::RewardTransform::None => reward,
        };
        let (reward_nll, reward_pred) = self.head_nll(
            &self.reward,
            &feat,
            &reward.unsqueeze(-1),
            true,
            l.reward_scale,
            &mut hand,
        );
        let reward_pred = reward_pred.squeeze_dim(-1);
        let reward_loss = reward_nll.mean(Kind::Float);

        let disc_target = (tm(&batch.is_terminal).neg() + 1.0) * cfg.discount;
        let (discount_nll, disc_logits) = self.head_nll(
            &self.discount,
            &feat,
            &disc_target.unsqueeze(-1),
            false,
            l.discount_scale,
            &mut hand,
        );
        let disc_logits = disc_logits.squeeze_dim(-1);
        let discount_loss = discount_nll.mean(Kind::Float);

        let loss = &kl_loss * l.kl_scale
            + &image_loss * l.image_scale
            + &reward_loss * l.reward_scale
            + &discount_loss * l.discount_scale;
        let loss = match hand.surrogate(&feat) {
            Some(grads) => loss + grads,
            None => loss,
        };
        WorldModelOutput {
            loss,
            kl_loss,
            kl_value,
            image_loss,
            reward_loss,
            discount_loss,
            nll: [image_nll, reward_nll, discount_nll],
            kl_steps,
            post,
            reward_pred: reward_pred.detach(),
            discount_prob: disc_logits.detach().sigmoid(),
            tape,
        }
    }

    /// [`kl_balance`] of the posterior states: the loss, the mean KL and each step's KL. In f32
    /// on the CPU by hand ([`kl::kl_balance_pass`]), its gradients going to `hand`.
    fn kl_loss(
        &self,
        post: &Observed,
        l: &maps_config::LossConfig,
        hand: &mut HandGrads,
    ) -> (Tensor, Tensor, Tensor) {
        let (a, b) = (&post.post_logits, &post.prior_logits);
        let by_hand = self
            .taped
            .then(|| kl::kl_balance_pass(a, b, l.kl_balance, l.kl_free));
        match by_hand.flatten() {
            Some(pass) => {
                hand.terms.push((a.shallow_clone(), pass.g_post));
                hand.terms.push((b.shallow_clone(), pass.g_prior));
                (pass.loss, pass.value, pass.per_step)
            }
            None => kl_balance(a, b, l.kl_balance, l.kl_free),
        }
    }

    /// A head's negative log-likelihood per step `[T, B]` and its output `[T, B, O]` for a
    /// target `[T, B, O]` (a unit-variance normal, or a Bernoulli of the output's logits). In
    /// f32 on the CPU the head runs with its hand-written backward ([`heads::head_pass`]): the
    /// returned values carry no autograd graph and the gradients of `scale · mean nll` go to
    /// `hand`; elsewhere autograd records the head.
    fn head_nll(
        &self,
        mlp: &Mlp,
        feat: &Tensor,
        target: &Tensor,
        normal: bool,
        scale: f64,
        hand: &mut HandGrads,
    ) -> (Tensor, Tensor) {
        let size = target.size();
        let (t, b) = (size[0], size[1]);
        let rows = |x: &Tensor| x.reshape([t * b, -1]);
        let by_hand = self.taped.then(|| {
            let flat = rows(target);
            let likelihood = if normal {
                heads::Likelihood::Normal(&flat)
            } else {
                heads::Likelihood::Bernoulli(&flat)
            };
            heads::head_pass(mlp, &rows(feat), likelihood, scale, feat.requires_grad())
        });
        if let Some(Some(pass)) = by_hand {
            hand.add(pass.g_input, pass.grads);
            return (pass.nll.reshape([t, b]), pass.out.reshape([t, b, -1]));
        }
        let out = mlp.forward(feat);
        let log_prob = if normal {
            normal_log_prob(&out, target)
        } else {
            bernoulli_log_prob(&out, target)
        };
        (-log_prob.sum_dim_intlist(-1, false, Kind::Float), out)
    }

    /// The gradients of `out.loss` into every parameter's `.grad`. Call this, not
    /// `out.loss.backward()`: with the RSSM's hand-written backward, autograd alone stops at
    /// the RSSM's states.
    pub fn backward(&self, out: &WorldModelOutput) {
        out.loss.backward();
        if let Some(tape) = &out.tape {
            tape.backward(&self.rssm);
        }
    }
}

/// The gradients of the parts of the loss that ran by hand ([`heads::head_pass`],
/// [`kl::kl_balance_pass`]), for autograd.
#[derive(Default)]
struct HandGrads {
    /// `dL/d feat`, summed over the heads, `[T·B, F]`.
    feat: Option<Tensor>,
    /// `(x, dL/dx)` for the other tensors: the heads' weights, the logits of the KL.
    terms: Vec<(Tensor, Tensor)>,
}

impl HandGrads {
    fn add(&mut self, g_feat: Option<Tensor>, terms: Vec<(Tensor, Tensor)>) {
        if let Some(g) = g_feat {
            self.feat = Some(match self.feat.take() {
                Some(sum) => sum + g,
                None => g,
            });
        }
        self.terms.extend(terms);
    }

    /// `s − sg(s)` with `s = ⟨feat, dL/d feat⟩ + Σ ⟨x, dL/dx⟩`: zero in value, and the hand-made
    /// gradients under autograd's backward (into the RSSM's leaves, the prior and the heads'
    /// weights).
    fn surrogate(&self, feat: &Tensor) -> Option<Tensor> {
        let mut terms: Vec<Tensor> = self
            .terms
            .iter()
            .filter(|(x, _)| x.requires_grad())
            .map(|(x, g)| (x * g).sum(Kind::Float))
            .collect();
        if let Some(g) = &self.feat {
            terms.push((feat * g.reshape(feat.size())).sum(Kind::Float));
        }
        if terms.is_empty() {
            return None;
        }
        let s = Tensor::stack(&terms, 0).sum(Kind::Float);
        Some(&s - s.detach())
    }
}

/// KL balancing:
/// `balance · max(mean KL(sg(post) ‖ prior), free) + (1 − balance) · max(mean KL(post ‖ sg(prior)), free)`,
/// the KL summed over the stochastic variables and averaged over batch and time (DreamerV2's
/// `free_avg`). Returns the loss, the mean KL value and each step's KL (detached).
///
/// # Shapes
/// `post_logits, prior_logits: [..., S, C]` → two scalars and `[...]`.
pub fn kl_balance(
    post_logits: &Tensor,
    prior_logits: &Tensor,
    balance: f64,
    free: f64,
) -> (Tensor, Tensor, Tensor) {
    let sum_vars = |t: Tensor| t.sum_dim_intlist(-1, false, Kind::Float);
    let train_prior =
        sum_vars(categorical_kl(&post_logits.detach(), prior_logits)).mean(Kind::Float);
    let post_steps = sum_vars(categorical_kl(post_logits, &prior_logits.detach()));
    let train_post = post_steps.mean(Kind::Float);
    let value = train_post.detach();
    let loss = train_prior.clamp_min(free) * balance + train_post.clamp_min(free) * (1.0 - balance);
    (loss, value, post_steps.detach())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_balancing_splits_the_gradient_between_prior_and_posterior() {
        let post = Tensor::from_slice(&[0.3f32, -0.2, 0.5, 0.1])
            .reshape([1, 2, 2])
            .set_requires_grad(true);
        let prior = Tensor::from_slice(&[-0.1f32, 0.4, 0.0, 0.2])
            .reshape([1, 2, 2])
            .set_requires_grad(true);
        let (loss, value, _) = kl_balance(&post, &prior, 0.8, 0.0);
        let kl = categorical_kl(&post, &prior).sum(Kind::Float);
        // The loss value equals the plain KL (both halves have the same value)...
        assert!((loss.double_value(&[]) - kl.double_value(&[])).abs() < 1e-6);
        assert!((value.double_value(&[]) - kl.double_value(&[])).abs() < 1e-6);
        loss.backward();
        let (gpost, gprior) = (post.grad().copy(), prior.grad().copy());
        // ...but the posterior gets 0.2 and the prior 0.8 of the plain KL's gradient.
        let _ = post.grad().zero_();
        let _ = prior.grad().zero_();
        categorical_kl(&post, &prior).sum(Kind::Float).backward();
        let close = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]) < 1e-6;
        assert!(close(&gpost, &(post.grad() * 0.2)));
        assert!(close(&gprior, &(prior.grad() * 0.8)));
    }

    #[test]
    fn free_nats_floor_the_averaged_kl() {
        let post = Tensor::from_slice(&[0.3f32, -0.2]).reshape([1, 1, 2]);
        let prior = Tensor::from_slice(&[0.2f32, -0.1]).reshape([1, 1, 2]);
        let (loss, value, _) = kl_balance(&post, &prior, 0.8, 1.0);
        assert_eq!(loss.double_value(&[]), 1.0);
        assert!(value.double_value(&[]) < 0.1);
    }
}
