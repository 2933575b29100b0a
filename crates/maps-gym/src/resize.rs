//! Exact area resizing of u8 frames, and RGB to gray for non-ALE frames.

/// Resizes `[height, width, channels]` u8 frames by area averaging: every output pixel is the
/// mean of the source area it covers, fractional source pixels weighted by their overlap.
///
/// This is what OpenCV's `INTER_AREA` computes when shrinking, done in exact integer
/// arithmetic: with the source cut into `1/out` pixel slices, all overlaps are whole numbers,
/// so the result is `round(Σ w_y·w_x·p / (H·W))` with halves rounded up. OpenCV sums in floats
/// and may round a pixel whose exact mean ends in .5 the other way (docs/atari.md).
#[derive(Clone, Debug)]
pub struct AreaResize {
    src: [usize; 2],
    dst: [usize; 2],
    channels: usize,
    rows: Taps,
    cols: Taps,
    round: RoundDiv,
    /// Row sums fit u16 (source height ≤ 257).
    narrow: bool,
    /// Row pass results, `[dst height, src width, channels]`, reused between calls; the
    /// one of the two that `narrow` picks is used.
    scratch16: Vec<u16>,
    scratch32: Vec<u32>,
}

/// For each output index, the window of source indices it covers and their overlaps: output
/// `i` reads sources `first[i] .. first[i] + width` with `weight[i·width ..][..width]`, zero
/// weights padding the windows to one width so that the inner loops have no branches.
#[derive(Clone, Debug)]
struct Taps {
    width: usize,
    first: Vec<usize>,
    weight: Vec<u32>,
}

impl Taps {
    /// Output `i` of `n_out` covers `[i·n_in, (i+1)·n_in)` in units of `1/n_out` source pixel;
    /// source pixel `j` covers `[j·n_out, (j+1)·n_out)`. Weights sum to `n_in` per output.
    fn new(n_in: usize, n_out: usize) -> Taps {
        let overlaps: Vec<Vec<(usize, u32)>> = (0..n_out)
            .map(|i| {
                let (lo, hi) = (i * n_in, (i + 1) * n_in);
                (lo / n_out..hi.div_ceil(n_out).min(n_in))
                    .map(|j| {
                        (
                            j,
                            hi.min((j + 1) * n_out).saturating_sub(lo.max(j * n_out)) as u32,
                        )
                    })
                    .filter(|&(_, w)| w > 0)
                    .collect()
            })
            .collect();
        let width = overlaps.iter().map(Vec::len).max().unwrap_or(1).min(n_in);
        let mut taps = Taps {
            width,
            first: Vec::with_capacity(n_out),
            weight: vec![0; n_out * width],
        };
        for (i, list) in overlaps.iter().enumerate() {
            // Near the end the window is moved left so that it stays inside the source.
            let first = list[0].0.min(n_in - width);
            taps.first.push(first);
            for &(j, w) in list {
                taps.weight[i * width + j - first] = w;
            }
        }
        taps
    }

    /// The window of output `i`: first source index and weights.
    #[inline]
    fn of(&self, i: usize) -> (usize, &[u32]) {
        (
            self.first[i],
            &self.weight[i * self.width..(i + 1) * self.width],
        )
    }
}

impl AreaResize {
    /// A resizer from `src = [height, width]` to `dst = [height, width]` frames with
    /// `channels` interleaved channels.
    ///
    /// # Panics
    /// If a size is zero, or the source is so large (over 7 M pixels) that the exact sums
    /// could overflow.
    pub fn new(src: [usize; 2], dst: [usize; 2], channels: usize) -> AreaResize {
        assert!(
            src.iter().chain(&dst).all(|&n| n > 0) && channels > 0,
            "empty frame size"
        );
        assert!(
            src[0] * src[1] <= (u32::MAX / 600) as usize,
            "source frame {src:?} too large"
        );
        AreaResize {
            src,
            dst,
            channels,
            rows: Taps::new(src[0], dst[0]),
            cols: Taps::new(src[1], dst[1]),
            round: RoundDiv::new((src[0] * src[1]) as u64),
            narrow: 255 * src[0] <= u16::MAX as usize,
            scratch16: vec![0; dst[0] * src[1] * channels],
            scratch32: vec![0; dst[0] * src[1] * channels],
        }
    }

    /// Bytes of one input frame.
    pub fn src_len(&self) -> usize {
        self.src[0] * self.src[1] * self.channels
    }

    /// Bytes of one output frame.
    pub fn dst_len(&self) -> usize {
        self.dst[0] * self.dst[1] * self.channels
    }

    /// Resizes one frame.
    ///
    /// # Shapes
    /// `frame`: `[src h, src w, channels]` row-major → `[dst h, dst w, channels]`.
    pub fn apply(&mut self, frame: &[u8]) -> Vec<u8> {
        assert_eq!(
            frame.len(),
            self.src_len(),
            "frame does not have the source size"
        );
        if self.src == self.dst {
            return frame.to_vec();
        }
        let mut result = vec![0u8; self.dst_len()];
        // Row sums are at most 255 · source height: u16 lanes (twice as many per SIMD
        // register, and a native multiply) hold them for every Atari screen.
        if self.narrow {
            let mut scratch = std::mem::take(&mut self.scratch16);
            self.row_pass(frame, &mut scratch);
            self.column_pass(&scratch, &mut result);
            self.scratch16 = scratch;
        } else {
            let mut scratch = std::mem::take(&mut self.scratch32);
            self.row_pass(frame, &mut scratch);
            self.column_pass(&scratch, &mut result);
            self.scratch32 = scratch;
        }
        result
    }

    /// Rows first: whole source rows scaled by one weight each, which vectorises.
    fn row_pass<T: Lane>(&self, frame: &[u8], scratch: &mut [T]) {
        let row = self.src[1] * self.channels;
        for (i, acc) in scratch.chunks_exact_mut(row).enumerate() {
            acc.fill(T::default());
            let (first, weights) = self.rows.of(i);
            for (t, &w) in weights.iter().enumerate() {
                let w = T::weight(w);
                let src = &frame[(first + t) * row..(first + t + 1) * row];
                for (a, &p) in acc.iter_mut().zip(src) {
                    *a = a.mul_add(w, p);
                }
            }
        }
    }

    fn column_pass<T: Lane>(&self, scratch: &[T], result: &mut [u8]) {
        // Channel count and window width known at compile time unroll the inner loops; these
        // cover shrinking to 64 or 84 pixels from any Atari screen, gray or RGB.
        match (self.channels, self.cols.width) {
            (1, 2) => self.columns::<T, 1, 2>(scratch, result),
            (1, 3) => self.columns::<T, 1, 3>(scratch, result),
            (1, 4) => self.columns::<T, 1, 4>(scratch, result),
            (3, 2) => self.columns::<T, 3, 2>(scratch, result),
            (3, 3) => self.columns::<T, 3, 3>(scratch, result),
            (3, 4) => self.columns::<T, 3, 4>(scratch, result),
            _ => self.columns_any(scratch, result),
        }
    }

    /// The column pass for `C` channels and windows of `W` source pixels.
    fn columns<T: Lane, const C: usize, const W: usize>(&self, scratch: &[T], result: &mut [u8]) {
        let row = self.src[1] * C;
        let dw = self.dst[1];
        for (out, sums) in result
            .chunks_exact_mut(dw * C)
            .zip(scratch.chunks_exact(row))
        {
            for (j, pixel) in out.chunks_exact_mut(C).enumerate() {
                let (first, weights) = self.cols.of(j);
                let weights: &[u32; W] = weights.try_into().expect("window width");
                let window: &[T] = &sums[first * C..(first + W) * C];
                let mut acc = [0u32; C];
                for t in 0..W {
                    for ch in 0..C {
                        acc[ch] += weights[t] * window[t * C + ch].widen();
                    }
                }
                for ch in 0..C {
                    pixel[ch] = self.round.apply(acc[ch]);
                }
            }
        }
    }

    fn columns_any<T: Lane>(&self, scratch: &[T], result: &mut [u8]) {
        let c = self.channels;
        let row = self.src[1] * c;
        let dw = self.dst[1];
        let width = self.cols.width;
        for (out, sums) in result
            .chunks_exact_mut(dw * c)
            .zip(scratch.chunks_exact(row))
        {
            for (j, pixel) in out.chunks_exact_mut(c).enumerate() {
                let (first, weights) = self.cols.of(j);
                let window = &sums[first * c..(first + width) * c];
                for (ch, o) in pixel.iter_mut().enumerate() {
                    let s: u32 = (0..width)
                        .map(|t| weights[t] * window[t * c + ch].widen())
                        .sum();
                    *o = self.round.apply(s);
                }
            }
        }
    }
}

/// An unsigned accumulator lane of the row pass.
trait Lane: Copy + Default {
    fn weight(w: u32) -> Self;
    fn mul_add(self, w: Self, p: u8) -> Self;
    fn widen(self) -> u32;
}

impl Lane for u16 {
    #[inline]
    fn weight(w: u32) -> u16 {
        w as u16
    }
    #[inline]
    fn mul_add(self, w: u16, p: u8) -> u16 {
        self + w * p as u16
    }
    #[inline]
    fn widen(self) -> u32 {
        self as u32
    }
}

impl Lane for u32 {
    #[inline]
    fn weight(w: u32) -> u32 {
        w
    }
    #[inline]
    fn mul_add(self, w: u32, p: u8) -> u32 {
        self + w * p as u32
    }
    #[inline]
    fn widen(self) -> u32 {
        self
    }
}

/// `round(s / d)` with halves up, as `floor((2s + d) / 2d)` by one multiplication: for a
/// 32-bit numerator and divisor, `n / q == (n · (2^64 / q + 1)) >> 64` exactly (Lemire et al.,
/// "Faster remainder by direct computation", 2019).
#[derive(Clone, Copy, Debug)]
struct RoundDiv {
    d: u64,
    magic: u64,
}

impl RoundDiv {
    fn new(d: u64) -> RoundDiv {
        assert!(2 * d < u32::MAX as u64);
        RoundDiv {
            d,
            magic: u64::MAX / (2 * d) + 1,
        }
    }

    #[inline]
    fn apply(self, s: u32) -> u8 {
        let n = 2 * s as u64 + self.d;
        debug_assert!(n <= u32::MAX as u64);
        ((n as u128 * self.magic as u128) >> 64) as u8
    }
}

/// ITU-R BT.601 luma of an RGB frame, rounded: `[h, w, 3]` → `[h, w, 1]`. Used for non-ALE
/// environments only; ALE frames come gray from ALE's own palette.
pub fn rgb_to_gray(frame: &[u8]) -> Vec<u8> {
    frame
        .chunks_exact(3)
        .map(|p| ((299 * p[0] as u32 + 587 * p[1] as u32 + 114 * p[2] as u32 + 500) / 1000) as u8)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taps_split_each_output_into_source_overlaps() {
        // 5 → 2: output 0 covers source [0, 2.5), output 1 covers [2.5, 5).
        let t = Taps::new(5, 2);
        assert_eq!(t.of(0), (0, &[2, 2, 1][..]));
        assert_eq!(t.of(1), (2, &[1, 2, 2][..]));
        // Atari rows: windows of 5 (some padded with a zero), every output summing to 210,
        // the last window moved left to stay inside the frame.
        let t = Taps::new(210, 64);
        assert_eq!(t.width, 5);
        for i in 0..64 {
            assert_eq!(t.of(i).1.iter().sum::<u32>(), 210);
            assert!(t.of(i).0 + t.width <= 210);
        }
        assert_eq!(t.of(63), (205, &[0, 18, 64, 64, 64][..]));
    }

    #[test]
    fn integer_factors_average_blocks() {
        let frame: Vec<u8> = (0..16).collect(); // 4×4, one channel
        let mut r = AreaResize::new([4, 4], [2, 2], 1);
        // Block means 2.5, 4.5, 10.5, 12.5 round up.
        assert_eq!(r.apply(&frame), vec![3, 5, 11, 13]);
    }

    #[test]
    fn fractional_factors_weigh_by_overlap() {
        // A 1×5 row of [0, 0, 100, 200, 200] to 1×2: (0·2 + 0·2 + 100)/5 = 20 and
        // (100 + 200·2 + 200·2)/5 = 180.
        let mut r = AreaResize::new([1, 5], [1, 2], 1);
        assert_eq!(r.apply(&[0, 0, 100, 200, 200]), vec![20, 180]);
    }

    #[test]
    fn channels_stay_apart_and_constants_stay_constant() {
        let mut frame = Vec::new();
        for _ in 0..210 * 160 {
            frame.extend_from_slice(&[7, 128, 255]);
        }
        let mut r = AreaResize::new([210, 160], [64, 64], 3);
        let out = r.apply(&frame);
        assert_eq!(out.len(), 64 * 64 * 3);
        assert!(out.chunks_exact(3).all(|p| p == [7, 128, 255]));
    }

    #[test]
    fn tall_frames_take_the_wide_path_with_the_same_result() {
        // 300 rows exceed u16 row sums; a constant stays constant and a gradient averages.
        let frame: Vec<u8> = (0..300 * 2)
            .map(|i| if i < 300 { 255 } else { 0 })
            .collect();
        let mut r = AreaResize::new([300, 2], [3, 1], 1);
        assert!(!r.narrow);
        assert_eq!(r.apply(&frame), vec![255, 128, 0]);
        let mut n = AreaResize::new([3, 2], [3, 1], 1);
        assert!(n.narrow);
        assert_eq!(n.apply(&[10, 20, 30, 31, 255, 255]), vec![15, 31, 255]);
    }

    #[test]
    fn same_size_is_a_copy() {
        let frame: Vec<u8> = (0..30).collect();
        let mut r = AreaResize::new([2, 5], [2, 5], 3);
        assert_eq!(r.apply(&frame), frame);
    }

    #[test]
    fn rounding_division_is_exact() {
        for d in [1u64, 2, 5, 33_600, 7_000_000] {
            let r = RoundDiv::new(d);
            let top = (255 * d) as u32;
            let probes = (0..2000u32)
                .chain((0..2000).map(|k| top.saturating_sub(k)))
                .chain((1..255).flat_map(|k| {
                    let edge = (k as u64 * d) as u32;
                    [edge.saturating_sub(1), edge, edge + 1]
                }));
            for s in probes.filter(|&s| s <= top) {
                let want = ((2 * s as u64 + d) / (2 * d)) as u8;
                assert_eq!(r.apply(s), want, "s = {s}, d = {d}");
            }
        }
    }

    #[test]
    fn luma_weights() {
        assert_eq!(
            rgb_to_gray(&[255, 255, 255, 255, 0, 0, 0, 0, 255]),
            vec![255, 76, 29]
        );
    }
}
