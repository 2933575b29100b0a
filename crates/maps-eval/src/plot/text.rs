//! Text for figures: DejaVu Sans (a subset of Latin, Greek and a few symbols, embedded; its
//! licence is `assets/DejaVuSans-LICENSE.txt`), measured and rasterised with `ab_glyph`. SVG
//! figures name the same font, so layouts measured here hold in both formats.

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, Glyph, ScaleFont};

/// The embedded font file: DejaVu Sans 2.37, subset with fontTools' `pyftsubset` to
/// U+0020–007E, U+00A0–00FF, Greek, dashes, quotes, arrows, `−`, `≈`, `≤`, `≥`, `∞`, `•`, `Ŝ`,
/// without hinting and layout tables (see docs/report.md).
pub const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans-subset.ttf");

/// The font family name SVG output asks for (with fallbacks).
pub const SVG_FONT_FAMILY: &str = "'DejaVu Sans', Verdana, sans-serif";

fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded font parses"))
}

/// ab_glyph's scale (the height from descent to ascent) for an em size (SVG's font-size).
fn px_scale(size: f64) -> ab_glyph::PxScale {
    let f = font();
    let em = f
        .units_per_em()
        .expect("the embedded font has units per em");
    ab_glyph::PxScale::from(size as f32 * f.height_unscaled() / em)
}

/// Glyphs of `text` laid out on a baseline at y = 0 from x = 0 at font size `size` (the em
/// size, as SVG's `font-size`). Characters the font lacks show as its missing-glyph box.
fn layout(text: &str, size: f64) -> (Vec<Glyph>, f64) {
    let f = font();
    let scale = px_scale(size);
    let scaled = f.as_scaled(scale);
    let mut x = 0.0f32;
    let mut prev = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            x += scaled.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(scale, point(x, 0.0)));
        x += scaled.h_advance(id);
        prev = Some(id);
    }
    (glyphs, f64::from(x))
}

/// Width of `text` at font size `size`, in the figure's units.
pub fn text_width(text: &str, size: f64) -> f64 {
    layout(text, size).1
}

/// Height of capital letters above the baseline at font size `size` (for centring).
pub fn cap_height(size: f64) -> f64 {
    0.729 * size
}

/// Coverage of `text` (values in [0, 1]) in a `width × height` buffer whose baseline origin is
/// at (ox, oy), `size` being the font size in pixels.
pub(crate) fn coverage(
    text: &str,
    size: f64,
    ox: f64,
    oy: f64,
    width: usize,
    height: usize,
) -> Vec<f32> {
    let f = font();
    let (glyphs, _) = layout(text, size);
    let mut buf = vec![0f32; width * height];
    for mut g in glyphs {
        g.position.x += ox as f32;
        g.position.y += oy as f32;
        let Some(outlined) = f.outline_glyph(g) else {
            continue;
        };
        let b = outlined.px_bounds();
        outlined.draw(|x, y, c| {
            let (px, py) = (b.min.x as i64 + i64::from(x), b.min.y as i64 + i64::from(y));
            if px >= 0 && py >= 0 && (px as usize) < width && (py as usize) < height {
                let i = py as usize * width + px as usize;
                buf[i] = (buf[i] + c).min(1.0);
            }
        });
    }
    buf
}

/// Ascent and descent (positive, below the baseline) at font size `size`.
pub(crate) fn extent(size: f64) -> (f64, f64) {
    let f = font();
    let scaled = f.as_scaled(px_scale(size));
    (f64::from(scaled.ascent()), f64::from(-scaled.descent()))
}

/// Draws `text` into an RGB image (`width × height`, row-major) with its baseline starting at
/// (x, baseline), at font size `size` pixels: the text of figures, for pictures made
/// elsewhere (the rows of `maps augment gallery`).
#[allow(clippy::too_many_arguments)]
pub fn draw_text_rgb(
    rgb: &mut [u8],
    width: usize,
    height: usize,
    x: f64,
    baseline: f64,
    text: &str,
    size: f64,
    color: [u8; 3],
) {
    let cov = coverage(text, size, x, baseline, width, height);
    for (i, &a) in cov.iter().enumerate() {
        if a > 0.0 {
            for k in 0..3 {
                let p = &mut rgb[i * 3 + k];
                *p = (f32::from(*p) * (1.0 - a) + f32::from(color[k]) * a).round() as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_grow_with_text_and_size() {
        let a = text_width("environment steps", 12.0);
        assert!(a > 80.0 && a < 130.0, "{a}");
        assert!((text_width("environment steps", 24.0) - 2.0 * a).abs() < 0.1);
        assert!(text_width("±−≥τŜ", 12.0) > 20.0);
    }

    #[test]
    fn coverage_draws_ink() {
        let buf = coverage("Hi", 20.0, 1.0, 18.0, 40, 24);
        let ink: f32 = buf.iter().sum();
        assert!(ink > 20.0, "{ink}");
    }
}
