//! Writing observations as PNG files.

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
