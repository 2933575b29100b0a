//! The taped observation pass on the CPU as one Rust loop, forward and backward.
//!
//! At `microgrid-cpu`'s sizes (32 sequences, 64 units) a step of the recurrence is a few
//! microseconds of arithmetic spread over some twenty-five libtorch ops, each paying its
//! dispatch and allocation. Here each step is four small products with the weights packed once
//! per pass ([`crate::nets::packed`]) and row loops over buffers allocated once per sequence,
//! `[T, B, ·]`; the backward walks the same buffers in reverse. The weights' gradients stay one libtorch product
//! per layer over all `T·B` rows ([`super::tape`]).
//!
//! The maths is that of [`Rssm::observe`] (the test `fused_and_libtorch_passes_agree` in
//! `tests/rssm_backward.rs` compares values and gradients with the libtorch tape); sums are
//! accumulated in other orders, so values differ by roundings, and the posterior draws are the
//! same unless a uniform number falls within a rounding of a cumulative probability.

use tch::{Device, Kind, Tensor};

use super::{Rssm, SeqWeights};
use crate::nets::cpu::{self, floats, floats_mut};
use crate::nets::packed::Weight;

/// The largest GRU weight (`3D × (hidden + D)` elements) that the fused loop takes when libtorch
/// runs on several threads: `microgrid-cpu`'s is 24,576 (1.2× faster fused with two threads),
/// `release`'s 240,000 (10 % slower fused with two threads, the same with one; bench/README.md).
const FUSED_MAX_GRU_WEIGHTS: usize = 1 << 16;

/// Every step's values, each `[T, B, ·]`, contiguous CPU f32.
#[derive(Debug)]
pub(super) struct Values {
    /// `img_in`'s input: the previous stochastic state after the reset and the masked action,
    /// `[T, B, S·C + A]`.
    pub img_x: Tensor,
    /// The GRU's input `[x, h]`: `x = ELU(img_in(…))` and the previous deterministic state
    /// after the reset, `[T, B, hidden + D]`.
    pub xh: Tensor,
    /// The GRU's pre-activations, LayerNorm's mean and 1/std (`[T, B, 1]`), its output, the
    /// gates.
    pub pre: Tensor,
    pub mean: Tensor,
    pub rstd: Tensor,
    pub norm: Tensor,
    pub reset: Tensor,
    pub cand: Tensor,
    pub update: Tensor,
    /// `h_t`, `[T, B, D]`.
    pub deter: Tensor,
    /// `ELU(posterior.hidden([h, e]))`, `[T, B, hidden]`.
    pub hp: Tensor,
    /// Posterior logits `[T, B, S, C]`, probabilities and one-hot samples `[T, B, S·C]`.
    pub logits: Tensor,
    pub probs: Tensor,
    pub onehot: Tensor,
}

/// The gradients at each layer's output for the weights' products, and the inputs they pair
/// with, all `[T·B, ·]`: what [`super::tape`] turns into the weights' gradients.
#[derive(Debug)]
pub(super) struct Flat {
    pub g_logits: Tensor,
    pub g_hp_pre: Tensor,
    pub g_norm: Tensor,
    pub normalized: Tensor,
    pub g_pre: Tensor,
    pub g_x_pre: Tensor,
    pub hp: Tensor,
    pub xh: Tensor,
    pub img_x: Tensor,
}

/// The RSSM's weights read in place (`None` when one is not a contiguous CPU f32 tensor).
struct Weights<'a> {
    /// `img_in`'s columns that read the stochastic state.
    img_z: Weight<'a>,
    gru: Weight<'a>,
    gru_bias: &'a [f32],
    gain: &'a [f32],
    norm_bias: &'a [f32],
    /// `posterior.hidden`'s columns that read the deterministic state.
    post_h: Weight<'a>,
    post_logits: Weight<'a>,
    post_logits_bias: &'a [f32],
}

/// Sizes of one pass: steps, batch, and the RSSM's widths.
#[derive(Clone, Copy)]
struct Dims {
    t: usize,
    b: usize,
    hidden: usize,
    deter: usize,
    stoch: usize,
    classes: usize,
    actions: usize,
    embed: usize,
}

impl Dims {
    fn sc(&self) -> usize {
        self.stoch * self.classes
    }
    fn img(&self) -> usize {
        self.sc() + self.actions
    }
    fn xh(&self) -> usize {
        self.hidden + self.deter
    }
}

impl Rssm {
    fn dims(&self, t: usize, b: usize) -> Dims {
        let s = self.sizes;
        Dims {
            t,
            b,
            hidden: s.hidden as usize,
            deter: s.deter as usize,
            stoch: s.stoch as usize,
            classes: s.classes as usize,
            actions: s.actions as usize,
            embed: s.embed as usize,
        }
    }

    fn weights(&self, z: &Dims) -> Option<Weights<'_>> {
        let (sc, d, hid) = (z.sc(), z.deter, z.hidden);
        fn weight(t: &Tensor, out: usize, inputs: usize, ld: usize) -> Option<Weight<'_>> {
            let data = floats(t)?;
            (data.len() == out * ld).then_some(Weight {
                data,
                out,
                inputs,
                ld,
            })
        }
        Some(Weights {
            img_z: weight(&self.img_in.weight, hid, sc, z.img())?,
            gru: weight(&self.gru.linear.weight, 3 * d, z.xh(), z.xh())?,
            gru_bias: floats(&self.gru.linear.bias)?,
            gain: floats(&self.gru.norm_weight)?,
            norm_bias: floats(&self.gru.norm_bias)?,
            post_h: weight(&self.post_hidden.weight, hid, d, d + z.embed)?,
            post_logits: weight(&self.post_logits.weight, sc, hid, hid)?,
            post_logits_bias: floats(&self.post_logits.bias)?,
        })
    }

    /// Whether the GRU's size and libtorch's threads let [`Self::observe_fused`] run: it
    /// declines a GRU too large for one thread while libtorch has several (the loop's products
    /// run on one thread; libtorch's spread over all).
    pub(crate) fn fuses(&self) -> bool {
        tch::get_num_threads() <= 1 || self.gru.linear.weight.numel() <= FUSED_MAX_GRU_WEIGHTS
    }

    /// The observation pass of [`Rssm::observe_taped`] as one Rust loop, or `None` where
    /// libtorch's ops serve better: a tensor that is not a contiguous CPU f32 one, or where
    /// [`Self::fuses`] says no.
    pub(super) fn observe_fused(&self, w: &SeqWeights, uniform: &Tensor) -> Option<Values> {
        if !self.fuses() {
            return None;
        }
        // The world model hands time-major views of batch-major tensors.
        let [action_part, embed_part, action, keep, uniform] =
            [&w.action_part, &w.embed_part, &w.action, &w.keep, uniform].map(Tensor::contiguous);
        let (action_part, embed_part) = (floats(&action_part)?, floats(&embed_part)?);
        let (action, keep, u) = (floats(&action)?, floats(&keep)?, floats(&uniform)?);
        let size = w.action_part.size();
        let z = self.dims(size[0] as usize, size[1] as usize);
        let wt = self.weights(&z)?;
        let (tb, sc, img, xhw, d, hid) = (z.t * z.b, z.sc(), z.img(), z.xh(), z.deter, z.hidden);
        if action_part.len() != tb * hid
            || embed_part.len() != tb * hid
            || action.len() != tb * z.actions
            || keep.len() != tb
            || u.len() != tb * z.stoch
        {
            return None;
        }
        let shape = |width: usize| [z.t as i64, z.b as i64, width as i64];
        let mut v = Values {
            img_x: cpu::output(&shape(img)),
            xh: cpu::output(&shape(xhw)),
            pre: cpu::output(&shape(3 * d)),
            mean: cpu::output(&shape(1)),
            rstd: cpu::output(&shape(1)),
            norm: cpu::output(&shape(3 * d)),
            reset: cpu::output(&shape(d)),
            cand: cpu::output(&shape(d)),
            update: cpu::output(&shape(d)),
            deter: cpu::output(&shape(d)),
            hp: cpu::output(&shape(hid)),
            logits: cpu::output(&[z.t as i64, z.b as i64, z.stoch as i64, z.classes as i64]),
            probs: cpu::output(&shape(sc)),
            onehot: Tensor::zeros(shape(sc), (Kind::Float, Device::Cpu)),
        };
        let img_x = floats_mut(&mut v.img_x);
        let xh = floats_mut(&mut v.xh);
        let pre = floats_mut(&mut v.pre);
        let mean = floats_mut(&mut v.mean);
        let rstd = floats_mut(&mut v.rstd);
        let norm = floats_mut(&mut v.norm);
        let reset = floats_mut(&mut v.reset);
        let cand = floats_mut(&mut v.cand);
        let update = floats_mut(&mut v.update);
        let deter = floats_mut(&mut v.deter);
        let hp = floats_mut(&mut v.hp);
        let logits = floats_mut(&mut v.logits);
        let probs = floats_mut(&mut v.probs);
        let onehot = floats_mut(&mut v.onehot);
        let eps = self.gru.eps;
        let (img_z, gru_w) = (wt.img_z.forward(), wt.gru.forward());
        let (post_h, post_logits) = (wt.post_h.forward(), wt.post_logits.forward());
        for t in 0..z.t {
            let rows = t * z.b..(t + 1) * z.b;
            // The previous state, reset where an episode starts (zero before the first step),
            // and the inputs that do not depend on it.
            for r in rows.clone() {
                let k = if t == 0 {
                    0.0
                } else if w.resets[t] {
                    keep[r]
                } else {
                    1.0
                };
                let prev = r.wrapping_sub(z.b);
                let (zx, hx) = (
                    &mut img_x[r * img..(r + 1) * img],
                    &mut xh[r * xhw..(r + 1) * xhw],
                );
                for j in 0..sc {
                    zx[j] = if t == 0 {
                        0.0
                    } else {
                        onehot[prev * sc + j] * k
                    };
                }
                zx[sc..].copy_from_slice(&action[r * z.actions..(r + 1) * z.actions]);
                hx[..hid].copy_from_slice(&action_part[r * hid..(r + 1) * hid]);
                for j in 0..d {
                    hx[hid + j] = if t == 0 { 0.0 } else { deter[prev * d + j] * k };
                }
                pre[r * 3 * d..(r + 1) * 3 * d].copy_from_slice(wt.gru_bias);
                hp[r * hid..(r + 1) * hid].copy_from_slice(&embed_part[r * hid..(r + 1) * hid]);
                logits[r * sc..(r + 1) * sc].copy_from_slice(wt.post_logits_bias);
            }
            let (i0, b) = (rows.start, z.b);
            // x = ELU(img_in's action part + z · W_zᵀ), into the first columns of [x, h].
            img_z.mul(b, &img_x[i0 * img..], img, 1.0, &mut xh[i0 * xhw..], xhw);
            for r in rows.clone() {
                cpu::elu(&mut xh[r * xhw..r * xhw + hid]);
            }
            // The GRU's pre-activations, then LayerNorm and the gates, row by row.
            gru_w.mul(b, &xh[i0 * xhw..], xhw, 1.0, &mut pre[i0 * 3 * d..], 3 * d);
            for r in rows.clone() {
                let (rd, rw) = (r * d..(r + 1) * d, r * 3 * d..(r + 1) * 3 * d);
                let h = &xh[r * xhw + hid..(r + 1) * xhw];
                let out = cpu::GruRowValues {
                    mean: &mut mean[r],
                    rstd: &mut rstd[r],
                    norm: &mut norm[rw.clone()],
                    reset: &mut reset[rd.clone()],
                    cand: &mut cand[rd.clone()],
                    update: &mut update[rd.clone()],
                    out: &mut deter[rd],
                };
                cpu::gru_row_forward(&pre[rw], h, wt.gain, wt.norm_bias, eps, out);
            }
            // The posterior: ELU(posterior.hidden's embedding part + h · W_hᵀ), its logits,
            // their softmax per group and a draw.
            post_h.mul(b, &deter[i0 * d..], d, 1.0, &mut hp[i0 * hid..], hid);
            cpu::elu(&mut hp[i0 * hid..(i0 + b) * hid]);
            post_logits.mul(b, &hp[i0 * hid..], hid, 1.0, &mut logits[i0 * sc..], sc);
            let group = i0 * sc..(i0 + b) * sc;
            cpu::softmax(&logits[group.clone()], &mut probs[group], z.classes);
            for g in i0 * z.stoch..(i0 + b) * z.stoch {
                let p = &probs[g * z.classes..(g + 1) * z.classes];
                onehot[g * z.classes + cpu::draw_class(p, u[g])] = 1.0;
            }
        }
        Some(v)
    }

    /// The backward of [`Self::observe_fused`] for the leaves' gradients `dL/dh`, `dL/dz`
    /// (straight through to the probabilities) and `dL/d logits`, each `[T, B, ·]`.
    pub(super) fn backward_fused(
        &self,
        v: &Values,
        keep: &Tensor,
        resets: &[bool],
        (g_deter, g_stoch, g_post): (&Tensor, &Tensor, &Tensor),
    ) -> Option<Flat> {
        let [g_deter, g_stoch, g_post, keep] =
            [g_deter, g_stoch, g_post, keep].map(Tensor::contiguous);
        let (gd, gz, gp) = (floats(&g_deter)?, floats(&g_stoch)?, floats(&g_post)?);
        let keep = floats(&keep)?;
        let size = v.deter.size();
        let z = self.dims(size[0] as usize, size[1] as usize);
        let wt = self.weights(&z)?;
        let (tb, sc, img, xhw, d, hid) = (z.t * z.b, z.sc(), z.img(), z.xh(), z.deter, z.hidden);
        let (xh, hp, probs) = (floats(&v.xh)?, floats(&v.hp)?, floats(&v.probs)?);
        let gru = cpu::GruRows::of(
            &v.pre, &v.mean, &v.rstd, &v.norm, &v.reset, &v.cand, &v.update,
        )?;
        let shape = |width: usize| [tb as i64, width as i64];
        let mut out = Flat {
            g_logits: cpu::output(&shape(sc)),
            g_hp_pre: cpu::output(&shape(hid)),
            g_norm: cpu::output(&shape(3 * d)),
            normalized: cpu::output(&shape(3 * d)),
            g_pre: cpu::output(&shape(3 * d)),
            g_x_pre: cpu::output(&shape(hid)),
            hp: v.hp.view([tb as i64, hid as i64]),
            xh: v.xh.view([tb as i64, xhw as i64]),
            img_x: v.img_x.view([tb as i64, img as i64]),
        };
        let g_logits = floats_mut(&mut out.g_logits);
        let g_hp_pre = floats_mut(&mut out.g_hp_pre);
        let g_norm = floats_mut(&mut out.g_norm);
        let hat = floats_mut(&mut out.normalized);
        let g_pre = floats_mut(&mut out.g_pre);
        let g_x_pre = floats_mut(&mut out.g_x_pre);
        // dL/dh_t and dL/dz_t from the later steps, and one step's scratch.
        let mut carry_h = vec![0f32; z.b * d];
        let mut carry_z = vec![0f32; z.b * sc];
        let mut g_h = vec![0f32; z.b * d];
        let mut g_h_direct = vec![0f32; z.b * d];
        let mut g_xh = vec![0f32; z.b * xhw];
        let (img_z, gru_w) = (wt.img_z.backward(), wt.gru.backward());
        let (post_h, post_logits) = (wt.post_h.backward(), wt.post_logits.backward());
        for t in (0..z.t).rev() {
            let (i0, b) = (t * z.b, z.b);
            let rows = i0..i0 + b;
            for r in rows.clone() {
                let gs = r * sc..(r + 1) * sc;
                let c = r - i0;
                for s in 0..z.stoch {
                    let g = s * z.classes..(s + 1) * z.classes;
                    let at = gs.start + g.start..gs.start + g.end;
                    cpu::categorical_group_backward(
                        &gz[at.clone()],
                        &carry_z[c * sc + g.start..c * sc + g.end],
                        &probs[at.clone()],
                        &gp[at.clone()],
                        &mut g_logits[at],
                    );
                }
            }
            // Into posterior.hidden: through the logits layer and the ELU.
            post_logits.mul(
                b,
                &g_logits[i0 * sc..],
                sc,
                0.0,
                &mut g_hp_pre[i0 * hid..],
                hid,
            );
            cpu::elu_backward(
                &mut g_hp_pre[i0 * hid..(i0 + b) * hid],
                &hp[i0 * hid..(i0 + b) * hid],
            );
            // dL/dh_t: the leaf's, the later steps', and posterior.hidden's.
            for j in 0..b * d {
                g_h[j] = gd[i0 * d + j] + carry_h[j];
            }
            post_h.mul(b, &g_hp_pre[i0 * hid..], hid, 1.0, &mut g_h, d);
            for r in rows.clone() {
                let c = r - i0;
                let rw = r * 3 * d..(r + 1) * 3 * d;
                let row = gru.row(r, &xh[r * xhw + hid..(r + 1) * xhw]);
                let grads = cpu::GruRowGrads {
                    g_norm: &mut g_norm[rw.clone()],
                    g_pre: &mut g_pre[rw.clone()],
                    g_h: &mut g_h_direct[c * d..(c + 1) * d],
                    hat: &mut hat[rw],
                };
                cpu::gru_row_backward(&row, wt.gain, &g_h[c * d..(c + 1) * d], grads);
            }
            // Into [x, h] through the GRU's linear layer; x's part through img_in's ELU.
            gru_w.mul(b, &g_pre[i0 * 3 * d..], 3 * d, 0.0, &mut g_xh, xhw);
            for r in rows.clone() {
                let c = r - i0;
                let (gx, x) = (&g_xh[c * xhw..c * xhw + hid], &xh[r * xhw..r * xhw + hid]);
                let dst = &mut g_x_pre[r * hid..(r + 1) * hid];
                dst.copy_from_slice(gx);
                cpu::elu_backward(dst, x);
                let k = if resets[t] { keep[r] } else { 1.0 };
                for j in 0..d {
                    carry_h[c * d + j] = (g_h_direct[c * d + j] + g_xh[c * xhw + hid + j]) * k;
                }
            }
            if t > 0 {
                img_z.mul(b, &g_x_pre[i0 * hid..], hid, 0.0, &mut carry_z, sc);
                if resets[t] {
                    for (c, r) in rows.enumerate() {
                        carry_z[c * sc..(c + 1) * sc]
                            .iter_mut()
                            .for_each(|g| *g *= keep[r]);
                    }
                }
            }
        }
        Some(out)
    }
}
