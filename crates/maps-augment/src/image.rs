//! Transforms of a whole observation array that need no knowledge of the world: flips,
//! blackouts, rectangles and pixel-value changes. They work on symbolic views (`[x][y][c]`)
//! where meaningful and on any RGB or grayscale frame (`[h][w][c]`).

use maps_env::ObsKind;
use maps_replay::Rng;

/// A mirror image left to right: symbolic views reverse x (their first axis), images reverse
/// columns (their second axis).
///
/// # Shapes
/// `data`: `shape[0] × shape[1] × shape[2]`, unchanged.
pub fn hflip(kind: ObsKind, shape: [usize; 3], data: &mut [u8]) {
    let [d0, d1, c] = shape;
    match kind {
        ObsKind::Symbolic => {
            let block = d1 * c;
            for i in 0..d0 / 2 {
                let j = d0 - 1 - i;
                let (lo, hi) = data.split_at_mut(j * block);
                lo[i * block..(i + 1) * block].swap_with_slice(&mut hi[..block]);
            }
        }
        ObsKind::Rgb | ObsKind::Gray => {
            // Reversing a row's bytes reverses its pixels and, within each pixel, its channels;
            // reversing each pixel back restores the channel order.
            for row in data.chunks_exact_mut(d1 * c) {
                row.reverse();
                if c > 1 {
                    for px in row.chunks_exact_mut(c) {
                        px.reverse();
                    }
                }
            }
        }
    }
}

/// Blacks everything out: all zeros is "unseen" in MiniGrid's codes and black in images.
pub fn blackout(data: &mut [u8]) {
    data.fill(0);
}

/// A rectangle given as fractions of the first two axes: `[start, start + len)` of each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FracRect {
    pub start0: f64,
    pub len0: f64,
    pub start1: f64,
    pub len1: f64,
}

impl FracRect {
    /// A rectangle with each side drawn from `[min, max]` (fractions) and a uniform position.
    pub fn draw(rng: &mut Rng, min: f64, max: f64) -> FracRect {
        let len0 = rng.uniform(min, max);
        let len1 = rng.uniform(min, max);
        let start0 = rng.uniform(0.0, 1.0 - len0);
        let start1 = rng.uniform(0.0, 1.0 - len1);
        FracRect {
            start0,
            len0,
            start1,
            len1,
        }
    }

    /// The index range this rectangle covers on an axis of `n` cells: at least one cell when
    /// its length is positive, none when it is zero.
    fn range(start: f64, len: f64, n: usize) -> std::ops::Range<usize> {
        if len <= 0.0 || n == 0 {
            return 0..0;
        }
        let cells = ((len * n as f64).round() as usize).clamp(1, n);
        let first = ((start * n as f64).round() as usize).min(n - cells);
        first..first + cells
    }
}

/// Zeroes the rectangle `r` over the first two axes (view cells of a symbolic view, pixels of
/// an image).
pub fn occlude(shape: [usize; 3], r: FracRect, data: &mut [u8]) {
    let [d0, d1, c] = shape;
    let (r0, r1) = (
        FracRect::range(r.start0, r.len0, d0),
        FracRect::range(r.start1, r.len1, d1),
    );
    for i in r0 {
        data[(i * d1 + r1.start) * c..(i * d1 + r1.end) * c].fill(0);
    }
}

/// `255 − v` for every value.
pub fn invert(data: &mut [u8]) {
    for v in data {
        *v = 255 - *v;
    }
}

/// Output channel `k` takes input channel `perm[k]`.
pub fn channel_shuffle(perm: [usize; 3], data: &mut [u8]) {
    for px in data.chunks_exact_mut(3) {
        let p = [px[0], px[1], px[2]];
        px[0] = p[perm[0]];
        px[1] = p[perm[1]];
        px[2] = p[perm[2]];
    }
}

/// Colour-jitter factors for one sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jitter {
    pub brightness: f32,
    pub contrast: f32,
    pub saturation: f32,
    /// Hue rotation in turns.
    pub hue: f32,
}

impl Jitter {
    pub const IDENTITY: Jitter = Jitter {
        brightness: 1.0,
        contrast: 1.0,
        saturation: 1.0,
        hue: 0.0,
    };
}

/// Brightness (scale), contrast (blend with the frame's mean grey), saturation (blend with each
/// pixel's grey) and hue (a rotation about the grey axis in YIQ space), in that fixed order.
/// Each step is affine in the pixel, so the four compose into one 3×3 matrix and offset per
/// frame, applied in f32 and rounded (ties up) and clamped to u8. Grayscale frames get
/// brightness and contrast only.
pub fn color_jitter(kind: ObsKind, j: Jitter, data: &mut [u8]) {
    if j == Jitter::IDENTITY || data.is_empty() {
        return;
    }
    const W: [f32; 3] = [0.299, 0.587, 0.114];
    if kind != ObsKind::Rgb {
        let mean = data.iter().map(|&v| v as f32).sum::<f32>() / data.len() as f32;
        // (b·x − b·m)·c + b·m = (b·c)·x + b·m·(1 − c)
        let (a, off) = (
            j.brightness * j.contrast,
            j.brightness * mean * (1.0 - j.contrast),
        );
        for v in data {
            *v = to_u8(a * *v as f32 + off);
        }
        return;
    }
    let n = (data.len() / 3) as f32;
    let mean = data
        .chunks_exact(3)
        .map(|p| W[0] * p[0] as f32 + W[1] * p[1] as f32 + W[2] * p[2] as f32)
        .sum::<f32>()
        / n;
    // x2 = c·b·x + (1 − c)·b·mean·1
    let bc = j.brightness * j.contrast;
    let off2 = (1.0 - j.contrast) * j.brightness * mean;
    // Saturation: S = s·I + (1 − s)·1·wᵀ.
    let s = j.saturation;
    let sat: [[f32; 3]; 3] = std::array::from_fn(|r| {
        std::array::from_fn(|c| (1.0 - s) * W[c] + if r == c { s } else { 0.0 })
    });
    // Hue: YIQ⁻¹ · rot(θ) · YIQ.
    let yiq = [
        [0.299, 0.587, 0.114],
        [0.596, -0.274, -0.322],
        [0.211, -0.523, 0.312],
    ];
    let inv = [
        [1.0, 0.956, 0.621],
        [1.0, -0.272, -0.647],
        [1.0, -1.106, 1.703],
    ];
    let (sn, cs) = (j.hue * std::f32::consts::TAU).sin_cos();
    let rot = [[1.0, 0.0, 0.0], [0.0, cs, -sn], [0.0, sn, cs]];
    let hue = if j.hue == 0.0 {
        identity3()
    } else {
        mul3(&inv, &mul3(&rot, &yiq))
    };
    let hs = mul3(&hue, &sat);
    let a: [[f32; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| hs[r][c] * bc));
    // The offset off2·1 goes through saturation (grey stays grey) and hue: hs·1·off2.
    let b: [f32; 3] = std::array::from_fn(|r| (hs[r][0] + hs[r][1] + hs[r][2]) * off2);
    for px in data.chunks_exact_mut(3) {
        let x = [px[0] as f32, px[1] as f32, px[2] as f32];
        for r in 0..3 {
            px[r] = to_u8(a[r][0] * x[0] + a[r][1] * x[1] + a[r][2] * x[2] + b[r]);
        }
    }
}

/// Rounds half up and clamps to u8 without a libm call.
#[inline]
fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

fn identity3() -> [[f32; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
}

fn mul3(a: &[[f32; 3]; 3], b: &[[f32; 3]; 3]) -> [[f32; 3]; 3] {
    std::array::from_fn(|r| {
        std::array::from_fn(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c])
    })
}

/// A table of 65,536 rounded normal deviates of standard deviation `sigma`: entry `u` is
/// the inverse normal CDF at `(u + 0.5) / 65536`, so a 16-bit uniform indexes an exact
/// Gaussian quantile (tails cut at ±4.3σ). Build once per `sigma` and reuse.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseTable {
    pub sigma: f64,
    table: Vec<i16>,
}

impl NoiseTable {
    pub fn new(sigma: f64) -> Self {
        let table = (0..65_536u32)
            .map(|u| {
                (sigma * inverse_normal_cdf((u as f64 + 0.5) / 65_536.0))
                    .round()
                    .clamp(-255.0, 255.0) as i16
            })
            .collect();
        NoiseTable { sigma, table }
    }
}

/// Adds zero-mean Gaussian noise from `table` to every value (rounded, as the table is, and
/// clamped); one 64-bit draw serves four values.
pub fn gaussian_noise(table: &NoiseTable, rng: &mut Rng, data: &mut [u8]) {
    if table.sigma <= 0.0 {
        return;
    }
    for chunk in data.chunks_mut(4) {
        let mut r = rng.next_u64();
        for v in chunk {
            let n = table.table[(r & 0xFFFF) as usize];
            *v = (*v as i16 + n).clamp(0, 255) as u8;
            r >>= 16;
        }
    }
}

/// Acklam's rational approximation of the standard normal quantile (relative error < 1.2e-9).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hflip_mirrors_images_and_symbolic_views() {
        // A 1×3 RGB image: pixels a, b, c → c, b, a.
        let mut img = vec![1, 1, 1, 2, 2, 2, 3, 3, 3];
        hflip(ObsKind::Rgb, [1, 3, 3], &mut img);
        assert_eq!(img, vec![3, 3, 3, 2, 2, 2, 1, 1, 1]);
        // A 3×1 symbolic view ([x][y][c]): x is reversed.
        let mut sym = vec![1, 0, 0, 2, 0, 0, 8, 1, 0];
        hflip(ObsKind::Symbolic, [3, 1, 3], &mut sym);
        assert_eq!(sym, vec![8, 1, 0, 2, 0, 0, 1, 0, 0]);
        hflip(ObsKind::Symbolic, [3, 1, 3], &mut sym);
        assert_eq!(sym, vec![1, 0, 0, 2, 0, 0, 8, 1, 0]);
    }

    #[test]
    fn occlusion_covers_the_drawn_fraction() {
        let mut d = vec![9u8; 10 * 10];
        occlude(
            [10, 10, 1],
            FracRect {
                start0: 0.2,
                len0: 0.3,
                start1: 0.5,
                len1: 0.5,
            },
            &mut d,
        );
        assert_eq!(d.iter().filter(|&&v| v == 0).count(), 3 * 5);
        assert_eq!(d[2 * 10 + 5], 0);
        assert_eq!(d[2 * 10 + 4], 9);
        let mut e = vec![9u8; 100];
        occlude(
            [10, 10, 1],
            FracRect {
                start0: 0.2,
                len0: 0.0,
                start1: 0.5,
                len1: 0.5,
            },
            &mut e,
        );
        assert!(e.iter().all(|&v| v == 9));
    }

    #[test]
    fn invert_and_shuffle() {
        let mut d = vec![0, 100, 255];
        invert(&mut d);
        assert_eq!(d, vec![255, 155, 0]);
        channel_shuffle([2, 0, 1], &mut d);
        assert_eq!(d, vec![0, 255, 155]);
    }

    #[test]
    fn jitter_identity_and_brightness() {
        let mut d: Vec<u8> = (0..30).map(|i| (i * 8) as u8).collect();
        let orig = d.clone();
        color_jitter(ObsKind::Rgb, Jitter::IDENTITY, &mut d);
        assert_eq!(d, orig);
        // Hue-only rotation keeps greys grey.
        let mut grey = vec![100u8; 12];
        color_jitter(
            ObsKind::Rgb,
            Jitter {
                hue: 0.25,
                ..Jitter::IDENTITY
            },
            &mut grey,
        );
        assert!(grey.iter().all(|&v| v.abs_diff(100) <= 1), "{grey:?}");
        let mut dark = vec![100u8; 12];
        color_jitter(
            ObsKind::Rgb,
            Jitter {
                brightness: 0.5,
                ..Jitter::IDENTITY
            },
            &mut dark,
        );
        assert!(dark.iter().all(|&v| v == 50));
    }

    #[test]
    fn noise_has_the_requested_spread() {
        let mut d = vec![128u8; 100_000];
        gaussian_noise(&NoiseTable::new(10.0), &mut Rng::new(1), &mut d);
        let mean = d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64;
        let var = d.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / d.len() as f64;
        assert!((mean - 128.0).abs() < 0.2, "{mean}");
        assert!((var.sqrt() - 10.0).abs() < 0.15, "{}", var.sqrt());
        assert!((inverse_normal_cdf(0.975) - 1.959964).abs() < 1e-6);
    }
}
