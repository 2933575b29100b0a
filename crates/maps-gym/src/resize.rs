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
    /// Horizontal pass results, `[src height, dst width, channels]`, reused between calls.
    scratch: Vec<u32>,
}

/// For each output index, the source indices it covers and their overlaps.
#[derive(Clone, Debug)]
struct Taps {
    /// `start[i]..start[i + 1]` indexes `index` and `weight` for output `i`.
    start: Vec<usize>,
    index: Vec<usize>,
    weight: Vec<u32>,
}

impl Taps {
    /// Output `i` of `n_out` covers `[i·n_in, (i+1)·n_in)` in units of `1/n_out` source pixel;
    /// source pixel `j` covers `[j·n_out, (j+1)·n_out)`. Weights sum to `n_in` per output.
    fn new(n_in: usize, n_out: usize) -> Taps {
        let mut taps = Taps {
            start: vec![0],
            index: Vec::new(),
            weight: Vec::new(),
        };
        for i in 0..n_out {
            let (lo, hi) = (i * n_in, (i + 1) * n_in);
            for j in lo / n_out..hi.div_ceil(n_out).min(n_in) {
                let overlap = hi.min((j + 1) * n_out).saturating_sub(lo.max(j * n_out));
                if overlap > 0 {
                    taps.index.push(j);
                    taps.weight.push(overlap as u32);
                }
            }
            taps.start.push(taps.index.len());
        }
        taps
    }

    fn of(&self, i: usize) -> impl Iterator<Item = (usize, u32)> + '_ {
        let range = self.start[i]..self.start[i + 1];
        self.index[range.clone()]
            .iter()
            .copied()
            .zip(self.weight[range].iter().copied())
    }
}

impl AreaResize {
    /// A resizer from `src = [height, width]` to `dst = [height, width]` frames with
    /// `channels` interleaved channels.
    ///
    /// # Panics
    /// If a size is zero, or the source is so large (over 16 M pixels) that the exact sums
    /// could overflow.
    pub fn new(src: [usize; 2], dst: [usize; 2], channels: usize) -> AreaResize {
        assert!(
            src.iter().chain(&dst).all(|&n| n > 0) && channels > 0,
            "empty frame size"
        );
        assert!(
            src[0] * src[1] <= (u32::MAX / 255) as usize,
            "source frame {src:?} too large"
        );
        AreaResize {
            src,
            dst,
            channels,
            rows: Taps::new(src[0], dst[0]),
            cols: Taps::new(src[1], dst[1]),
            scratch: vec![0; src[0] * dst[1] * channels],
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
        let c = self.channels;
        let (sw, dh, dw) = (self.src[1], self.dst[0], self.dst[1]);
        for r in 0..self.src[0] {
            let row = &frame[r * sw * c..(r + 1) * sw * c];
            let out = &mut self.scratch[r * dw * c..(r + 1) * dw * c];
            for j in 0..dw {
                let acc = &mut out[j * c..(j + 1) * c];
                acc.fill(0);
                for (k, w) in self.cols.of(j) {
                    for (a, &p) in acc.iter_mut().zip(&row[k * c..(k + 1) * c]) {
                        *a += w * p as u32;
                    }
                }
            }
        }
        let denominator = (self.src[0] * self.src[1]) as u64;
        let mut result = vec![0u8; self.dst_len()];
        let mut acc = vec![0u32; dw * c];
        for i in 0..dh {
            acc.fill(0);
            for (r, w) in self.rows.of(i) {
                let tmp = &self.scratch[r * dw * c..(r + 1) * dw * c];
                for (a, &t) in acc.iter_mut().zip(tmp) {
                    *a += w * t;
                }
            }
            for (o, &s) in result[i * dw * c..(i + 1) * dw * c].iter_mut().zip(&acc) {
                // round(s / d) with halves up, in integers.
                *o = ((2 * s as u64 + denominator) / (2 * denominator)) as u8;
            }
        }
        result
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
        assert_eq!(t.of(0).collect::<Vec<_>>(), vec![(0, 2), (1, 2), (2, 1)]);
        assert_eq!(t.of(1).collect::<Vec<_>>(), vec![(2, 1), (3, 2), (4, 2)]);
        // Atari rows: every output sums to the source height.
        let t = Taps::new(210, 64);
        for i in 0..64 {
            assert_eq!(t.of(i).map(|(_, w)| w).sum::<u32>(), 210);
        }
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
    fn same_size_is_a_copy() {
        let frame: Vec<u8> = (0..30).collect();
        let mut r = AreaResize::new([2, 5], [2, 5], 3);
        assert_eq!(r.apply(&frame), frame);
    }

    #[test]
    fn luma_weights() {
        assert_eq!(
            rgb_to_gray(&[255, 255, 255, 255, 0, 0, 0, 0, 255]),
            vec![255, 76, 29]
        );
    }
}
