//! Element-wise kernels written in Rust for contiguous f32 tensors on the CPU.
//!
//! At the small sizes of `microgrid-cpu` a libtorch op costs microseconds of dispatch and
//! allocation for less arithmetic than that, and a recurrence pays for a chain of them at
//! every step. Each kernel here does one such chain (the categorical sampler, element-wise
//! backward steps) in one pass over the rows; bench/README.md has what each saved. They only read and write the tensors' memory; a caller
//! falls back to its libtorch ops when [`floats`] says a tensor is not a contiguous CPU f32
//! tensor (on a GPU, say).

use tch::{Device, Kind, Tensor};

/// The elements of `t` when it is a contiguous f32 tensor on the CPU.
pub(crate) fn floats(t: &Tensor) -> Option<&[f32]> {
    if t.device() != Device::Cpu || t.kind() != Kind::Float || !t.is_contiguous() {
        return None;
    }
    let n = t.numel();
    if n == 0 {
        return Some(&[]);
    }
    // SAFETY: a contiguous CPU f32 tensor holds `numel` f32 values at `data_ptr`, and they
    // live as long as `t`'s storage, which `t` keeps alive; nothing writes them meanwhile
    // (the kernels only write tensors they created).
    Some(unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, n) })
}

/// A new uninitialised CPU f32 tensor and a writer for its elements.
fn output(shape: &[i64]) -> Tensor {
    Tensor::empty(shape, (Kind::Float, Device::Cpu))
}

fn floats_mut(t: &mut Tensor) -> &mut [f32] {
    let n = t.numel();
    if n == 0 {
        return &mut [];
    }
    // SAFETY: `t` was made here (by `output` or `Tensor::zeros`): contiguous, f32, CPU, `n`
    // elements, and no other handle to its storage exists yet.
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, n) }
}

/// What [`gru_cell_backward`] reads of one GRU step, each `[B, ·]` and contiguous.
pub(crate) struct GruStep<'a> {
    /// The LayerNorm input `linear([x, h])`, `[B, 3D]`, its mean and 1/std, `[B, 1]`.
    pub pre: &'a Tensor,
    pub mean: &'a Tensor,
    pub rstd: &'a Tensor,
    /// The LayerNorm output (with gain and bias), `[B, 3D]`: reset, candidate, update parts.
    pub norm: &'a Tensor,
    /// `σ(r)`, `tanh(σ(r)·c)`, `σ(u − 1)`, `[B, D]`.
    pub reset: &'a Tensor,
    pub cand: &'a Tensor,
    pub update: &'a Tensor,
    /// The cell's input state, `[B, D]`.
    pub h: &'a Tensor,
    /// The LayerNorm gain, `[3D]`.
    pub gain: &'a Tensor,
}

/// The gradients of one GRU step for `g_out = dL/dh'`: `(g_norm, g_pre, g_h, x̂)`, the same
/// maths as the libtorch ops of `LayerNormGru::cell_backward`. `None` when an input is not a
/// contiguous CPU f32 tensor.
pub(crate) fn gru_cell_backward(
    s: &GruStep,
    g_out: &Tensor,
) -> Option<(Tensor, Tensor, Tensor, Tensor)> {
    let (pre, mean, rstd, norm) = (
        floats(s.pre)?,
        floats(s.mean)?,
        floats(s.rstd)?,
        floats(s.norm)?,
    );
    let (reset, cand, update, h, gain, go) = (
        floats(s.reset)?,
        floats(s.cand)?,
        floats(s.update)?,
        floats(s.h)?,
        floats(s.gain)?,
        floats(g_out)?,
    );
    let d = h.len() / mean.len().max(1);
    let (rows, w) = (mean.len(), 3 * d);
    let sizes_fit = [pre, norm].iter().all(|t| t.len() == rows * w)
        && [reset, cand, update, h, go]
            .iter()
            .all(|t| t.len() == rows * d)
        && gain.len() == w;
    if !sizes_fit {
        return None;
    }
    let mut t_norm = output(&[rows as i64, w as i64]);
    let mut t_pre = output(&[rows as i64, w as i64]);
    let mut t_h = output(&[rows as i64, d as i64]);
    let mut t_hat = output(&[rows as i64, w as i64]);
    {
        let (g_norm, g_pre) = (floats_mut(&mut t_norm), floats_mut(&mut t_pre));
        let (g_h, hat) = (floats_mut(&mut t_h), floats_mut(&mut t_hat));
        for b in 0..rows {
            let (rd, rw) = (b * d..(b + 1) * d, b * w..(b + 1) * w);
            let gn = &mut g_norm[rw.clone()];
            let (go, c, u, hh, r) = (
                &go[rd.clone()],
                &cand[rd.clone()],
                &update[rd.clone()],
                &h[rd.clone()],
                &reset[rd.clone()],
            );
            let c_in = &norm[b * w + d..b * w + 2 * d];
            let gh = &mut g_h[rd];
            for j in 0..d {
                // h' = u·cand + (1 − u)·h; cand = tanh(σ(r)·c); σ' = y(1 − y), tanh' = 1 − y².
                let g_update = go[j] * (c[j] - hh[j]);
                let g_cand = go[j] * u[j];
                gh[j] = go[j] - g_cand;
                let g_product = g_cand * (1.0 - c[j] * c[j]);
                gn[j] = g_product * c_in[j] * (1.0 - r[j]) * r[j];
                gn[d + j] = g_product * r[j];
                gn[2 * d + j] = g_update * (1.0 - u[j]) * u[j];
            }
            // LayerNorm: with x̂ = (pre − mean)·rstd and g = g_norm·γ,
            // dL/dpre = rstd · (g − mean(g) − x̂ · mean(g · x̂)).
            let (x, xh, gp) = (&pre[rw.clone()], &mut hat[rw.clone()], &mut g_pre[rw]);
            let (m, rs) = (mean[b], rstd[b]);
            let (mut sum_g, mut sum_gx) = (0.0f32, 0.0f32);
            for k in 0..w {
                xh[k] = (x[k] - m) * rs;
                let g = gn[k] * gain[k];
                gp[k] = g;
                sum_g += g;
                sum_gx += g * xh[k];
            }
            let (mean_g, mean_gx) = (sum_g / w as f32, sum_gx / w as f32);
            for k in 0..w {
                gp[k] = (gp[k] - mean_g - xh[k] * mean_gx) * rs;
            }
        }
    }
    Some((t_norm, t_pre, t_h, t_hat))
}

/// The gradient of a straight-through categorical sample's logits: with `g = g_sample + carry`
/// reaching the sample (and so, straight through, the probabilities `p`) and `g_logits`
/// reaching the logits directly, `p · (g − Σ_class g·p) + g_logits` per group of `classes`.
/// All four are `[B, groups·classes]` (or the same elements shaped `[B, groups, classes]`);
/// the result is `[B, groups·classes]`.
pub(crate) fn categorical_backward(
    g_sample: &Tensor,
    carry: &Tensor,
    probs: &Tensor,
    g_logits: &Tensor,
    classes: usize,
) -> Option<Tensor> {
    let (gs, cz, p, gl) = (
        floats(g_sample)?,
        floats(carry)?,
        floats(probs)?,
        floats(g_logits)?,
    );
    let n = p.len();
    if [gs, cz, gl].iter().any(|t| t.len() != n) || classes == 0 || n % classes != 0 {
        return None;
    }
    let rows = carry.size()[0];
    let mut out = output(&[rows, n as i64 / rows.max(1)]);
    {
        let o = floats_mut(&mut out);
        for start in (0..n).step_by(classes) {
            let group = start..start + classes;
            let dot: f32 = group.clone().map(|i| (gs[i] + cz[i]) * p[i]).sum();
            for i in group {
                o[i] = p[i] * ((gs[i] + cz[i]) - dot) + gl[i];
            }
        }
    }
    Some(out)
}

/// The GRU input's gradients split from `g_xh = dL/d[x, h]`, `[B, hidden + D]`: ELU's backward
/// on the `x` part given its output `x`, `[B, hidden]` (`g · (x + 1)` where `x ≤ 0`), and
/// `g_h + g_xh[:, hidden..]` for the previous state, `[B, D]`.
pub(crate) fn gru_input_backward(
    g_xh: &Tensor,
    x: &Tensor,
    g_h: &Tensor,
) -> Option<(Tensor, Tensor)> {
    let (gxh, xv, gh) = (floats(g_xh)?, floats(x)?, floats(g_h)?);
    let rows = x.size()[0] as usize;
    let hidden = xv.len() / rows.max(1);
    let d = gh.len() / rows.max(1);
    if rows == 0
        || xv.len() != rows * hidden
        || gh.len() != rows * d
        || gxh.len() != rows * (hidden + d)
    {
        return None;
    }
    let mut t_x = output(&[rows as i64, hidden as i64]);
    let mut t_h = output(&[rows as i64, d as i64]);
    {
        let (gx, gp) = (floats_mut(&mut t_x), floats_mut(&mut t_h));
        for b in 0..rows {
            let row = &gxh[b * (hidden + d)..(b + 1) * (hidden + d)];
            for j in 0..hidden {
                let y = xv[b * hidden + j];
                gx[b * hidden + j] = if y <= 0.0 { row[j] * (y + 1.0) } else { row[j] };
            }
            for j in 0..d {
                gp[b * d + j] = gh[b * d + j] + row[hidden + j];
            }
        }
    }
    Some((t_x, t_h))
}

/// The class each group of `probs` draws by inverse CDF from its uniform number: the number of
/// classes whose cumulative probability is below `u`, at most `classes − 1`. The cumulative
/// sums are libtorch's CPU `cumsum` exactly (accumulated in f64, each prefix rounded to f32),
/// so the draw is the one of `dist::sample_index`'s ops. `probs: [..., C]`, `uniform: [...]`;
/// calls `draw(group, class)` for each group in order.
pub(crate) fn inverse_cdf(
    probs: &Tensor,
    uniform: &Tensor,
    classes: usize,
    mut draw: impl FnMut(usize, usize),
) -> Option<()> {
    let (p, u) = (floats(probs)?, floats(uniform)?);
    if classes == 0 || p.len() != u.len() * classes {
        return None;
    }
    for (g, (row, &ug)) in p.chunks_exact(classes).zip(u).enumerate() {
        let mut acc = 0f64;
        let mut below = 0;
        for &pi in row {
            acc += f64::from(pi);
            below += usize::from((acc as f32) < ug);
        }
        draw(g, below.min(classes - 1));
    }
    Some(())
}

/// [`inverse_cdf`]'s draws as one-hot vectors, shaped like `probs`.
pub(crate) fn sample_onehot(probs: &Tensor, uniform: &Tensor, classes: usize) -> Option<Tensor> {
    let mut out = Tensor::zeros(probs.size(), (Kind::Float, Device::Cpu));
    let o = floats_mut(&mut out);
    inverse_cdf(probs, uniform, classes, |g, c| o[g * classes + c] = 1.0)?;
    Some(out)
}

/// [`inverse_cdf`]'s draws as class indices (int64), shaped like `uniform`.
pub(crate) fn sample_index(probs: &Tensor, uniform: &Tensor, classes: usize) -> Option<Tensor> {
    let mut index = vec![0i64; uniform.numel()];
    inverse_cdf(probs, uniform, classes, |g, c| index[g] = c as i64)?;
    Some(Tensor::from_slice(&index).reshape(uniform.size()))
}

/// For the tests: `a` equals `b` within 1e-6 of `b`'s largest element, which must not vanish.
#[cfg(test)]
pub(crate) fn assert_close(name: &str, a: &Tensor, b: &Tensor) {
    assert_eq!(a.size(), b.size(), "{name}");
    let err = (a - b).abs().max().double_value(&[]);
    let scale = b.abs().max().double_value(&[]);
    assert!(scale > 1e-3, "{name}: a vanishing gradient tests nothing");
    assert!(
        err <= 1e-6 * scale,
        "{name}: max error {err} at scale {scale}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn randn(shape: &[i64]) -> Tensor {
        Tensor::randn(shape, (Kind::Float, Device::Cpu))
    }

    #[test]
    fn the_categorical_backward_matches_softmax_backward() {
        tch::manual_seed(3);
        let (b, groups, classes) = (5, 4, 6);
        let probs = randn(&[b, groups, classes]).softmax(-1, Kind::Float);
        let (g_sample, carry) = (randn(&[b, groups * classes]), randn(&[b, groups * classes]));
        let g_logits = randn(&[b, groups, classes]);
        let kernel = categorical_backward(&g_sample, &carry, &probs, &g_logits, 6).unwrap();
        let g = (&g_sample + &carry).reshape([b, groups, classes]);
        let ops = (Tensor::internal_softmax_backward_data(&g, &probs, -1, Kind::Float) + &g_logits)
            .reshape([b, groups * classes]);
        assert_close("g_logits", &kernel, &ops);
    }

    #[test]
    fn the_gru_input_backward_matches_elu_backward() {
        tch::manual_seed(4);
        let (b, hidden, d) = (5, 7, 3);
        let x = randn(&[b, hidden]).elu();
        let (g_xh, g_h) = (randn(&[b, hidden + d]), randn(&[b, d]));
        let (g_x, g_prev) = gru_input_backward(&g_xh, &x, &g_h).unwrap();
        let ops_x = Tensor::elu_backward(&g_xh.narrow(1, 0, hidden), 1.0, 1.0, 1.0, true, &x);
        assert_close("g_x", &g_x, &ops_x);
        assert_close("g_prev_h", &g_prev, &(&g_h + g_xh.narrow(1, hidden, d)));
    }

    #[test]
    fn the_sampler_draws_what_the_libtorch_ops_draw() {
        tch::manual_seed(5);
        for (groups, classes) in [(4096, 8), (512, 32), (64, 3)] {
            let probs = (randn(&[groups, classes]) * 3.0).softmax(-1, Kind::Float);
            let cdf = probs.cumsum(-1, Kind::Float);
            // Random numbers, and the edges: exactly on a cumulative sum, 0, and above every
            // sum (1 − 2⁻²⁴ can exceed the last sum's rounding).
            let picks = Tensor::randint(classes, [groups], (Kind::Int64, Device::Cpu));
            let on_cdf = cdf.gather(1, &picks.unsqueeze(1), false).squeeze_dim(1);
            let edges = Tensor::cat(
                &[
                    Tensor::rand([groups], (Kind::Float, Device::Cpu)),
                    on_cdf,
                    Tensor::zeros([groups], (Kind::Float, Device::Cpu)),
                    Tensor::full(
                        [groups],
                        1.0 - f64::powi(2.0, -24),
                        (Kind::Float, Device::Cpu),
                    ),
                ],
                0,
            );
            let probs = probs.repeat([4, 1]);
            let ops = crate::dist::sample_index_ops(&probs, &edges, classes);
            let index = sample_index(&probs, &edges, classes as usize).unwrap();
            assert!(index.equal(&ops), "{groups} × {classes}: the draws differ");
            let onehot = sample_onehot(&probs, &edges, classes as usize).unwrap();
            assert!(onehot.equal(&ops.one_hot(classes).to_kind(Kind::Float)));
        }
    }

    #[test]
    fn a_strided_tensor_is_not_taken() {
        let t = randn(&[4, 6]);
        assert!(floats(&t).is_some());
        assert!(floats(&t.narrow(1, 2, 2)).is_none());
        assert!(floats(&t.to_kind(Kind::Double)).is_none());
    }
}
