//! The observation pass with a hand-written backward: backpropagation through time without
//! autograd.
//!
//! Autograd records some thirty nodes per step of the recurrence and replays each through its
//! engine; at the small sizes of `microgrid-cpu` that bookkeeping costs more than the maths.
//! [`Rssm::observe_taped`] runs the recurrence without recording, keeps each step's values on a
//! [`Tape`], and hands the loss leaves instead of the recurrent states. After the loss'
//! backward has filled the leaves' gradients, [`Tape::backward`] walks the steps in reverse
//! with a handful of products and fused element-wise backward kernels per step, and forms the
//! weights' gradients as one product over the whole sequence per layer.
//!
//! The maths is that of [`Rssm::observe`] and its autograd backward (the gradient test in
//! `tests/rssm_backward.rs` compares the two); the posterior sample is the exact one-hot vector
//! where autograd's straight-through sum `onehot + probs − probs` can differ from it by a
//! rounding. On the CPU in f32 both passes of the recurrence run as one Rust loop instead of
//! libtorch ops ([`super::fused`]); elsewhere (a GPU) each step is libtorch ops.

use tch::{Kind, Tensor};

use super::fused::{Flat, Values};
use super::{ObsStep, Observed, Rssm, State};
use crate::nets::cpu;
use crate::nets::dense::{Forward, Layers};

/// What the forward pass recorded: libtorch's tensors step by step, or the fused loop's
/// `[T, B, ·]` buffers.
#[derive(Debug)]
enum Recorded {
    Steps(Vec<ObsStep>),
    Fused(Values),
}

/// What [`Rssm::observe_taped`] kept for [`Tape::backward`].
#[derive(Debug)]
pub struct Tape {
    recorded: Recorded,
    /// `1 − is_first`, `[T, B, 1]`, and the steps where some sequence resets.
    keep: Tensor,
    resets: Vec<bool>,
    /// The masked actions, `[T, B, A]`.
    action: Tensor,
    /// The encoder's output, still in its autograd graph.
    embed: Tensor,
    /// The leaves handed to the loss: `[T, B, D]`, `[T, B, S·C]`, `[T, B, S, C]`.
    deter: Tensor,
    stoch: Tensor,
    post_logits: Tensor,
    /// The prior's layers on `deter` when [`Rssm::observe_by_hand`] ran them by hand.
    prior: Option<Forward>,
}

impl Rssm {
    /// [`Rssm::observe`] for training in f32, with the backward of [`Tape::backward`]. The
    /// returned `deter`, `stoch` and `post_logits` are leaves of the loss' autograd graph (the
    /// prior is computed from `deter` by autograd); call [`Tape::backward`] after the loss'
    /// backward to carry their gradients into the RSSM's weights and the embedding.
    pub fn observe_taped(
        &self,
        embed: &Tensor,
        action: &Tensor,
        is_first: &Tensor,
        uniform: &Tensor,
    ) -> (Observed, Tape) {
        self.taped_pass(embed, action, is_first, uniform, true)
    }

    /// [`Self::observe_taped`] with libtorch's ops at every step, as on a GPU, whatever the
    /// device: for comparisons with the fused CPU loop.
    pub fn observe_taped_with_ops(
        &self,
        embed: &Tensor,
        action: &Tensor,
        is_first: &Tensor,
        uniform: &Tensor,
    ) -> (Observed, Tape) {
        self.taped_pass(embed, action, is_first, uniform, false)
    }

    fn taped_pass(
        &self,
        embed: &Tensor,
        action: &Tensor,
        is_first: &Tensor,
        uniform: &Tensor,
        fuse: bool,
    ) -> (Observed, Tape) {
        let b = embed.size()[1];
        let w = tch::no_grad(|| self.sequence_weights(embed, action, is_first));
        let fused = fuse
            .then(|| tch::no_grad(|| self.observe_fused(&w, uniform)))
            .flatten();
        let (recorded, deter, stoch, post_logits) = match fused {
            Some(v) => {
                let leaf = |t: &Tensor| t.shallow_clone().set_requires_grad(true);
                let leaves = (leaf(&v.deter), leaf(&v.onehot), leaf(&v.logits));
                (Recorded::Fused(v), leaves.0, leaves.1, leaves.2)
            }
            None => {
                let steps = tch::no_grad(|| {
                    let mut state = State::zeros(b, &self.sizes, embed.device());
                    let mut steps = Vec::with_capacity(w.len());
                    for t in 0..w.len() {
                        let v = self.filter_step(&w, t, &state, &uniform.get(t as i64));
                        state = State {
                            deter: v.gru.out.shallow_clone(),
                            stoch: v.onehot.shallow_clone(),
                        };
                        steps.push(v);
                    }
                    steps
                });
                let stack = |f: &dyn Fn(&ObsStep) -> &Tensor| {
                    let parts: Vec<&Tensor> = steps.iter().map(f).collect();
                    Tensor::stack(&parts, 0).set_requires_grad(true)
                };
                let (deter, stoch) = (stack(&|v| &v.gru.out), stack(&|v| &v.onehot));
                let post_logits = stack(&|v| &v.logits);
                (Recorded::Steps(steps), deter, stoch, post_logits)
            }
        };
        let prior_logits = self.prior(&deter);
        let observed = Observed {
            deter: deter.shallow_clone(),
            stoch: stoch.shallow_clone(),
            post_logits: post_logits.shallow_clone(),
            prior_logits,
        };
        let tape = Tape {
            recorded,
            keep: w.keep,
            resets: w.resets,
            action: w.action,
            embed: embed.shallow_clone(),
            deter,
            stoch,
            post_logits,
            prior: None,
        };
        (observed, tape)
    }

    /// [`Self::observe_taped`] for a loss computed entirely by hand: the fused CPU loop, the
    /// states outside autograd, and the prior by hand ([`Layers`]). [`Tape::backward_by_hand`]
    /// then takes the loss' gradients at the states. `None` where the fused loop does not run
    /// (anywhere but the CPU in f32).
    pub fn observe_by_hand(
        &self,
        embed: &Tensor,
        action: &Tensor,
        is_first: &Tensor,
        uniform: &Tensor,
    ) -> Option<(Observed, Tape)> {
        let w = tch::no_grad(|| self.sequence_weights(embed, action, is_first));
        let v = tch::no_grad(|| self.observe_fused(&w, uniform))?;
        let size = v.deter.size();
        let rows = v.deter.reshape([size[0] * size[1], size[2]]);
        let prior = self.prior_layers().forward(&rows)?;
        let prior_logits = self.unflatten(prior.out().reshape([size[0], size[1], -1]));
        let observed = Observed {
            deter: v.deter.shallow_clone(),
            stoch: v.onehot.shallow_clone(),
            post_logits: v.logits.shallow_clone(),
            prior_logits,
        };
        let tape = Tape {
            keep: w.keep,
            resets: w.resets,
            action: w.action,
            embed: embed.shallow_clone(),
            deter: v.deter.shallow_clone(),
            stoch: v.onehot.shallow_clone(),
            post_logits: v.logits.shallow_clone(),
            recorded: Recorded::Fused(v),
            prior: Some(prior),
        };
        Some((observed, tape))
    }

    /// The prior's hidden layer and logits as a stack of dense layers.
    fn prior_layers(&self) -> Layers<'_> {
        Layers {
            hidden: std::slice::from_ref(&self.prior_hidden),
            out: Some(&self.prior_logits),
        }
    }
}

impl Tape {
    /// Whether the recurrence ran as the fused CPU loop ([`super::fused`]) rather than as
    /// libtorch's ops.
    pub fn fused(&self) -> bool {
        matches!(self.recorded, Recorded::Fused(_))
    }

    /// Adds the gradients of the loss to the RSSM's weights' `.grad` and carries them on into
    /// the encoder, once the loss' own backward has filled the leaves' gradients.
    pub fn backward(&self, rssm: &Rssm) {
        let grads = tch::no_grad(|| {
            let (mut grads, g_embed) = self.gradients(rssm);
            grads.push((self.embed.shallow_clone(), g_embed));
            grads
        });
        // One backward through `Σ ⟨p, dL/dp⟩` accumulates each weight's gradient where
        // autograd keeps it and sends dL/d embed through the encoder.
        // Frozen weights (`Dreamer::freeze`) and a frozen encoder take no part.
        let terms: Vec<Tensor> = grads
            .iter()
            .filter(|(p, _)| p.requires_grad())
            .map(|(p, g)| (p * g).sum(Kind::Float))
            .collect();
        if !terms.is_empty() {
            Tensor::stack(&terms, 0).sum(Kind::Float).backward();
        }
    }

    /// After [`Rssm::observe_by_hand`], from the loss' gradients at the states (`dL/d deter`
    /// `[T, B, D]` from the heads, `dL/d stoch` `[T, B, S·C]`, and at the posterior's and the
    /// prior's logits `[T, B, S, C]`): `(weight, dL/d weight)` for the RSSM's weights (the
    /// prior's too) and `dL/d embed`, without autograd.
    pub fn backward_by_hand(
        &self,
        rssm: &Rssm,
        (g_deter, g_stoch): (&Tensor, &Tensor),
        (g_post, g_prior): (&Tensor, &Tensor),
    ) -> (Vec<(Tensor, Tensor)>, Tensor) {
        let (Some(prior), Recorded::Fused(v)) = (&self.prior, &self.recorded) else {
            panic!("backward_by_hand needs the tape of observe_by_hand");
        };
        tch::no_grad(|| {
            let rows = prior.input.size()[0];
            let g_prior = g_prior.reshape([rows, -1]).contiguous();
            let (g_prior_deter, prior_grads) = rssm.prior_layers().backward(prior, g_prior, true);
            let g_deter = g_deter + g_prior_deter.expect("asked for").reshape(g_deter.size());
            let flat = rssm
                .backward_fused(v, &self.keep, &self.resets, (&g_deter, g_stoch, g_post))
                .expect("the fused pass' tensors stay contiguous CPU f32 ones");
            let (mut grads, g_embed) = self.weight_gradients(rssm, flat);
            grads.extend(prior_grads);
            (grads, g_embed)
        })
    }

    /// `(weight, dL/d weight)` for the RSSM's posterior-side weights, and `dL/d embed`.
    fn gradients(&self, rssm: &Rssm) -> (Vec<(Tensor, Tensor)>, Tensor) {
        let leaf = |t: &Tensor| {
            let g = t.grad();
            if g.defined() {
                g
            } else {
                t.zeros_like()
            }
        };
        let leaves = (
            leaf(&self.deter),
            leaf(&self.stoch),
            leaf(&self.post_logits),
        );
        let flat = match &self.recorded {
            Recorded::Fused(v) => rssm
                .backward_fused(
                    v,
                    &self.keep,
                    &self.resets,
                    (&leaves.0, &leaves.1, &leaves.2),
                )
                .expect("the fused pass' tensors stay contiguous CPU f32 ones"),
            Recorded::Steps(steps) => self.walk_steps(rssm, steps, leaves),
        };
        self.weight_gradients(rssm, flat)
    }

    /// The backward through the recurrence with libtorch's ops, step by step in reverse.
    fn walk_steps(
        &self,
        rssm: &Rssm,
        steps: &[ObsStep],
        (g_deter, g_stoch, g_post): (Tensor, Tensor, Tensor),
    ) -> Flat {
        let s = rssm.sizes;
        let (b, hidden, deter) = (self.keep.size()[1], s.hidden, s.deter);
        let c = s.classes as usize;
        let w_stoch = rssm.img_in.weight.narrow(1, 0, s.stoch_flat());
        let w_gru = &rssm.gru.linear.weight;
        let w_deter = rssm.post_hidden.weight.narrow(1, 0, deter);
        let w_logits = &rssm.post_logits.weight;

        // dL/d(h_t) and dL/d(z_t) from the later steps, walking back.
        let mut carry_h = Tensor::zeros([b, deter], (Kind::Float, g_deter.device()));
        let mut carry_z = Tensor::zeros([b, s.stoch_flat()], (Kind::Float, g_deter.device()));
        let mut back: Vec<StepGrads> = Vec::with_capacity(steps.len());
        for (t, v) in steps.iter().enumerate().rev() {
            let ti = t as i64;
            // The straight-through sample passes dL/dz to the probabilities, then the softmax.
            let (g_z, g_post_t) = (g_stoch.get(ti), g_post.get(ti));
            let g_logits = cpu::categorical_backward(&g_z, &carry_z, &v.probs, &g_post_t, c)
                .unwrap_or_else(|| {
                    let g = (g_z + &carry_z).reshape([b, s.stoch, s.classes]);
                    let g = Tensor::internal_softmax_backward_data(&g, &v.probs, -1, Kind::Float);
                    (g + g_post_t).reshape([b, s.stoch_flat()])
                });
            let g_hp_pre = Tensor::elu_backward(&g_logits.mm(w_logits), 1.0, 1.0, 1.0, true, &v.hp);
            let g_h = (g_deter.get(ti) + &carry_h).addmm(&g_hp_pre, &w_deter);
            let gru = rssm.gru.cell_backward(&v.gru, &v.prev_deter, &g_h);
            let g_xh = gru.g_pre.mm(w_gru);
            let (g_x_pre, g_prev_h) = cpu::gru_input_backward(&g_xh, &v.x, &gru.g_h)
                .unwrap_or_else(|| {
                    let g_x = g_xh.narrow(1, 0, hidden);
                    (
                        Tensor::elu_backward(&g_x, 1.0, 1.0, 1.0, true, &v.x),
                        &gru.g_h + g_xh.narrow(1, hidden, deter),
                    )
                });
            if t > 0 {
                let g_prev_z = g_x_pre.mm(&w_stoch);
                (carry_h, carry_z) = if self.resets[t] {
                    let keep = self.keep.get(ti);
                    (g_prev_h * &keep, g_prev_z * &keep)
                } else {
                    (g_prev_h, g_prev_z)
                };
            }
            back.push(StepGrads {
                g_logits,
                g_hp_pre,
                g_norm: gru.g_norm,
                normalized: gru.normalized,
                g_pre: gru.g_pre,
                g_x_pre,
            });
        }
        back.reverse();

        // Every step's rows, stacked: `[T·B, ·]`.
        let rows = |f: &dyn Fn(&StepGrads) -> &Tensor| {
            let parts: Vec<&Tensor> = back.iter().map(f).collect();
            Tensor::cat(&parts, 0)
        };
        let values = |f: &dyn Fn(&ObsStep) -> Tensor| {
            let parts: Vec<Tensor> = steps.iter().map(f).collect();
            Tensor::cat(&parts, 0)
        };
        Flat {
            g_logits: rows(&|g| &g.g_logits),
            g_hp_pre: rows(&|g| &g.g_hp_pre),
            g_norm: rows(&|g| &g.g_norm),
            normalized: rows(&|g| &g.normalized),
            g_pre: rows(&|g| &g.g_pre),
            g_x_pre: rows(&|g| &g.g_x_pre),
            hp: values(&|v| v.hp.shallow_clone()),
            xh: values(&|v| v.xh.shallow_clone()),
            img_x: Tensor::cat(
                &[
                    values(&|v| v.prev_stoch.shallow_clone()),
                    self.action.flatten(0, 1),
                ],
                -1,
            ),
        }
    }

    /// The weights' gradients from every step's rows (one product over all `T·B` rows per
    /// layer), and the embedding's.
    fn weight_gradients(&self, rssm: &Rssm, g: Flat) -> (Vec<(Tensor, Tensor)>, Tensor) {
        let (deter, embed) = (rssm.sizes.deter, rssm.sizes.embed);
        let flat = |t: &Tensor| t.flatten(0, 1);
        let post_in = Tensor::cat(
            &[flat(&self.deter.detach()), flat(&self.embed.detach())],
            -1,
        );
        let g_embed = g
            .g_hp_pre
            .mm(&rssm.post_hidden.weight.narrow(1, deter, embed))
            .reshape(self.embed.size());
        let weight = |g: &Tensor, x: &Tensor| g.tr().mm(x);
        let bias = |g: &Tensor| g.sum_dim_intlist(0, false, Kind::Float);
        let grads = [
            (&rssm.post_logits.weight, weight(&g.g_logits, &g.hp)),
            (&rssm.post_logits.bias, bias(&g.g_logits)),
            (&rssm.post_hidden.weight, weight(&g.g_hp_pre, &post_in)),
            (&rssm.post_hidden.bias, bias(&g.g_hp_pre)),
            (&rssm.gru.norm_weight, bias(&(&g.g_norm * &g.normalized))),
            (&rssm.gru.norm_bias, bias(&g.g_norm)),
            (&rssm.gru.linear.weight, weight(&g.g_pre, &g.xh)),
            (&rssm.gru.linear.bias, bias(&g.g_pre)),
            (&rssm.img_in.weight, weight(&g.g_x_pre, &g.img_x)),
            (&rssm.img_in.bias, bias(&g.g_x_pre)),
        ];
        let grads = grads.into_iter().map(|(p, g)| (p.shallow_clone(), g));
        (grads.collect(), g_embed)
    }
}

/// One step's gradients at the layers' outputs (pre-activations), for the weights' gradients.
struct StepGrads {
    g_logits: Tensor,
    g_hp_pre: Tensor,
    g_norm: Tensor,
    /// The step's LayerNorm input, normalised (for the gain's gradient).
    normalized: Tensor,
    g_pre: Tensor,
    g_x_pre: Tensor,
}
