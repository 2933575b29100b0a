//! One tile, drawn the way MiniGrid's `Grid.render_tile` draws it: supersampled, highlighted,
//! then averaged down, with numpy's exact roundings.

use super::shapes::Canvas;
use super::sprites;
use crate::grid::Object;

/// MiniGrid draws each tile at `SUBDIVS`× resolution and averages it down (anti-aliasing).
pub const SUBDIVS: usize = 3;

/// Draws one `tile_size × tile_size` RGB tile (row-major HWC) into `out`.
///
/// `out` must hold `tile_size * tile_size * 3` bytes.
pub fn draw_tile(
    obj: Option<Object>,
    agent_dir: Option<u8>,
    highlight: bool,
    tile_size: usize,
    out: &mut [u8],
) {
    let mut img = Canvas::new(tile_size * SUBDIVS);
    sprites::grid_lines(&mut img);
    if let Some(obj) = obj {
        sprites::draw_object(&mut img, obj);
    }
    if let Some(dir) = agent_dir {
        sprites::draw_agent(&mut img, dir);
    }
    finish_tile(&mut img, highlight, tile_size, out);
}

/// Turns a supersampled tile canvas (`tile_size * SUBDIVS` on a side) into the final
/// `tile_size × tile_size` RGB tile in `out`: MiniGrid's highlight (when asked) and its
/// downsampling, with numpy's roundings. Painters of other sprites use it to stay identical.
pub fn finish_tile(img: &mut Canvas, highlight: bool, tile_size: usize, out: &mut [u8]) {
    assert_eq!(
        img.side(),
        tile_size * SUBDIVS,
        "canvas side must be tile_size * SUBDIVS"
    );
    if highlight {
        highlight_in_place(img.data_mut());
    }
    downsample(img, tile_size, out);
}

/// MiniGrid's `highlight_img` with white and alpha 0.3.
///
/// numpy computes `uint8(255) - img` in u8 (no wrap: 255 ≥ v), multiplies by the Python float
/// 0.3 into float64, adds `img` in float64, clips to [0, 255] and truncates back to u8.
fn highlight_in_place(px: &mut [u8]) {
    for v in px {
        let blended = *v as f64 + 0.3 * (255 - *v) as f64;
        *v = blended.clamp(0.0, 255.0) as u8;
    }
}

/// MiniGrid's `downsample` followed by the u8 store in `Grid.render`.
///
/// `img.mean(axis=3)` averages the three subpixels of a row in float64 (the sum of u8 values is
/// exact), then `mean(axis=1)` averages those three float64 means in order, and assigning the
/// float64 tile into the u8 frame truncates. Averaging the nine values at once would round
/// differently (e.g. 84.99999999999999 vs 85), so the two passes are kept.
fn downsample(img: &Canvas, tile_size: usize, out: &mut [u8]) {
    let side = img.side();
    let src = img.data();
    assert_eq!(
        out.len(),
        tile_size * tile_size * 3,
        "tile buffer has the wrong length"
    );
    for ty in 0..tile_size {
        for tx in 0..tile_size {
            for ch in 0..3 {
                let mut acc = 0.0f64;
                for r in 0..SUBDIVS {
                    let row = (ty * SUBDIVS + r) * side;
                    let mut sum = 0.0f64;
                    for s in 0..SUBDIVS {
                        sum += src[(row + tx * SUBDIVS + s) * 3 + ch] as f64;
                    }
                    acc += sum / SUBDIVS as f64;
                }
                out[(ty * tile_size + tx) * 3 + ch] = (acc / SUBDIVS as f64) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn highlight_truncates_like_numpy() {
        // 0 + 0.3 * 255 = 76.5 → 76; 100 + 0.3 * 155 = 146.5 → 146; 255 stays 255.
        let mut px = [0u8, 100, 255];
        highlight_in_place(&mut px);
        assert_eq!(px, [76, 146, 255]);
    }

    #[test]
    fn empty_tile_has_grid_lines_only() {
        let mut out = vec![0u8; 8 * 8 * 3];
        draw_tile(None, None, false, 8, &mut out);
        // The lines cover 1 of the 24 supersampled rows and columns: the top-left pixel's 3×3
        // block has 5 grey subpixels (mean 55.5 → 55), a top-edge pixel 3 (33.3 → 33).
        assert_eq!(&out[0..3], &[55, 55, 55]);
        assert_eq!(&out[4 * 3..4 * 3 + 3], &[33, 33, 33]);
        let c = (4 * 8 + 4) * 3;
        assert_eq!(&out[c..c + 3], &[0, 0, 0]);
    }
}
