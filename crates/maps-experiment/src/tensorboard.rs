//! TensorBoard event files, written natively: TFRecord framing around hand-encoded `Event`
//! protocol buffers holding scalar summaries. No TensorFlow or protobuf dependency.
//!
//! A record is `u64 length (LE) · u32 masked CRC-32C of the length · data · u32 masked CRC-32C
//! of the data`. The first record of a file is an `Event { wall_time, file_version:
//! "brain.Event:2" }`; every later one an `Event { wall_time, step, summary { value { tag,
//! simple_value } … } }`.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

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
    let mut e = Vec::new();
    key(&mut e, 1, 1);
    e.extend_from_slice(&wall_time.to_le_bytes());
    key(&mut e, 2, 0);
    varint(&mut e, step);
    bytes_field(&mut e, 5, &summary);
    e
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
