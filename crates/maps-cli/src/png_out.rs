//! Writing observations as PNG files, and the label column of the galleries and figures.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{bail, Context};
use maps_env::{ObsKind, Observation};

/// Writes an RGB or grayscale observation to `path` as an 8-bit PNG.
pub fn write_png(path: &Path, obs: &Observation) -> anyhow::Result<()> {
    let color = match obs.kind {
        ObsKind::Rgb => png::ColorType::Rgb,
        ObsKind::Gray => png::ColorType::Grayscale,
        ObsKind::Symbolic => {
            bail!("a symbolic observation is not an image; render the environment instead")
        }
    };
    let [height, width, _] = obs.shape;
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width as u32, height as u32);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder
        .write_header()
        .with_context(|| format!("cannot write {}", path.display()))?;
    writer
        .write_image_data(&obs.data)
        .with_context(|| format!("cannot write {}", path.display()))?;
    writer
        .finish()
        .with_context(|| format!("cannot finish {}", path.display()))?;
    Ok(())
}

/// A mosaic of frame rows (rows of equal height, `pad` pixels apart) with a white column on
/// the left holding each row's name (the gallery's augmentation ids, the reconstruction
/// figure's row meanings), drawn with the report's font. The column is as wide as the longest
/// of `all_names`, so that every strip of one gallery has the same layout.
pub fn labelled(
    mosaic: &Observation,
    all_names: &[&str],
    names: &[&str],
    pad: usize,
) -> Observation {
    use maps_eval::plot::text::{cap_height, draw_text_rgb, text_width};
    let [h, w, _] = mosaic.shape;
    let row_h = (h - pad) / names.len().max(1) - pad;
    let size = (row_h as f64 * 0.22).clamp(11.0, 18.0);
    let margin = (size * 0.7).round() as usize;
    let col = all_names
        .iter()
        .map(|n| text_width(n, size))
        .fold(0.0, f64::max)
        .ceil() as usize
        + 2 * margin;
    let width = col + w;
    let mut data = vec![255u8; h * width * 3];
    for y in 0..h {
        let src = &mosaic.data[y * w * 3..(y + 1) * w * 3];
        data[(y * width + col) * 3..(y * width + col + w) * 3].copy_from_slice(src);
    }
    for (i, name) in names.iter().enumerate() {
        let centre = (pad + i * (row_h + pad)) as f64 + row_h as f64 / 2.0;
        let baseline = centre + cap_height(size) / 2.0;
        let x = (col - margin) as f64 - text_width(name, size);
        draw_text_rgb(&mut data, width, h, x, baseline, name, size, [34, 34, 34]);
    }
    Observation::new(ObsKind::Rgb, [h, width, 3], data)
}
