//! The recurrence's small products with a weight packed once per pass.
//!
//! At `microgrid-cpu`'s sizes a step of the fused loop ([`crate::rssm`]) multiplies 32 rows by
//! a weight of 64 × 64 or 128 × 192, eight times per step, forward and backward: a few
//! microseconds each. A general GEMM (matrixmultiply's) packs both operands on every call,
//! and at these sizes the weight's packing costs a third of its kernel's time. The weight does
//! not change during a pass, so [`Packed`] lays it out once as panels of 16 columns, and each
//! product then reads the rows of `a` in place: a tile of 4 rows × 16 columns keeps its eight
//! accumulators in AVX registers over the whole inner dimension. A linear layer's weight is
//! handed to the products in place as a [`Weight`], which packs it for the layer's forward or
//! for the gradient at its input.
//!
//! Each output element is one sequential sum over the inner dimension in fused multiply-adds,
//! then `β·c` added once: the order of matrixmultiply's FMA kernel for an inner dimension of
//! at most its block (256), so where the CPU has AVX2 and FMA the two agree bit for bit (a test
//! checks it). Without AVX2 and FMA [`Packed::mul`] is matrixmultiply's product on the
//! unpacked weight.

use super::cpu::gemm;

/// Columns per panel: two AVX registers.
const NR: usize = 16;
/// Rows per tile: 4 × 2 accumulators, the FMA units' latency × throughput.
const MR: usize = 4;

/// The right operand `b` `[k, n]` of `c = β·c + a · b`, and its panels when the CPU runs the
/// AVX2 kernel.
pub(crate) struct Packed<'a> {
    k: usize,
    n: usize,
    b: &'a [f32],
    strides: (usize, usize),
    /// `⌈n / 16⌉` panels, each `k × 16`: `panels[p·k·16 + i·16 + j] = b[i, 16p + j]`, zero past
    /// `n`; empty where the CPU lacks AVX2 or FMA.
    panels: Vec<f32>,
}

impl<'a> Packed<'a> {
    /// `b` `[k, n]` given by its element strides `(rsb, csb)`, as [`gemm`] takes it.
    pub(crate) fn new(k: usize, n: usize, b: &'a [f32], (rsb, csb): (usize, usize)) -> Self {
        assert!(
            k == 0 || n == 0 || b.len() > (k - 1) * rsb + (n - 1) * csb,
            "packed: b is too short"
        );
        let mut panels = Vec::new();
        if avx2_fma() {
            panels = vec![0f32; n.div_ceil(NR) * k * NR];
            for (p, panel) in panels.chunks_exact_mut(k * NR).enumerate() {
                for (i, row) in panel.chunks_exact_mut(NR).enumerate() {
                    for (j, v) in row.iter_mut().enumerate().take(n - p * NR) {
                        *v = b[i * rsb + (p * NR + j) * csb];
                    }
                }
            }
        }
        Packed {
            k,
            n,
            b,
            strides: (rsb, csb),
            panels,
        }
    }

    /// `c = β·c + a · b` for `m` rows of `a` (`k` wide, row stride `lda`) into `c` (`n` wide,
    /// row stride `ldc`); `β = 0` overwrites `c` without reading it.
    pub(crate) fn mul(
        &self,
        m: usize,
        a: &[f32],
        lda: usize,
        beta: f32,
        c: &mut [f32],
        ldc: usize,
    ) {
        let (k, n) = (self.k, self.n);
        if self.panels.is_empty() || m == 0 || n == 0 || k == 0 {
            gemm((m, k, n), a, lda, self.b, self.strides, beta, c, ldc);
            return;
        }
        assert!(a.len() >= (m - 1) * lda + k, "packed: a is too short");
        assert!(c.len() >= (m - 1) * ldc + n, "packed: c is too short");
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `panels` is non-empty only where `avx2_fma()` found both features; the
        // asserts keep every row of `a` and `c` that the kernel reads or writes inside its
        // slice, and `c` is a unique borrow.
        unsafe {
            avx2::mul(
                &self.panels,
                (m, k, n),
                a.as_ptr(),
                lda,
                beta,
                c.as_mut_ptr(),
                ldc,
            );
        }
    }
}

/// A linear layer's weight `[out, ld]`, or its first `inputs` columns, read in place as the
/// right operand of the recurrence's products.
#[derive(Clone, Copy)]
pub(crate) struct Weight<'a> {
    pub data: &'a [f32],
    pub out: usize,
    pub inputs: usize,
    /// The weight's row stride: its full number of inputs.
    pub ld: usize,
}

impl<'a> Weight<'a> {
    /// `Wᵀ` packed for `y = β·y + x · Wᵀ` ([`Packed::mul`] with `x` `inputs` wide into `y`
    /// `out` wide): the layer's forward.
    pub(crate) fn forward(&self) -> Packed<'a> {
        Packed::new(self.inputs, self.out, self.data, (1, self.ld))
    }

    /// `W` packed for `gx = β·gx + g · W` (`g` `out` wide into `gx` `inputs` wide): the
    /// gradient at the layer's input.
    pub(crate) fn backward(&self) -> Packed<'a> {
        Packed::new(self.out, self.inputs, self.data, (self.ld, 1))
    }
}

/// Whether this CPU has AVX2 and FMA (the standard library caches the answer).
pub(crate) fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{MR, NR};

    /// Every tile of `c = β·c + a · b` from `b`'s panels.
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA; `a` holds `m` rows of `k` at stride `lda`, `c` `m` rows of `n`
    /// at stride `ldc`, and `panels` `⌈n / 16⌉ · k · 16` values.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn mul(
        panels: &[f32],
        (m, k, n): (usize, usize, usize),
        a: *const f32,
        lda: usize,
        beta: f32,
        c: *mut f32,
        ldc: usize,
    ) {
        let mut i = 0;
        while i < m {
            let rows = (m - i).min(MR);
            for (p, panel) in panels.chunks_exact(k * NR).enumerate() {
                let cols = (n - p * NR).min(NR);
                let panel = panel.as_ptr();
                // SAFETY: as the caller promised, for `rows` rows from row `i`.
                unsafe {
                    let (a, c) = (a.add(i * lda), c.add(i * ldc + p * NR));
                    match rows {
                        4 => tile::<4>(k, panel, a, lda, beta, c, ldc, cols),
                        3 => tile::<3>(k, panel, a, lda, beta, c, ldc, cols),
                        2 => tile::<2>(k, panel, a, lda, beta, c, ldc, cols),
                        _ => tile::<1>(k, panel, a, lda, beta, c, ldc, cols),
                    }
                }
            }
            i += rows;
        }
    }

    /// `R` rows × up to 16 columns: the inner dimension in FMAs, then `β·c` added and stored.
    ///
    /// # Safety
    /// As for [`mul`], for `R` rows of `a` and `c` and the first `cols` columns of `c`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const R: usize>(
        k: usize,
        panel: *const f32,
        a: *const f32,
        lda: usize,
        beta: f32,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    ) {
        // SAFETY (the whole body): the caller's bounds.
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); 2]; R];
            for i in 0..k {
                let b0 = _mm256_loadu_ps(panel.add(i * NR));
                let b1 = _mm256_loadu_ps(panel.add(i * NR + 8));
                for (r, acc) in acc.iter_mut().enumerate() {
                    let x = _mm256_broadcast_ss(&*a.add(r * lda + i));
                    acc[0] = _mm256_fmadd_ps(x, b0, acc[0]);
                    acc[1] = _mm256_fmadd_ps(x, b1, acc[1]);
                }
            }
            let beta_v = _mm256_set1_ps(beta);
            for (r, acc) in acc.iter().enumerate() {
                let row = c.add(r * ldc);
                if cols == NR {
                    let mut lo = acc[0];
                    let mut hi = acc[1];
                    if beta != 0.0 {
                        lo = _mm256_add_ps(_mm256_mul_ps(beta_v, _mm256_loadu_ps(row)), lo);
                        hi = _mm256_add_ps(_mm256_mul_ps(beta_v, _mm256_loadu_ps(row.add(8))), hi);
                    }
                    _mm256_storeu_ps(row, lo);
                    _mm256_storeu_ps(row.add(8), hi);
                } else {
                    let mut sums = [0f32; NR];
                    _mm256_storeu_ps(sums.as_mut_ptr(), acc[0]);
                    _mm256_storeu_ps(sums.as_mut_ptr().add(8), acc[1]);
                    for (j, &s) in sums.iter().enumerate().take(cols) {
                        let out = row.add(j);
                        *out = if beta != 0.0 { beta * *out + s } else { s };
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use tch::{Device, Kind, Tensor};

    use super::*;
    use crate::nets::cpu::{assert_close, floats, floats_mut};

    fn randn(shape: &[i64]) -> Tensor {
        Tensor::randn(shape, (Kind::Float, Device::Cpu))
    }

    /// Values with many significant bits, so that a different order of sums shows.
    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut x = seed.wrapping_mul(2_654_435_761).max(1);
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// The packed product against matrixmultiply's on the same operands: every shape of the
    /// fused loop, ragged edges of rows and columns, both orientations of a weight, `β` 0 and 1.
    #[test]
    fn the_packed_product_is_matrixmultiply_s_bit_for_bit() {
        for &(m, k, n) in &[
            (32, 64, 64),
            (32, 128, 192),
            (32, 192, 128),
            (7, 5, 3),
            (5, 33, 21),
            (1, 1, 1),
            (32, 40, 64),
        ] {
            for transposed in [false, true] {
                // A weight [n, k] read transposed, or a [k, n] one read as it is; a row
                // stride wider than the operand, as the fused loop's weights have.
                let ld = if transposed { k + 3 } else { n + 2 };
                let rows = if transposed { n } else { k };
                let b = values(rows * ld, (m * 31 + k * 7 + n) as u32);
                let strides = if transposed { (1, ld) } else { (ld, 1) };
                let (lda, ldc) = (k + 1, n + 5);
                let a = values((m - 1) * lda + k, 3);
                for beta in [0.0, 1.0] {
                    let start = values((m - 1) * ldc + n, 9);
                    let mut want = start.clone();
                    gemm((m, k, n), &a, lda, &b, strides, beta, &mut want, ldc);
                    let mut got = start.clone();
                    Packed::new(k, n, &b, strides).mul(m, &a, lda, beta, &mut got, ldc);
                    for i in 0..m {
                        for j in 0..n {
                            let (w, g) = (want[i * ldc + j], got[i * ldc + j]);
                            assert_eq!(
                                w.to_bits(),
                                g.to_bits(),
                                "({m}, {k}, {n}) transposed {transposed} β {beta} at ({i}, {j}): \
                                 {w} against {g}"
                            );
                        }
                    }
                    // Past each row's n columns, c is not touched.
                    for i in 0..m - 1 {
                        assert_eq!(
                            &got[i * ldc + n..(i + 1) * ldc],
                            &start[i * ldc + n..(i + 1) * ldc]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_weight_s_products_match_libtorch() {
        tch::manual_seed(6);
        let (m, k, n) = (5, 7, 3);
        let (a, w) = (randn(&[m, k]), randn(&[n, k + 2]));
        let cols = w.narrow(1, 0, k);
        let weight = Weight {
            data: floats(&w).unwrap(),
            out: 3,
            inputs: 7,
            ld: 9,
        };
        // a · Wᵀ over the first 7 of 9 columns, onto an accumulator (β = 1).
        let acc = randn(&[m, n]);
        let mut y = acc.copy();
        weight
            .forward()
            .mul(5, floats(&a).unwrap(), 7, 1.0, floats_mut(&mut y), 3);
        assert_close("a · Wᵀ + acc", &y, &(acc + a.mm(&cols.tr())));
        // g · W (β = 0 overwrites, even NaN).
        let g = randn(&[m, n]);
        let mut gx = Tensor::full([m, k], f64::NAN, (Kind::Float, Device::Cpu));
        weight
            .backward()
            .mul(5, floats(&g).unwrap(), 3, 0.0, floats_mut(&mut gx), 7);
        assert_close("g · W", &gx, &g.mm(&cols));
    }

    #[test]
    fn beta_zero_does_not_read_c() {
        let (m, k, n) = (5, 4, 18);
        let a = values(m * k, 1);
        let b = values(k * n, 2);
        let mut c = vec![f32::NAN; m * n];
        Packed::new(k, n, &b, (n, 1)).mul(m, &a, k, 0.0, &mut c, n);
        assert!(c.iter().all(|v| v.is_finite()));
    }
}
