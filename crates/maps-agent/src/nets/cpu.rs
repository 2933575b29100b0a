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
pub(crate) fn output(shape: &[i64]) -> Tensor {
    Tensor::empty(shape, (Kind::Float, Device::Cpu))
}

pub(crate) fn floats_mut(t: &mut Tensor) -> &mut [f32] {
    let n = t.numel();
    if n == 0 {
        return &mut [];
    }
    // SAFETY: `t` was made here (by `output` or `Tensor::zeros`): contiguous, f32, CPU, `n`
    // elements, and no other handle to its storage exists yet.
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, n) }
}

/// The elements of an existing contiguous CPU f32 tensor, to update in place (an optimizer's
/// parameters and moments); `None` when `t` is not one.
///
/// # Safety
/// While the slice lives, no other slice or libtorch op reads or writes `t`'s storage, and
/// no tensor that autograd saved for a backward still to run shares it.
pub(crate) unsafe fn floats_in_place(t: &mut Tensor) -> Option<&mut [f32]> {
    floats(t)?;
    // SAFETY: `floats` checked that `t` holds `numel` contiguous f32 values on the CPU; the
    // caller promised that nothing else touches them meanwhile.
    Some(unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) })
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
    let values = GruRows::of(s.pre, s.mean, s.rstd, s.norm, s.reset, s.cand, s.update)?;
    let (h, gain, go) = (floats(s.h)?, floats(s.gain)?, floats(g_out)?);
    let d = h.len() / values.mean.len().max(1);
    let (rows, w) = (values.mean.len(), 3 * d);
    let sizes_fit = [values.pre, values.norm]
        .iter()
        .all(|t| t.len() == rows * w)
        && [values.reset, values.cand, values.update, h, go]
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
            let row = values.row(b, &h[rd.clone()]);
            let out = GruRowGrads {
                g_norm: &mut g_norm[rw.clone()],
                g_pre: &mut g_pre[rw.clone()],
                g_h: &mut g_h[rd.clone()],
                hat: &mut hat[rw],
            };
            gru_row_backward(&row, gain, &go[rd], out);
        }
    }
    Some((t_norm, t_pre, t_h, t_hat))
}

/// One row of a GRU step's values (see [`GruStep`]): `pre`, `norm` of `3D`, the rest of `D`.
pub(crate) struct GruRow<'a> {
    pub pre: &'a [f32],
    pub mean: f32,
    pub rstd: f32,
    pub norm: &'a [f32],
    pub reset: &'a [f32],
    pub cand: &'a [f32],
    pub update: &'a [f32],
    pub h: &'a [f32],
}

/// A GRU step's values for many rows, `[rows, ·]` like [`GruRow`]'s (`mean`, `rstd`: one per
/// row), read one row at a time.
pub(crate) struct GruRows<'a> {
    pub pre: &'a [f32],
    pub mean: &'a [f32],
    pub rstd: &'a [f32],
    pub norm: &'a [f32],
    pub reset: &'a [f32],
    pub cand: &'a [f32],
    pub update: &'a [f32],
}

impl<'a> GruRows<'a> {
    /// The values of contiguous CPU f32 tensors, in the order of the fields; `None` when one
    /// is not.
    pub(crate) fn of(
        pre: &'a Tensor,
        mean: &'a Tensor,
        rstd: &'a Tensor,
        norm: &'a Tensor,
        reset: &'a Tensor,
        cand: &'a Tensor,
        update: &'a Tensor,
    ) -> Option<Self> {
        Some(GruRows {
            pre: floats(pre)?,
            mean: floats(mean)?,
            rstd: floats(rstd)?,
            norm: floats(norm)?,
            reset: floats(reset)?,
            cand: floats(cand)?,
            update: floats(update)?,
        })
    }

    /// Row `r`, whose cell read the state `h` (`D` values).
    pub(crate) fn row(&self, r: usize, h: &'a [f32]) -> GruRow<'a> {
        let d = h.len();
        let (rd, rw) = (r * d..(r + 1) * d, r * 3 * d..(r + 1) * 3 * d);
        GruRow {
            pre: &self.pre[rw.clone()],
            mean: self.mean[r],
            rstd: self.rstd[r],
            norm: &self.norm[rw],
            reset: &self.reset[rd.clone()],
            cand: &self.cand[rd.clone()],
            update: &self.update[rd],
            h,
        }
    }
}

/// Where [`gru_row_backward`] writes one row's gradients (and `x̂`).
pub(crate) struct GruRowGrads<'a> {
    pub g_norm: &'a mut [f32],
    pub g_pre: &'a mut [f32],
    pub g_h: &'a mut [f32],
    pub hat: &'a mut [f32],
}

/// The backward of one row of a GRU step for `go = dL/dh'`.
pub(crate) fn gru_row_backward(v: &GruRow, gain: &[f32], go: &[f32], out: GruRowGrads) {
    let d = v.h.len();
    let w = 3 * d;
    let (gn, gh) = (out.g_norm, out.g_h);
    let c_in = &v.norm[d..2 * d];
    for j in 0..d {
        // h' = u·cand + (1 − u)·h; cand = tanh(σ(r)·c); σ' = y(1 − y), tanh' = 1 − y².
        let (c, u, r) = (v.cand[j], v.update[j], v.reset[j]);
        let g_update = go[j] * (c - v.h[j]);
        let g_cand = go[j] * u;
        gh[j] = go[j] - g_cand;
        let g_product = g_cand * (1.0 - c * c);
        gn[j] = g_product * c_in[j] * (1.0 - r) * r;
        gn[d + j] = g_product * r;
        gn[2 * d + j] = g_update * (1.0 - u) * u;
    }
    // LayerNorm: with x̂ = (pre − mean)·rstd and g = g_norm·γ,
    // dL/dpre = rstd · (g − mean(g) − x̂ · mean(g · x̂)).
    let (xh, gp) = (out.hat, out.g_pre);
    let (m, rs) = (v.mean, v.rstd);
    let (mut sum_g, mut sum_gx) = (0.0f32, 0.0f32);
    for k in 0..w {
        xh[k] = (v.pre[k] - m) * rs;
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

/// One group's straight-through categorical backward (see [`categorical_backward`]): `out =
/// p · (g − Σ g·p) + g_logits` with `g = g_sample + carry`.
pub(crate) fn categorical_group_backward(
    gs: &[f32],
    cz: &[f32],
    p: &[f32],
    gl: &[f32],
    out: &mut [f32],
) {
    let dot: f32 = (0..p.len()).map(|i| (gs[i] + cz[i]) * p[i]).sum();
    for i in 0..p.len() {
        out[i] = p[i] * ((gs[i] + cz[i]) - dot) + gl[i];
    }
}

/// The class of one group drawn by inverse CDF from `u` (see [`inverse_cdf`]).
pub(crate) fn draw_class(probs: &[f32], u: f32) -> usize {
    let mut acc = 0f64;
    let mut below = 0;
    for &pi in probs {
        acc += f64::from(pi);
        below += usize::from((acc as f32) < u);
    }
    below.min(probs.len() - 1)
}

/// Where [`gru_row_forward`] writes one row of a GRU step (the values [`GruRow`] reads).
pub(crate) struct GruRowValues<'a> {
    pub mean: &'a mut f32,
    pub rstd: &'a mut f32,
    pub norm: &'a mut [f32],
    pub reset: &'a mut [f32],
    pub cand: &'a mut [f32],
    pub update: &'a mut [f32],
    pub out: &'a mut [f32],
}

/// One row of `LayerNormGru::cell` from its pre-activations `pre` (`3D`) and state `h` (`D`):
/// LayerNorm with gain and bias (mean and biased variance, two passes), then the gates.
pub(crate) fn gru_row_forward(
    pre: &[f32],
    h: &[f32],
    gain: &[f32],
    bias: &[f32],
    eps: f64,
    v: GruRowValues,
) {
    let (d, w) = (h.len(), pre.len());
    let mean = pre.iter().sum::<f32>() / w as f32;
    let var = pre.iter().map(|&x| (x - mean) * (x - mean)).sum::<f32>() / w as f32;
    let rstd = 1.0 / (var + eps as f32).sqrt();
    (*v.mean, *v.rstd) = (mean, rstd);
    for k in 0..w {
        v.norm[k] = (pre[k] - mean) * rstd * gain[k] + bias[k];
    }
    let (r, rest) = v.norm.split_at(d);
    let (c, u) = rest.split_at(d);
    for j in 0..d {
        v.reset[j] = sigmoid(r[j]);
    }
    for j in 0..d {
        v.cand[j] = tanh(v.reset[j] * c[j]);
    }
    for j in 0..d {
        v.update[j] = sigmoid(u[j] - 1.0);
    }
    for j in 0..d {
        v.out[j] = h[j] + v.update[j] * (v.cand[j] - h[j]);
    }
}

/// `eˣ` in f32 without a libm call, so that loops over slices vectorise: Cephes' `expf` (range
/// reduction by ln 2, a degree-6 polynomial, the power of two set in the exponent bits), within
/// a few ulp; `x` is clamped to [−87.3, 88], where the result stays a normal f32.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    // Adding 1.5·2²³ rounds to an integer, which then sits in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.3, 88.0);
    let shifted = x * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let k = shifted.to_bits().wrapping_sub(ROUND.to_bits()) as i32;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    let e = p * r * r + r + 1.0;
    e * f32::from_bits(((k + 127) << 23) as u32)
}

/// `σ(x) = 1 / (1 + e⁻ˣ)` with [`exp`].
#[inline(always)]
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// `tanh(x) = sign(x) · (1 − e) / (1 + e)` with `e = e^(−2|x|)` from [`exp`]: an absolute error
/// of about 1e-7 (near 0 a relative one larger than libm's).
#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    let e = exp(-2.0 * x.abs());
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// ELU (α = 1) in place: `eˣ − 1` where `x ≤ 0`, with [`exp`].
pub(crate) fn elu(x: &mut [f32]) {
    for v in x {
        let negative = exp(v.min(0.0)) - 1.0;
        *v = if *v > 0.0 { *v } else { negative };
    }
}

/// ELU's backward in place on `g`, given ELU's output `y`: `g · (y + 1)` where `y ≤ 0`.
pub(crate) fn elu_backward(g: &mut [f32], y: &[f32]) {
    for (g, &y) in g.iter_mut().zip(y) {
        *g = if y <= 0.0 { *g * (y + 1.0) } else { *g };
    }
}

/// The softmax of each group of `classes` logits, with [`exp`].
pub(crate) fn softmax(logits: &[f32], probs: &mut [f32], classes: usize) {
    for (l, p) in logits
        .chunks_exact(classes)
        .zip(probs.chunks_exact_mut(classes))
    {
        let max = l.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for (p, &l) in p.iter_mut().zip(l) {
            *p = exp(l - max);
        }
        let sum: f32 = p.iter().sum();
        for p in p.iter_mut() {
            *p /= sum;
        }
    }
}

/// `c = β·c + a · b` for row-major `a` `[m, k]` and `c` `[m, n]` with row strides `lda` and
/// `ldc`, and `b` `[k, n]` given by its element strides `(rsb, csb)` (a transposed weight
/// `[n, k]` is `(1, k)`); `β = 0` overwrites `c`. matrixmultiply's kernels: no dispatch, no
/// allocation, for small products ([`super::packed::Packed`] uses it where it has no kernel of
/// its own).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    (m, k, n): (usize, usize, usize),
    a: &[f32],
    lda: usize,
    b: &[f32],
    (rsb, csb): (usize, usize),
    beta: f32,
    c: &mut [f32],
    ldc: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        k == 0 || a.len() >= (m - 1) * lda + k,
        "gemm: a is too short"
    );
    assert!(
        k == 0 || b.len() > (k - 1) * rsb + (n - 1) * csb,
        "gemm: b is too short"
    );
    assert!(c.len() >= (m - 1) * ldc + n, "gemm: c is too short");
    // SAFETY: the asserts keep every element the strides address inside its slice; `c` is a
    // unique borrow, so it overlaps neither `a` nor `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            lda as isize,
            1,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            ldc as isize,
            1,
        );
    }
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
            let g = start..start + classes;
            categorical_group_backward(
                &gs[g.clone()],
                &cz[g.clone()],
                &p[g.clone()],
                &gl[g.clone()],
                &mut o[g],
            );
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
        draw(g, draw_class(row, ug));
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
    fn the_fast_exponentials_are_within_a_few_ulp() {
        let (mut exp_rel, mut tanh_abs, mut sigmoid_abs, mut elu_abs) = (0f64, 0f64, 0f64, 0f64);
        for i in 0..400_001 {
            let x = -40.0 + 80.0 * i as f32 / 400_000.0;
            let xd = f64::from(x);
            exp_rel = exp_rel.max((f64::from(exp(x)) - xd.exp()).abs() / xd.exp());
            tanh_abs = tanh_abs.max((f64::from(tanh(x)) - xd.tanh()).abs());
            sigmoid_abs =
                sigmoid_abs.max((f64::from(sigmoid(x)) - 1.0 / (1.0 + (-xd).exp())).abs());
            let mut y = [x];
            elu(&mut y);
            let want = if x > 0.0 { xd } else { xd.exp_m1() };
            elu_abs = elu_abs.max((f64::from(y[0]) - want).abs());
        }
        assert!(exp_rel < 2e-7, "exp: relative error {exp_rel}");
        assert!(tanh_abs < 2e-7, "tanh: absolute error {tanh_abs}");
        assert!(sigmoid_abs < 2e-7, "sigmoid: absolute error {sigmoid_abs}");
        assert!(elu_abs < 2e-7, "elu: absolute error {elu_abs}");
        assert_eq!((tanh(0.0), sigmoid(0.0)), (0.0, 0.5));
        assert!(
            exp(-1e4) > 0.0 && exp(1e4).is_finite(),
            "clamped, never 0 or infinite"
        );
    }

    #[test]
    fn a_strided_tensor_is_not_taken() {
        let t = randn(&[4, 6]);
        assert!(floats(&t).is_some());
        assert!(floats(&t.narrow(1, 2, 2)).is_none());
        assert!(floats(&t.to_kind(Kind::Double)).is_none());
    }
}
