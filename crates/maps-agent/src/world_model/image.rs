//! A tile model's image likelihood by hand: the encoder's first layer and the decoder's last
//! are tile layers of one kernel `k` (kernel = stride, the `macrogrid-cpu` preset's), in f32 on
//! the CPU.
//!
//! The frames are cut once into `k×k` tiles in the kernels' (channel, row, column) order, which
//! is both the encoder's input and the layout the decoder's last product writes, so the
//! Gaussian likelihood compares the two without moving an image back to `[N, C, H, W]`. The
//! last product, the likelihood and its gradient run here in a few passes over the images (an
//! update's largest tensors), where autograd's ops would make a dozen; autograd takes over at
//! the last layer's input, through [`super::HandGrads`]' surrogate.

use tch::{Device, Kind, Tensor};

use crate::nets::cpu;
use crate::nets::ConvDecoder;

/// Defines `fn NAME(args)` whose body is compiled three times — for AVX-512, for AVX2 and
/// for the baseline — and run in the best version the CPU has: the same operations in the
/// same order each time (plain multiplications and additions, no fused multiply-add), so the
/// same bits on every CPU.
macro_rules! vectorised {
    ($(#[$meta:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            unsafe fn avx512($($arg: $ty),*) {
                body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            unsafe fn avx2($($arg: $ty),*) {
                body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512F (checked just above).
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2 (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

/// How the frames of a batch are cut: `k×k` tiles, `rows × cols` of them per frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Tiles {
    pub k: i64,
    pub rows: i64,
    pub cols: i64,
}

/// Every frame's bytes, time-major, cut into tiles: row `(n·rows + i)·cols + j` holds tile
/// `(i, j)` of frame `n = t·B + b` as `C·k·k` bytes, channel-major (the kernels' order). The
/// passes below read their rows and scale them as the encoder's input is, `x / 255 − 0.5`.
///
/// # Shapes
/// `obs: [B, T, H, W, C]` u8 (contiguous, CPU) → `[T·B·rows·cols, C·k·k]` u8.
pub(super) fn tile_bytes(obs: &Tensor, t: Tiles) -> Tensor {
    let s = obs.size();
    let (b, steps, h, w, c) = (s[0], s[1], s[2], s[3], s[4]);
    let k = t.k;
    let obs = obs.contiguous();
    let [bu, tu, hu, wu, cu, ku] = [b, steps, h, w, c, k].map(|v| v as usize);
    // SAFETY: a contiguous CPU u8 tensor holds `numel` bytes at `data_ptr`, kept alive by
    // `obs`; nothing writes them meanwhile.
    let src = unsafe { std::slice::from_raw_parts(obs.data_ptr() as *const u8, obs.numel()) };
    let (rows, cols) = (t.rows as usize, t.cols as usize);
    let tile = cu * ku * ku;
    let mut out = vec![0u8; bu * tu * rows * cols * tile];
    // Frame by frame, pixel row by pixel row: each row of `k` pixels of a channel goes to its
    // tile's row, read with the channel's stride and written contiguously.
    for (f, out) in out.chunks_exact_mut(rows * cols * tile).enumerate() {
        let (step, env) = (f / bu, f % bu);
        let frame = &src[(env * tu + step) * hu * wu * cu..][..hu * wu * cu];
        for i in 0..rows {
            for y in 0..ku {
                let line = &frame[(i * ku + y) * wu * cu..][..cols * ku * cu];
                for (j, pixels) in line.chunks_exact(ku * cu).enumerate() {
                    let tile_out = &mut out[(i * cols + j) * tile..][..tile];
                    for ch in 0..cu {
                        let dst = &mut tile_out[(ch * ku + y) * ku..][..ku];
                        for (d, px) in dst.iter_mut().zip(pixels.chunks_exact(cu)) {
                            *d = px[ch];
                        }
                    }
                }
            }
        }
    }
    Tensor::from_slice(&out).reshape([b * steps * t.rows * t.cols, c * k * k])
}

/// A row of tile bytes as the encoder sees it, `x / 255 − 0.5` (the same bits as
/// `WorldModel::preprocess`).
#[inline(always)]
fn scaled(bytes: &[u8], out: &mut [f32]) {
    for (o, &b) in out.iter_mut().zip(bytes) {
        *o = b as f32 / 255.0 - 0.5;
    }
}

/// The bytes of `tiles` ([`tile_bytes`]).
fn bytes(tiles: &Tensor) -> Option<&[u8]> {
    if tiles.device() != Device::Cpu || tiles.kind() != Kind::Uint8 || !tiles.is_contiguous() {
        return None;
    }
    // SAFETY: a contiguous CPU u8 tensor holds `numel` bytes at `data_ptr`, kept alive by
    // `tiles`; nothing writes them meanwhile.
    Some(unsafe { std::slice::from_raw_parts(tiles.data_ptr() as *const u8, tiles.numel()) })
}

/// The encoder's first (tile) layer before its activation, by hand: `b + x·Wᵀ` for every tile
/// row `x` of [`tile_bytes`] (scaled), with four interleaved partial sums per output.
///
/// # Shapes
/// `tiles: [R, D]` u8, `weight: [C_out, C, k, k]` (D = C·k·k), `bias: [C_out]` → `[R, C_out]`.
pub(super) fn encode_tiles(tiles: &Tensor, weight: &Tensor, bias: &Tensor) -> Option<Tensor> {
    let x = bytes(tiles)?;
    let cout = weight.size()[0] as usize;
    let w = weight.detach().reshape([cout as i64, -1]).tr().contiguous();
    let (w, b) = (
        cpu::floats(&w)?.to_vec(),
        cpu::floats(&bias.detach().contiguous())?.to_vec(),
    );
    let d = w.len() / cout;
    if d == 0 || x.len() % d != 0 {
        return None;
    }
    let rows = x.len() / d;
    let mut out = cpu::output(&[rows as i64, cout as i64]);
    let o = cpu::floats_mut(&mut out);
    encode_rows(x, &w, &b, o);
    Some(out)
}

vectorised! {
    /// [`encode_tiles`]' loop: each row's bytes scaled, then its products (`wt` `[D, C_out]`).
    fn encode_rows(x: &[u8], wt: &[f32], b: &[f32], o: &mut [f32]) {
        let cout = b.len();
        let d = wt.len() / cout;
        let mut row = vec![0f32; d];
        let mut partial = vec![0f32; 4 * cout];
        for (xs, o) in x.chunks_exact(d).zip(o.chunks_exact_mut(cout)) {
            scaled(xs, &mut row);
            four_partial_products(&row, wt, cout, &mut partial, o);
            for (o, &b) in o.iter_mut().zip(b) {
                *o += b;
            }
        }
    }
}

/// `o = Σ_j v[j] · wt[j, :]` (`wt`: `[len(v), n]`) in four partial sums over `j mod 4`, added
/// pairwise. The common widths are constants, so that the partial sums stay in registers
/// while `v` streams; any other width runs the same order of operations over slices.
#[inline(always)]
fn four_partial_products(v: &[f32], wt: &[f32], n: usize, partial: &mut [f32], o: &mut [f32]) {
    match n {
        8 => four_partial_fixed::<8>(v, wt, o),
        16 => four_partial_fixed::<16>(v, wt, o),
        32 => four_partial_fixed::<32>(v, wt, o),
        _ => {
            partial.fill(0.0);
            for (vs, wts) in v.chunks(4).zip(wt.chunks(4 * n)) {
                let parts = partial.chunks_exact_mut(n);
                for (p, (&v, w)) in parts.zip(vs.iter().zip(wts.chunks_exact(n))) {
                    for (p, &w) in p.iter_mut().zip(w) {
                        *p += v * w;
                    }
                }
            }
            let (p01, p23) = partial.split_at(2 * n);
            let (p0, p1) = p01.split_at(n);
            let (p2, p3) = p23.split_at(n);
            for (c, o) in o.iter_mut().enumerate() {
                *o = (p0[c] + p1[c]) + (p2[c] + p3[c]);
            }
        }
    }
}

/// [`four_partial_products`] for a width known at compile time.
#[inline(always)]
fn four_partial_fixed<const N: usize>(v: &[f32], wt: &[f32], o: &mut [f32]) {
    let mut p = [[0f32; N]; 4];
    for (vs, wts) in v.chunks(4).zip(wt.chunks(4 * N)) {
        for (q, &v) in vs.iter().enumerate() {
            let w: &[f32; N] = wts[q * N..][..N].try_into().expect("N values");
            for c in 0..N {
                p[q][c] += v * w[c];
            }
        }
    }
    for (c, o) in o.iter_mut().take(N).enumerate() {
        *o = (p[0][c] + p[1][c]) + (p[2][c] + p[3][c]);
    }
}

/// The gradients of the encoder's first layer from `dL/d pre` `[R, C_out]` (what autograd
/// left in the pre-activation [`encode_tiles`] made): `dL/dW = gᵀ·x` `[C_out, C, k, k]` and
/// `dL/db = Σ_r g` `[C_out]`, by hand over the tile bytes (summed per 1,024 rows in f32, then
/// in f64).
pub(super) fn encoder_tile_grads(
    tiles: &Tensor,
    g_pre: &Tensor,
    weight: &Tensor,
) -> Option<(Tensor, Tensor)> {
    let x = bytes(tiles)?;
    let g_pre = g_pre.contiguous();
    let g = cpu::floats(&g_pre)?;
    let cout = weight.size()[0] as usize;
    let d = weight.numel() / cout.max(1);
    if d == 0 || x.len() % d != 0 || g.len() != x.len() / d * cout {
        return None;
    }
    let mut g_w = vec![0f64; cout * d];
    let mut g_b = vec![0f64; cout];
    weight_grad_rows(x, g, &mut g_w, &mut g_b);
    let as_tensor =
        |v: &[f64]| Tensor::from_slice(&v.iter().map(|&x| x as f32).collect::<Vec<_>>());
    Some((as_tensor(&g_w).reshape(weight.size()), as_tensor(&g_b)))
}

vectorised! {
    /// [`encoder_tile_grads`]' loop: `g_w` `[C_out, D]` and `g_b` `[C_out]` gather the rows'
    /// products in f32 per 1,024 rows, then in f64.
    fn weight_grad_rows(x: &[u8], g: &[f32], g_w: &mut [f64], g_b: &mut [f64]) {
        let cout = g_b.len();
        let d = g_w.len() / cout;
        let mut row = vec![0f32; d];
        let mut part_w = vec![0f32; cout * d];
        let mut part_b = vec![0f32; cout];
        for (xs, gs) in x.chunks(1024 * d).zip(g.chunks(1024 * cout)) {
            part_w.fill(0.0);
            part_b.fill(0.0);
            for (xs, gs) in xs.chunks_exact(d).zip(gs.chunks_exact(cout)) {
                scaled(xs, &mut row);
                for ((&gc, pw), pb) in gs.iter().zip(part_w.chunks_exact_mut(d)).zip(&mut part_b) {
                    *pb += gc;
                    for (pw, &x) in pw.iter_mut().zip(&row) {
                        *pw += gc * x;
                    }
                }
            }
            for (t, &v) in g_w.iter_mut().zip(&part_w) {
                *t += v as f64;
            }
            for (t, &v) in g_b.iter_mut().zip(&part_b) {
                *t += v as f64;
            }
        }
    }
}

/// The tiles as the encoder's input, `x / 255 − 0.5`, with libtorch's ops: the reference of
/// the tests.
#[cfg(test)]
fn tiles_by_ops(obs: &Tensor, t: Tiles) -> Tensor {
    let s = obs.size();
    let (b, steps, c, k) = (s[0], s[1], s[4], t.k);
    let x = obs.transpose(0, 1).to_kind(Kind::Float) / 255.0 - 0.5;
    x.narrow(2, 0, t.rows * k)
        .narrow(3, 0, t.cols * k)
        .reshape([steps * b, t.rows, k, t.cols, k, c])
        .permute([0, 1, 3, 5, 2, 4])
        .reshape([steps * b * t.rows * t.cols, c * k * k])
}

/// What [`tile_nll`] returns: each frame's negative log-likelihood `[N]` (no graph) and the
/// `(tensor, dL/d tensor)` pairs autograd takes the rest of the backward pass from: the last
/// layer's weight and bias, and its input.
pub(super) struct TileNll {
    pub nll: Tensor,
    pub grads: Vec<(Tensor, Tensor)>,
}

/// The decoder's image likelihood, unit-variance Gaussian as `normal_log_prob` summed over a
/// frame, with the gradients of `scale · Σ_n nll_n` (`scale` = image scale / frames). `None`
/// where the decoder's last layer is not a tile layer of `t.k` making `t`'s grid, or a tensor is
/// not a contiguous CPU f32 one.
///
/// # Shapes
/// `feat: [N, F]`, `target: [N·rows·cols, C·k·k]` ([`tiles_of`]) → `nll: [N]`.
pub(super) fn tile_nll(
    decoder: &ConvDecoder,
    feat: &Tensor,
    target: &Tensor,
    t: Tiles,
    scale: f64,
) -> Option<TileNll> {
    let (k, weight, bias) = decoder.last_tile()?;
    if k != t.k {
        return None;
    }
    let hidden = decoder.forward_hidden(feat);
    let s = hidden.size();
    let (n, cin) = (s[0], s[1]);
    if (s[2], s[3]) != (t.rows, t.cols) {
        return None;
    }
    let cout = weight.size()[1];
    let cols = cout * k * k;
    // The cells of the last layer's input, one row each: what autograd goes on from.
    let cells = hidden.permute([0, 2, 3, 1]).contiguous().reshape([-1, cin]);
    let w = weight.detach().reshape([cin, cols]).contiguous();
    let b = bias
        .detach()
        .unsqueeze(1)
        .expand([cout, k * k], false)
        .reshape([cols])
        .contiguous();
    let cells_now = cells.detach();
    let per_frame = (t.rows * t.cols) as usize;
    let pass = Pass {
        cells: cpu::floats(&cells_now)?,
        weight: cpu::floats(&w)?,
        bias: cpu::floats(&b)?,
        target: bytes(target)?,
        cin: cin as usize,
        cols: cols as usize,
        per_frame,
        scale: scale as f32,
    };
    let grads = pass.run()?;
    debug_assert_eq!(grads.nll.len(), n as usize);
    let from = |v: &[f64], shape: &[i64]| {
        let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        Tensor::from_slice(&v).reshape(shape)
    };
    let g_weight = from(&grads.weight, &[cin, cout, k, k]);
    let g_bias = from(&grads.bias, &[cout, k * k]).sum_dim_intlist(1, false, Kind::Float);
    Some(TileNll {
        nll: Tensor::from_slice(&grads.nll),
        grads: vec![
            (weight.shallow_clone(), g_weight),
            (bias.shallow_clone(), g_bias),
            (cells, grads.cells),
        ],
    })
}

/// The inputs of the fused pass of the decoder's last tile layer, each row-major.
struct Pass<'a> {
    /// The layer's input, `[R, cin]` (R = frames · per_frame).
    cells: &'a [f32],
    /// Its weight as `[cin, cols]` and bias per output column `[cols]` (cols = C·k·k).
    weight: &'a [f32],
    bias: &'a [f32],
    /// The frames' tile bytes, `[R, cols]` ([`tile_bytes`]).
    target: &'a [u8],
    cin: usize,
    cols: usize,
    per_frame: usize,
    /// The factor of the gradient: image scale / frames.
    scale: f32,
}

/// What the pass returns: each frame's NLL, `dL/d cells` `[R, cin]`, and `dL/d weight`
/// `[cin·cols]` and `dL/d bias` per column `[cols]`, summed in f64.
struct PassGrads {
    nll: Vec<f32>,
    cells: Tensor,
    weight: Vec<f64>,
    bias: Vec<f64>,
}

impl Pass<'_> {
    /// One pass over the rows, each row's product, difference and gradients in L1: `μ = b +
    /// cells·W`, `nll += ½ (μ − x)²`, `g = scale·(μ − x)`, `dL/d cells = g·Wᵀ`, `dL/d W +=
    /// cellsᵀ·g`. Neither the decoder's image nor its gradient (`[R, cols]`, an update's largest
    /// tensors) is written to memory. Products and sums are plain multiplications and additions
    /// in a fixed order (no fused multiply-add), so every CPU gives the same bits; the AVX2 or
    /// AVX-512 build of the loop is chosen at run time. `None` when the sizes disagree.
    fn run(&self) -> Option<PassGrads> {
        let (cin, cols) = (self.cin, self.cols);
        let rows = self.cells.len() / cin.max(1);
        let fits = self.cells.len() == rows * cin
            && self.target.len() == rows * cols
            && self.weight.len() == cin * cols
            && self.bias.len() == cols
            && self.per_frame > 0
            && rows.is_multiple_of(self.per_frame);
        if !fits {
            return None;
        }
        let mut g_cells = cpu::output(&[rows as i64, cin as i64]);
        let out = cpu::floats_mut(&mut g_cells);
        let mut grads = PassGrads {
            nll: vec![0.0; rows / self.per_frame],
            cells: Tensor::new(),
            weight: vec![0.0; cin * cols],
            bias: vec![0.0; cols],
        };
        pass_rows(self, out, &mut grads);
        grads.cells = g_cells;
        Some(grads)
    }

    /// [`Self::rows`] with the common input widths as constants, so that the inner loops are
    /// fixed-length and stay in registers.
    #[inline(always)]
    fn rows_of_width(&self, out: &mut [f32], grads: &mut PassGrads) {
        match self.cin {
            8 => self.rows(8, out, grads),
            16 => self.rows(16, out, grads),
            32 => self.rows(32, out, grads),
            n => self.rows(n, out, grads),
        }
    }

    /// The loop of [`Self::run`], frame by frame: the weight's and bias' gradients gather in f32
    /// over a frame's rows, then into the f64 totals. `dL/d cells` sums its products in four
    /// interleaved partial sums, added pairwise at the end.
    #[inline(always)]
    fn rows(&self, cin: usize, out: &mut [f32], grads: &mut PassGrads) {
        let cols = self.cols;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        // The weight transposed, `[cols, cin]`, for `dL/d cells = g·Wᵀ` row by row.
        let mut wt = vec![0f32; cols * cin];
        for (c, w) in self.weight.chunks_exact(cols).enumerate() {
            for (j, &w) in w.iter().enumerate() {
                wt[j * cin + c] = w;
            }
        }
        let mut mu = vec![0f32; cols];
        let mut g_w = vec![0f32; cin * cols];
        let mut g_b = vec![0f32; cols];
        let mut partial = vec![0f32; 4 * cin];
        let mut xrow = vec![0f32; cols];
        let frame_rows = self.per_frame;
        for (f, nll) in grads.nll.iter_mut().enumerate() {
            g_w.fill(0.0);
            g_b.fill(0.0);
            let mut total = 0f64;
            for r in f * frame_rows..(f + 1) * frame_rows {
                let a = &self.cells[r * cin..][..cin];
                scaled(&self.target[r * cols..][..cols], &mut xrow);
                let x = &xrow;
                mu.copy_from_slice(self.bias);
                for (&ai, w) in a.iter().zip(self.weight.chunks_exact(cols)) {
                    for (m, &w) in mu.iter_mut().zip(w) {
                        *m += ai * w;
                    }
                }
                let mut lanes = [0f32; LANES];
                for (chunk, xs) in mu.chunks_mut(LANES).zip(x.chunks(LANES)) {
                    for ((m, &x), lane) in chunk.iter_mut().zip(xs).zip(lanes.iter_mut()) {
                        let diff = *m - x;
                        *lane += diff * diff;
                        *m = self.scale * diff;
                    }
                }
                total += lanes.iter().map(|&v| v as f64).sum::<f64>();
                // `mu` now holds g.
                for (gb, &g) in g_b.iter_mut().zip(mu.iter()) {
                    *gb += g;
                }
                four_partial_products(&mu, &wt, cin, &mut partial, &mut out[r * cin..][..cin]);
                for (&ai, gw) in a.iter().zip(g_w.chunks_exact_mut(cols)) {
                    for (gw, &g) in gw.iter_mut().zip(mu.iter()) {
                        *gw += ai * g;
                    }
                }
            }
            *nll = (0.5 * total + (frame_rows * cols) as f64 * half_log_2pi) as f32;
            for (t, &v) in grads.weight.iter_mut().zip(&g_w) {
                *t += v as f64;
            }
            for (t, &v) in grads.bias.iter_mut().zip(&g_b) {
                *t += v as f64;
            }
        }
    }
}

vectorised! {
    /// [`Pass::run`]'s loop.
    fn pass_rows(pass: &Pass, out: &mut [f32], grads: &mut PassGrads) {
        pass.rows_of_width(out, grads)
    }
}

/// Accumulator lanes of the pass' sums of squares and dot products (the loops then
/// vectorise with a fixed order of additions).
const LANES: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_bytes_scaled_equal_the_tiles_by_ops() {
        let obs = Tensor::randint(256, [2, 3, 16, 12, 3], (Kind::Uint8, Device::Cpu));
        let t = Tiles {
            k: 4,
            rows: 4,
            cols: 3,
        };
        let ours = tile_bytes(&obs, t);
        assert_eq!(ours.size(), [3 * 2 * 12, 48]);
        let scaled = ours.to_kind(Kind::Float) / 255.0 - 0.5;
        assert_eq!(
            (&scaled - tiles_by_ops(&obs, t))
                .abs()
                .max()
                .double_value(&[]),
            0.0
        );
        // Row 1 of frame 0 (t = 0, b = 0) is tile (0, 1): pixel (0, 4) of channel 0 first.
        let first = obs.get(0).get(0).get(0).get(4).get(0).int64_value(&[]);
        assert_eq!(ours.int64_value(&[1, 0]), first);
        // Frame 1 is t = 0, b = 1 (time-major).
        let second = obs.get(1).get(0).get(0).get(0).get(0).int64_value(&[]);
        assert_eq!(ours.int64_value(&[12, 0]), second);
    }

    /// The encoder's first layer and its weight gradients by hand against libtorch's product.
    #[test]
    fn the_encoder_tile_layer_by_hand_matches_the_product() {
        tch::manual_seed(5);
        let obs = Tensor::randint(256, [2, 3, 16, 16, 3], (Kind::Uint8, Device::Cpu));
        let t = Tiles {
            k: 8,
            rows: 2,
            cols: 2,
        };
        let weight = Tensor::randn([5, 3, 8, 8], (Kind::Float, Device::Cpu)) * 0.1;
        let bias = Tensor::randn([5], (Kind::Float, Device::Cpu));
        let tiles = tile_bytes(&obs, t);
        let pre = encode_tiles(&tiles, &weight, &bias).unwrap();
        let x = tiles_by_ops(&obs, t);
        let reference = x.matmul(&weight.reshape([5, -1]).tr()) + &bias;
        assert!((&pre - &reference).abs().max().double_value(&[]) < 1e-5);
        let g = Tensor::randn(pre.size(), (Kind::Float, Device::Cpu));
        let (gw, gb) = encoder_tile_grads(&tiles, &g, &weight).unwrap();
        let gw_ref = g.tr().matmul(&x).reshape([5, 3, 8, 8]);
        assert!((&gw - &gw_ref).abs().max().double_value(&[]) < 1e-4);
        let gb_ref = g.sum_dim_intlist(0, false, Kind::Float);
        assert!((&gb - &gb_ref).abs().max().double_value(&[]) < 1e-5);
    }
}
