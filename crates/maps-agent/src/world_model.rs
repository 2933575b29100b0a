//! The world model: encoder, RSSM, decoder, reward and discount heads, and its loss (spec §2).

use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::dist::{categorical_kl, normal_log_prob};
use crate::nets::cpu;
use crate::nets::dense::{Forward, Layers};
use crate::nets::{Compute, ConvDecoder, ConvEncoder, Mlp};
use crate::rssm::{Observed, Rssm, RssmSizes, Tape};

mod heads;
mod image;
mod kl;

use heads::Likelihood;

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
    /// The gradients of the parts that ran by hand.
    hand: HandGrads,
    /// A tile model's frames and its encoder's first layer, run by hand ([`image`]).
    tiles: Option<TileInput>,
}

/// What the backward pass of a tile encoder's first layer reads: the tile bytes and the
/// layer's output before its activation, a leaf whose `.grad` autograd fills.
#[derive(Debug)]
struct TileInput {
    tiles: Tensor,
    pre: Tensor,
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
                    &crate::nets::conv::layers(&c.encoder.conv_kernels, &c.encoder.conv_strides),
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
                    (
                        c.decoder.conv_start_size as i64,
                        match c.decoder.conv_start_channels {
                            0 => 32 * c.decoder.conv_depth as i64,
                            n => n as i64,
                        },
                    ),
                    &crate::nets::conv::layers(&c.decoder.conv_kernels, &c.decoder.conv_strides),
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
        let tiles = self.tile_layout(&batch.obs);
        // A tile model reads its frames as tile bytes ([`image`]), every other model as images.
        let x = match tiles {
            Some(t) => image::tile_bytes(&batch.obs, t),
            None => self.preprocess(&batch.obs),
        };
        let mut first_layer = None;
        let tm = |t: &Tensor| t.transpose(0, 1);
        let (action, is_first) = (tm(&batch.action), tm(&batch.is_first));
        // The whole loss by hand where every part can run so; else the RSSM by hand (f32) or
        // autograd throughout (mixed precision).
        let by_hand = self.encode_by_hand(&x).and_then(|encoder| {
            let embed = encoder.out().reshape([x.size()[0], x.size()[1], -1]);
            let (post, tape) = self
                .rssm
                .observe_by_hand(&embed, &action, &is_first, uniform)?;
            Some((post, tape, encoder))
        });
        let (post, tape, encoder) = match by_hand {
            Some((post, tape, encoder)) => (post, Some(tape), Some(encoder)),
            None => {
                let embed = match (tiles, &self.encoder) {
                    (Some(t), Encoder::Conv(c)) => {
                        let (b, steps) = (batch.obs.size()[0], batch.obs.size()[1]);
                        let (_, w, bias) = c.first_tile().expect("tile_layout checked it");
                        let pre = image::encode_tiles(&x, w, bias)
                            .expect("tile bytes and f32 weights on the CPU")
                            .set_requires_grad(w.requires_grad());
                        let embed = c.forward_from_first(&pre, (t.rows, t.cols));
                        first_layer = Some(pre);
                        embed.reshape([steps, b, -1])
                    }
                    _ => self.encode(&x),
                };
                if self.taped {
                    let (post, tape) = self.rssm.observe_taped(&embed, &action, &is_first, uniform);
                    (post, Some(tape), None)
                } else {
                    let post = self.rssm.observe(&embed, &action, &is_first, uniform);
                    (post, None, None)
                }
            }
        };
        let mut hand = HandGrads {
            whole: encoder,
            ..HandGrads::default()
        };
        let (kl_loss, kl_value, kl_steps) = self.kl_loss(&post, l, &mut hand);
        let feat = post.feat();

        let image_nll = match &self.decoder {
            Decoder::Mlp(m) => {
                self.head_nll(m, &feat, &x, Likelihood::Normal, l.image_scale, &mut hand)
                    .0
            }
            Decoder::Conv(c) if tiles.is_some() => {
                let t = tiles.expect("the guard");
                let (steps, b) = (feat.size()[0], feat.size()[1]);
                let scale = l.image_scale / (steps * b) as f64;
                let pass = image::tile_nll(c, &feat.flatten(0, 1), &x, t, scale)
                    .expect("tile_layout checked what the tile pass needs");
                hand.add(None, pass.grads);
                pass.nll.reshape([steps, b])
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
            Likelihood::Normal,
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
            Likelihood::Bernoulli,
            l.discount_scale,
            &mut hand,
        );
        let disc_logits = disc_logits.squeeze_dim(-1);
        let discount_loss = discount_nll.mean(Kind::Float);

        let loss = &kl_loss * l.kl_scale
            + &image_loss * l.image_scale
            + &reward_loss * l.reward_scale
            + &discount_loss * l.discount_scale;
        let loss = match hand.surrogate(&post, &feat) {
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
            hand,
            tiles: first_layer.map(|pre| TileInput { tiles: x, pre }),
        }
    }

    /// The tiles a tile model's loss cuts `obs` `[B, T, H, W, C]` into ([`image`]): in f32 on
    /// the CPU, when the encoder's first layer and the decoder's last are tile layers of one
    /// kernel `k` that divides the frame and the decoder's last input has the frame's grid of
    /// tiles. `None` otherwise: the loss then runs the layers on `[N, C, H, W]` images.
    fn tile_layout(&self, obs: &Tensor) -> Option<image::Tiles> {
        let (Encoder::Conv(e), Decoder::Conv(d)) = (&self.encoder, &self.decoder) else {
            return None;
        };
        let ObsLayout::Image { height, width, .. } = self.config.obs else {
            return None;
        };
        let (k, _, _) = e.first_tile()?;
        let (last, _, _) = d.last_tile()?;
        let fits = self.taped
            && obs.device() == tch::Device::Cpu
            && last == k
            && height % k == 0
            && width == height
            && d.hidden_side() == height / k;
        fits.then_some(image::Tiles {
            k,
            rows: height / k,
            cols: width / k,
        })
    }

    /// The encoder by hand ([`Layers`]) where the whole loss can run by hand: f32 on the CPU,
    /// an MLP encoder and decoder.
    fn encode_by_hand(&self, x: &Tensor) -> Option<Forward> {
        let (Encoder::Mlp(m), Decoder::Mlp(_)) = (&self.encoder, &self.decoder) else {
            return None;
        };
        let size = x.size();
        // Where the recurrence will not run fused, the encoder runs through autograd instead.
        (self.taped && self.rssm.fuses())
            .then(|| Layers::of(m).forward(&x.reshape([size[0] * size[1], -1])))
            .flatten()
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
            .then(|| kl::kl_balance_pass(a, b, l.kl_balance, l.kl_free, l.kl_scale));
        match by_hand.flatten() {
            Some(pass) => {
                hand.kl = Some((pass.g_post, pass.g_prior));
                (pass.loss, pass.value, pass.per_step)
            }
            None => kl_balance(a, b, l.kl_balance, l.kl_free),
        }
    }

    /// A head's negative log-likelihood per step `[T, B]` and its output `[T, B, O]` for a
    /// target `[T, B, O]`. In f32 on the CPU the head runs with its hand-written backward
    /// ([`heads::head_pass`]): the returned values carry no autograd graph and the gradients of
    /// `scale · mean nll` go to `hand`; elsewhere autograd records the head.
    fn head_nll(
        &self,
        mlp: &Mlp,
        feat: &Tensor,
        target: &Tensor,
        likelihood: Likelihood,
        scale: f64,
        hand: &mut HandGrads,
    ) -> (Tensor, Tensor) {
        let size = target.size();
        let (t, b) = (size[0], size[1]);
        let rows = |x: &Tensor| x.reshape([t * b, -1]);
        let by_hand = self.taped.then(|| {
            let input_grad = hand.whole.is_some() || feat.requires_grad();
            heads::head_pass(
                mlp,
                &rows(feat),
                &rows(target),
                likelihood,
                scale,
                input_grad,
            )
        });
        if let Some(Some(pass)) = by_hand {
            hand.add(pass.g_input, pass.grads);
            return (pass.nll.reshape([t, b]), pass.out.reshape([t, b, -1]));
        }
        let out = mlp.forward(feat);
        (likelihood.nll(&out, target), out)
    }

    /// The gradients of `out.loss` into every parameter's `.grad`. Call this, not
    /// `out.loss.backward()`: with the RSSM's hand-written backward, autograd alone stops at
    /// the RSSM's states.
    pub fn backward(&self, out: &WorldModelOutput) {
        if let (Some(encoder), Some(tape)) = (&out.hand.whole, &out.tape) {
            return self.backward_by_hand(out, encoder, tape);
        }
        out.loss.backward();
        if let Some(tape) = &out.tape {
            tape.backward(&self.rssm);
        }
        if let (Some(t), Encoder::Conv(c)) = (&out.tiles, &self.encoder) {
            let g_pre = t.pre.grad();
            if let (true, Some((_, w, b))) = (g_pre.defined(), c.first_tile()) {
                let (g_w, g_b) = image::encoder_tile_grads(&t.tiles, &g_pre, w)
                    .expect("tile bytes and f32 gradients on the CPU");
                add_to_grads([(w.shallow_clone(), g_w), (b.shallow_clone(), g_b)].iter());
            }
        }
    }

    /// [`Self::backward`] of a loss computed entirely by hand: the heads' and the KL's
    /// gradients at the states, through the prior and the recurrence ([`Tape::backward_by_hand`])
    /// and the encoder, added to each weight's `.grad` without autograd.
    fn backward_by_hand(&self, out: &WorldModelOutput, encoder: &Forward, tape: &Tape) {
        let hand = &out.hand;
        let (g_feat, (g_post, g_prior)) = match (&hand.feat, &hand.kl) {
            (Some(f), Some(kl)) => (f, kl),
            _ => panic!("a loss by hand has the heads' and the KL's gradients"),
        };
        let (stoch, deter) = (&out.post.stoch, &out.post.deter);
        let sc = self.rssm.sizes.stoch_flat();
        let g_stoch = g_feat.narrow(1, 0, sc).reshape(stoch.size());
        let g_deter = g_feat
            .narrow(1, sc, self.rssm.sizes.deter)
            .reshape(deter.size());
        let (rssm, g_embed) =
            tape.backward_by_hand(&self.rssm, (&g_deter, &g_stoch), (g_post, g_prior));
        let Encoder::Mlp(m) = &self.encoder else {
            unreachable!("a loss by hand has an MLP encoder")
        };
        let rows = encoder.input.size()[0];
        let g_embed = g_embed.reshape([rows, -1]).contiguous();
        let (_, enc) = Layers::of(m).backward(encoder, g_embed, false);
        add_to_grads(hand.params.iter().chain(&rssm).chain(&enc));
    }
}

/// The gradients of the parts of the loss that ran by hand ([`heads::head_pass`],
/// [`kl::kl_balance_pass`]).
#[derive(Debug, Default)]
struct HandGrads {
    /// The encoder's pass when the whole loss ran by hand ([`WorldModel::encode_by_hand`]).
    whole: Option<Forward>,
    /// `dL/d feat`, summed over the heads, `[T·B, F]`.
    feat: Option<Tensor>,
    /// `dL/d post_logits` and `dL/d prior_logits`, `[T, B, S, C]`.
    kl: Option<(Tensor, Tensor)>,
    /// `(weight, dL/d weight)` for the heads' weights.
    params: Vec<(Tensor, Tensor)>,
}

impl HandGrads {
    fn add(&mut self, g_feat: Option<Tensor>, params: Vec<(Tensor, Tensor)>) {
        if let Some(g) = g_feat {
            self.feat = Some(match self.feat.take() {
                Some(sum) => sum + g,
                None => g,
            });
        }
        self.params.extend(params);
    }

    /// Where only some parts ran by hand: `s − sg(s)` with `s = ⟨feat, dL/d feat⟩ + ⟨logits,
    /// dL/d logits⟩ + Σ ⟨p, dL/dp⟩`, zero in value, that hands their gradients to autograd's
    /// backward (into the RSSM's leaves, the prior and the heads' weights). `None` when
    /// nothing ran by hand, or everything did ([`WorldModel::backward`] takes it from there).
    fn surrogate(&self, post: &Observed, feat: &Tensor) -> Option<Tensor> {
        if self.whole.is_some() {
            return None;
        }
        let mut pairs: Vec<(&Tensor, &Tensor)> = self.params.iter().map(|(p, g)| (p, g)).collect();
        if let Some((g_post, g_prior)) = &self.kl {
            pairs.push((&post.post_logits, g_post));
            pairs.push((&post.prior_logits, g_prior));
        }
        let g_feat = self.feat.as_ref().map(|g| g.reshape(feat.size()));
        if let Some(g) = &g_feat {
            pairs.push((feat, g));
        }
        let terms: Vec<Tensor> = pairs
            .into_iter()
            .filter(|(x, _)| x.requires_grad())
            .map(|(x, g)| (x * g).sum(Kind::Float))
            .collect();
        if terms.is_empty() {
            return None;
        }
        let s = Tensor::stack(&terms, 0).sum(Kind::Float);
        Some(&s - s.detach())
    }
}

/// Adds each `g` to `p`'s `.grad` (frozen weights take none). A weight whose `.grad` is not
/// allocated yet (before its first optimizer step) gets it from autograd, through one
/// backward of `Σ ⟨p, g⟩`.
fn add_to_grads<'a>(grads: impl Iterator<Item = &'a (Tensor, Tensor)>) {
    let mut first = Vec::new();
    for (p, g) in grads.filter(|(p, _)| p.requires_grad()) {
        let mut grad = p.grad();
        if grad.defined() {
            if !add_in_place(&mut grad, g) {
                let _ = tch::no_grad(|| grad.g_add_(g));
            }
        } else {
            first.push((p * g).sum(Kind::Float));
        }
    }
    if !first.is_empty() {
        Tensor::stack(&first, 0).sum(Kind::Float).backward();
    }
}

/// `sum += g` in one pass over contiguous CPU f32 memory of the same shape (`false`
/// otherwise, nothing done): the same sums as libtorch's `add_`.
fn add_in_place(sum: &mut Tensor, g: &Tensor) -> bool {
    if sum.size() != g.size() {
        return false;
    }
    // SAFETY: a weight's gradient is a tensor of its own, which no op uses meanwhile.
    match (unsafe { cpu::floats_in_place(sum) }, cpu::floats(g)) {
        (Some(sum), Some(g)) => {
            sum.iter_mut().zip(g).for_each(|(s, &g)| *s += g);
            true
        }
        _ => false,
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
    use tch::nn::VarStore;
    use tch::Device;

    type Case = (
        VarStore,
        WorldModel,
        WorldModelBatch,
        Tensor,
        WorldModelLossConfig,
    );

    /// A small world model (MicroGrid's, or a small Atari one on 64×64×3 images), a batch with
    /// an episode reset inside it, and the noise.
    /// The model kinds of the tests: an MLP model (MicroGrid's), DreamerV2's convolutions
    /// (Atari's) and tile layers (`macrogrid-cpu`'s), the last two small, on 64×64×3 images.
    #[derive(Clone, Copy, PartialEq, Eq)]
    enum Model {
        Mlp,
        Conv,
        Tiles,
    }

    fn model_and_batch(model: Model) -> Case {
        let image = model != Model::Mlp;
        let (preset, sets, obs, shape) = if image {
            let mut sets = vec![
                "rssm.hidden=24",
                "rssm.deter=20",
                "rssm.stoch=4",
                "rssm.classes=6",
                "encoder.conv_depth=4",
                "decoder.conv_depth=4",
            ];
            if model == Model::Tiles {
                // The preset derives its start from the image (8 at 64×64) in `Dreamer::new`.
                sets.extend(["decoder.conv_start_channels=5", "decoder.conv_start_size=8"]);
            }
            let sets: Vec<String> = sets.iter().map(|k| format!("agent.{k}")).collect();
            let obs = ObsLayout::Image {
                height: 64,
                width: 64,
                channels: 3,
            };
            let preset = if model == Model::Tiles {
                "macrogrid-cpu"
            } else {
                "atari"
            };
            (preset, sets, obs, [64, 64, 3])
        } else {
            (
                "microgrid-cpu",
                vec![],
                ObsLayout::Flat { len: 147 },
                [7, 7, 3],
            )
        };
        let agent = maps_config::resolve(&[preset], &sets).unwrap().0.agent;
        let config = WorldModelConfig {
            obs,
            actions: 7,
            rssm: agent.rssm.clone(),
            encoder: agent.encoder.clone(),
            decoder: agent.decoder.clone(),
            heads: agent.heads.clone(),
        };
        tch::manual_seed(11);
        let vs = VarStore::new(Device::Cpu);
        let wm = WorldModel::new(&vs.root(), &config, Compute::F32);
        let (b, t) = if image { (2, 6) } else { (3, 9) };
        let opts = (Kind::Float, Device::Cpu);
        let is_first = Tensor::zeros([b, t], opts);
        let _ = is_first.narrow(1, 0, 1).fill_(1.0);
        let _ = is_first.narrow(1, 5, 1).narrow(0, 1, 1).fill_(1.0);
        let [h, w, c] = shape;
        let batch = WorldModelBatch {
            obs: Tensor::randint(11, [b, t, h, w, c], (Kind::Uint8, Device::Cpu)),
            action: Tensor::randint(7, [b, t], (Kind::Int64, Device::Cpu))
                .one_hot(7)
                .to_kind(Kind::Float),
            reward: Tensor::rand([b, t], opts),
            is_first,
            is_terminal: Tensor::rand([b, t], opts).gt(0.8).to_kind(Kind::Float),
        };
        let uniform = Tensor::rand([t, b, config.rssm.stoch as i64], opts);
        let loss = WorldModelLossConfig {
            loss: agent.loss.clone(),
            discount: 0.95,
        };
        (vs, wm, batch, uniform, loss)
    }

    fn gradients(vs: &VarStore) -> Vec<(String, Tensor)> {
        let mut g: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .map(|(name, v)| (name, v.grad().copy()))
            .collect();
        g.sort_by(|a, b| a.0.cmp(&b.0));
        g
    }

    fn zero_grads(vs: &VarStore) {
        vs.variables()
            .values()
            .for_each(|v| v.shallow_clone().zero_grad());
    }

    /// The loss with its parts by hand (all of them for an MLP model; the KL and the reward
    /// and discount heads beside a convolutional decoder) against autograd throughout, twice:
    /// the first backward allocates the `.grad`s, the second adds into them.
    fn check_against_autograd(model: Model) {
        let image = model != Model::Mlp;
        let (vs, mut wm, batch, uniform, cfg) = model_and_batch(model);
        let tiles = wm.tile_layout(&batch.obs);
        assert_eq!(
            tiles.is_some(),
            model == Model::Tiles,
            "the tile path runs for tiles only"
        );
        assert_ne!(
            cfg.loss.kl_scale, 1.0,
            "the KL's weight must show in its gradients"
        );
        let out = wm.loss(&batch, &uniform, &cfg);
        assert_eq!(
            out.hand.whole.is_some(),
            !image,
            "MLP models run wholly by hand"
        );
        assert!(out.hand.kl.is_some() && out.hand.feat.is_some());
        wm.backward(&out);
        let first = gradients(&vs);
        zero_grads(&vs);
        let again = wm.loss(&batch, &uniform, &cfg);
        wm.backward(&again);
        let by_hand = gradients(&vs);

        wm.taped = false;
        zero_grads(&vs);
        let reference = wm.loss(&batch, &uniform, &cfg);
        assert!(reference.hand.kl.is_none() && reference.tape.is_none());
        wm.backward(&reference);
        let autograd = gradients(&vs);

        let value = |o: &WorldModelOutput| o.loss.double_value(&[]);
        let (v, r) = (value(&out), value(&reference));
        assert!((v - r).abs() < 1e-5 * r.abs(), "loss {v} against {r}");
        assert_eq!(value(&out), value(&again));
        for ((name, a), ((_, b), (_, c))) in by_hand.iter().zip(first.iter().zip(&autograd)) {
            let again = (a - b).abs().max().double_value(&[]);
            assert!(again <= 1e-7, "{name}: the two runs differ by {again}");
            let scale = c.abs().max().double_value(&[]).max(1e-3);
            let err = (a - c).abs().max().double_value(&[]);
            assert!(
                err < 1e-5 * scale,
                "{name}: {err} against autograd (scale {scale})"
            );
        }
    }

    #[test]
    fn the_loss_by_hand_has_the_value_and_gradients_of_autograd() {
        check_against_autograd(Model::Mlp);
    }

    #[test]
    fn the_loss_partly_by_hand_beside_a_conv_decoder_has_the_gradients_of_autograd() {
        check_against_autograd(Model::Conv);
    }

    /// The tile path's image likelihood and last product by hand, against autograd's
    /// convolutions on `[N, C, H, W]` images.
    #[test]
    fn the_tile_models_image_likelihood_by_hand_has_the_gradients_of_autograd() {
        check_against_autograd(Model::Tiles);
    }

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
