//! TensorBoard event files, written natively: TFRecord framing around hand-encoded `Event`
//! protocol buffers holding scalar and image summaries. No TensorFlow or protobuf dependency.
//!
//! A record is `u64 length (LE) · u32 masked CRC-32C of the length · data · u32 masked CRC-32C
//! of the data`. The first record of a file is an `Event { wall_time, file_version:
//! "brain.Event:2" }`; every later one an `Event { wall_time, step, summary { value { tag,
//! simple_value } … } }` of scalars, or an `Event { wall_time, step, summary { value { tag,
//! image { height, width, colorspace, encoded_image_string } } } }` of one image, encoded as
//! PNG (TensorBoard's images tab).

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use maps_env::{ObsKind, Observation};

use crate::crc32c::masked_crc32c;

/// Appends scalar summaries to one event file.
#[derive(Debug)]
pub struct EventWriter {
    path: PathBuf,
    file: File,
    len: u64,
}

impl EventWriter {
    /// Creates `path` and writes the file-version record.
    pub fn create(path: &Path, wall_time: f64) -> io::Result<Self> {
        let file = OpenOptions::new().create_new(true).write(true).open(path)?;
        let mut w = EventWriter {
            path: path.to_path_buf(),
            file,
            len: 0,
        };
        w.write_record(&file_version_event(wall_time))?;
        Ok(w)
    }

    /// Opens an existing file for appending, cut back to `len` bytes (a checkpoint's view of
    /// it, so that records written after the checkpoint are not repeated on resume).
    pub fn reopen(path: &Path, len: u64) -> io::Result<Self> {
        let file = OpenOptions::new().write(true).open(path)?;
        file.set_len(len)?;
        let mut w = EventWriter {
            path: path.to_path_buf(),
            file,
            len,
        };
        w.seek_end()?;
        Ok(w)
    }

    fn seek_end(&mut self) -> io::Result<()> {
        use std::io::Seek;
        self.file.seek(io::SeekFrom::Start(self.len))?;
        Ok(())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes written so far.
    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Writes one event holding every `(tag, value)` scalar at `step`.
    pub fn scalars(
        &mut self,
        step: u64,
        wall_time: f64,
        values: &[(String, f64)],
    ) -> io::Result<()> {
        if values.is_empty() {
            return Ok(());
        }
        self.write_record(&scalar_event(step, wall_time, values))
    }

    /// Writes one event holding the image `picture` (RGB or grayscale) as `tag` at `step`.
    ///
    /// # Panics
    /// When `picture` is a symbolic observation: draw it first (`maps_augment::picture`).
    pub fn image(
        &mut self,
        step: u64,
        wall_time: f64,
        tag: &str,
        picture: &Observation,
    ) -> io::Result<()> {
        self.write_record(&image_event(step, wall_time, tag, picture))
    }

    /// Flushes to the operating system (and to disk with `sync`).
    pub fn flush(&mut self, sync: bool) -> io::Result<()> {
        self.file.flush()?;
        if sync {
            self.file.sync_data()?;
        }
        Ok(())
    }

    fn write_record(&mut self, data: &[u8]) -> io::Result<()> {
        let record = frame(data);
        self.file.write_all(&record)?;
        self.len += record.len() as u64;
        Ok(())
    }
}

/// One TFRecord around `data`.
pub fn frame(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

// Protocol-buffer wire format: a key is (field << 3 | wire type); wire types used here are
// 0 (varint), 1 (64-bit), 2 (length-delimited) and 5 (32-bit).

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(out: &mut Vec<u8>, field: u64, wire: u64) {
    varint(out, (field << 3) | wire);
}

fn bytes_field(out: &mut Vec<u8>, field: u64, data: &[u8]) {
    key(out, field, 2);
    varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

/// `Event { wall_time = 1 (double), file_version = 3 (string) }`.
fn file_version_event(wall_time: f64) -> Vec<u8> {
    let mut e = Vec::new();
    key(&mut e, 1, 1);
    e.extend_from_slice(&wall_time.to_le_bytes());
    bytes_field(&mut e, 3, b"brain.Event:2");
    e
}

/// `Event { wall_time = 1 (double), step = 2 (int64), summary = 5 }` around a summary's bytes.
fn event(step: u64, wall_time: f64, summary: &[u8]) -> Vec<u8> {
    let mut e = Vec::new();
    key(&mut e, 1, 1);
    e.extend_from_slice(&wall_time.to_le_bytes());
    key(&mut e, 2, 0);
    varint(&mut e, step);
    bytes_field(&mut e, 5, summary);
    e
}

/// `Event { wall_time = 1, step = 2 (int64), summary = 5 { value = 1 { tag = 1 (string),
/// simple_value = 2 (float) } … } }`.
fn scalar_event(step: u64, wall_time: f64, values: &[(String, f64)]) -> Vec<u8> {
    let mut summary = Vec::new();
    for (tag, v) in values {
        let mut value = Vec::new();
        bytes_field(&mut value, 1, tag.as_bytes());
        key(&mut value, 2, 5);
        value.extend_from_slice(&(*v as f32).to_le_bytes());
        bytes_field(&mut summary, 1, &value);
    }
    event(step, wall_time, &summary)
}

/// `Event { wall_time = 1, step = 2, summary = 5 { value = 1 { tag = 1, image = 4 { height =
/// 1 (int32), width = 2 (int32), colorspace = 3 (int32: 1 grayscale, 3 RGB),
/// encoded_image_string = 4 (PNG bytes) } } } }`.
fn image_event(step: u64, wall_time: f64, tag: &str, picture: &Observation) -> Vec<u8> {
    let [height, width, _] = picture.shape;
    let colorspace = match picture.kind {
        ObsKind::Rgb => 3,
        ObsKind::Gray => 1,
        ObsKind::Symbolic => panic!("a symbolic observation is not an image; draw it first"),
    };
    let mut image = Vec::new();
    for (field, v) in [(1, height as u64), (2, width as u64), (3, colorspace)] {
        key(&mut image, field, 0);
        varint(&mut image, v);
    }
    bytes_field(&mut image, 4, &png_bytes(picture));
    let mut value = Vec::new();
    bytes_field(&mut value, 1, tag.as_bytes());
    bytes_field(&mut value, 4, &image);
    let mut summary = Vec::new();
    bytes_field(&mut summary, 1, &value);
    event(step, wall_time, &summary)
}

/// An RGB or grayscale picture as an 8-bit PNG.
fn png_bytes(picture: &Observation) -> Vec<u8> {
    let [height, width, _] = picture.shape;
    let color = match picture.kind {
        ObsKind::Gray => png::ColorType::Grayscale,
        ObsKind::Rgb | ObsKind::Symbolic => png::ColorType::Rgb,
    };
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    // Figures of flat colours: the strongest deflate and adaptive filters make them about 20×
    // smaller than the defaults (a 2,900 × 1,046 open-loop image of MiniGrid views: 2.9 MB
    // against about 0.15 MB), for a few tens of milliseconds.
    encoder.set_compression(png::Compression::Best);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header().expect("a PNG header into memory");
    writer
        .write_image_data(&picture.data)
        .expect("the picture's bytes are its shape's");
    writer.finish().expect("a PNG into memory");
    out
}

/// Reads the records of an event file back, checking every checksum.
#[cfg(test)]
pub(crate) fn read_records(bytes: &[u8]) -> Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let header = bytes.get(at..at + 12).ok_or("truncated record header")?;
        let len_bytes: [u8; 8] = header[..8].try_into().expect("8 bytes");
        let crc = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
        if crc != masked_crc32c(&len_bytes) {
            return Err(format!("bad length checksum at byte {at}"));
        }
        let len = u64::from_le_bytes(len_bytes) as usize;
        let data = bytes
            .get(at + 12..at + 12 + len)
            .ok_or("truncated record data")?;
        let crc = bytes
            .get(at + 12 + len..at + 16 + len)
            .ok_or("truncated record checksum")?;
        if u32::from_le_bytes(crc.try_into().expect("4 bytes")) != masked_crc32c(data) {
            return Err(format!("bad data checksum at byte {at}"));
        }
        out.push(data.to_vec());
        at += 16 + len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_version_record_has_tensorflows_header() {
        let rec = frame(&file_version_event(1.5));
        // 24 bytes of data: every TensorFlow event file starts with these 12 bytes.
        assert_eq!(
            &rec[..12],
            &[0x18, 0, 0, 0, 0, 0, 0, 0, 0xa3, 0x7f, 0x4b, 0x22]
        );
        assert_eq!(&rec[12..13], &[0x09]);
        assert_eq!(&rec[13..21], &1.5f64.to_le_bytes());
        assert_eq!(&rec[21..23], &[0x1a, 13]);
        assert_eq!(&rec[23..36], b"brain.Event:2");
    }

    #[test]
    fn scalar_event_encodes_step_tag_and_value() {
        let e = scalar_event(300, 2.0, &[("eval/return".to_string(), 0.5)]);
        let mut expected = vec![0x09];
        expected.extend_from_slice(&2.0f64.to_le_bytes());
        expected.extend_from_slice(&[0x10, 0xac, 0x02]); // step 300 as a varint
                                                         // summary (field 5) { value (field 1) { tag (1) "eval/return", simple_value (2) 0.5 } }
        let tag = b"eval/return";
        let value_len = 2 + tag.len() + 5;
        expected.extend_from_slice(&[
            0x2a,
            (value_len + 2) as u8,
            0x0a,
            value_len as u8,
            0x0a,
            tag.len() as u8,
        ]);
        expected.extend_from_slice(tag);
        expected.push(0x15);
        expected.extend_from_slice(&0.5f32.to_le_bytes());
        assert_eq!(e, expected);
    }

    /// The protocol-buffer fields one by one, as TensorBoard's reader decodes them.
    fn fields(mut bytes: &[u8]) -> Vec<(u64, Vec<u8>)> {
        let varint = |b: &mut &[u8]| -> u64 {
            let (mut v, mut shift) = (0u64, 0);
            loop {
                let byte = b[0];
                *b = &b[1..];
                v |= u64::from(byte & 0x7f) << shift;
                shift += 7;
                if byte < 0x80 {
                    return v;
                }
            }
        };
        let mut out = Vec::new();
        while !bytes.is_empty() {
            let k = varint(&mut bytes);
            let (field, wire) = (k >> 3, k & 7);
            let value = match wire {
                0 => varint(&mut bytes).to_le_bytes().to_vec(),
                1 => {
                    let (v, rest) = bytes.split_at(8);
                    bytes = rest;
                    v.to_vec()
                }
                2 => {
                    let len = varint(&mut bytes) as usize;
                    let (v, rest) = bytes.split_at(len);
                    bytes = rest;
                    v.to_vec()
                }
                _ => panic!("wire type {wire}"),
            };
            out.push((field, value));
        }
        out
    }

    fn field(fields: &[(u64, Vec<u8>)], n: u64) -> &[u8] {
        &fields.iter().find(|(f, _)| *f == n).unwrap().1
    }

    fn int(bytes: &[u8]) -> u64 {
        u64::from_le_bytes(bytes.try_into().unwrap())
    }

    /// An image event holds the step, the tag and `Summary.Image`'s height, width, colorspace
    /// and a PNG of the picture's size and pixels.
    #[test]
    fn image_event_encodes_size_colorspace_and_png() {
        let data: Vec<u8> = (0..2 * 3 * 3).map(|v| v as u8 * 10).collect();
        let picture = Observation::new(ObsKind::Rgb, [2, 3, 3], data.clone());
        let event = fields(&image_event(7, 1.5, "train/openl_image", &picture));
        assert_eq!(int(field(&event, 2)), 7);
        let summary = fields(field(&event, 5));
        let value = fields(field(&summary, 1));
        assert_eq!(field(&value, 1), b"train/openl_image");
        let image = fields(field(&value, 4));
        let (height, width, colorspace) = (
            int(field(&image, 1)),
            int(field(&image, 2)),
            int(field(&image, 3)),
        );
        assert_eq!((height, width, colorspace), (2, 3, 3));
        let mut reader = png::Decoder::new(std::io::Cursor::new(field(&image, 4).to_vec()))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(pixels, data);
        let gray = Observation::new(ObsKind::Gray, [1, 2, 1], vec![0, 255]);
        let event = fields(&image_event(0, 0.0, "g", &gray));
        let image = fields(field(&fields(field(&fields(field(&event, 5)), 1)), 4));
        assert_eq!(int(field(&image, 3)), 1);
    }

    #[test]
    fn written_files_read_back_and_truncate() {
        let dir = std::env::temp_dir().join(format!("maps-tb-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("events.out.tfevents.test");
        let mut w = EventWriter::create(&path, 1.0).unwrap();
        w.scalars(1, 1.0, &[("a".into(), 1.0)]).unwrap();
        let keep = w.len();
        w.scalars(2, 1.0, &[("a".into(), 2.0), ("b".into(), 3.0)])
            .unwrap();
        w.flush(false).unwrap();
        assert_eq!(
            read_records(&std::fs::read(&path).unwrap()).unwrap().len(),
            3
        );
        let mut w = EventWriter::reopen(&path, keep).unwrap();
        w.scalars(3, 1.0, &[("a".into(), 4.0)]).unwrap();
        w.flush(false).unwrap();
        let records = read_records(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(records.len(), 3);
        assert_eq!(records[2], scalar_event(3, 1.0, &[("a".into(), 4.0)]));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
