//! The wire format between the Rust side and python/gym_worker.py (docs/gym-bridge.md).
//!
//! Requests are one opcode byte and a fixed little-endian payload; replies start with a status
//! byte. Only the one-time make and list replies are JSON; steps carry raw frame bytes.

use serde::Deserialize;

/// Bumped on every change to the format; the worker refuses a make request of another version.
pub const PROTOCOL_VERSION: u32 = 1;

pub const OP_MAKE: u8 = b'M';
pub const OP_RESET: u8 = b'R';
pub const OP_STEP: u8 = b'S';
pub const OP_LIST: u8 = b'L';
pub const OP_QUIT: u8 = b'Q';

pub const STATUS_OK: u8 = 0;
pub const STATUS_ERROR: u8 = 1;

pub const FLAG_TERMINATED: u8 = 1;
pub const FLAG_TRUNCATED: u8 = 2;
/// The worker reset the env after this step; the first frame of the next episode follows.
pub const FLAG_RESET: u8 = 4;

/// Bytes after the status byte of a step reply: reward f64, flags u8, lives i32.
pub const STEP_HEADER_LEN: usize = 13;
/// Bytes after the status byte of a reset reply: lives i32.
pub const RESET_HEADER_LEN: usize = 4;

/// `S`, action u32, autoreset u8.
pub fn step_request(action: u32, autoreset: bool) -> [u8; 6] {
    let a = action.to_le_bytes();
    [OP_STEP, a[0], a[1], a[2], a[3], autoreset as u8]
}

/// `R`, has_seed u8, seed u64.
pub fn reset_request(seed: Option<u64>) -> [u8; 10] {
    let mut out = [0u8; 10];
    out[0] = OP_RESET;
    out[1] = seed.is_some() as u8;
    out[2..].copy_from_slice(&seed.unwrap_or(0).to_le_bytes());
    out
}

/// `M` or another JSON-carrying opcode, u32 length, JSON body.
pub fn json_request(op: u8, body: &serde_json::Value) -> Vec<u8> {
    let text = body.to_string();
    let mut out = Vec::with_capacity(5 + text.len());
    out.push(op);
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out
}

/// The decoded header of a step reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepHeader {
    pub reward: f64,
    pub flags: u8,
    pub lives: i32,
}

impl StepHeader {
    pub fn decode(bytes: &[u8; STEP_HEADER_LEN]) -> StepHeader {
        StepHeader {
            reward: f64::from_le_bytes(bytes[0..8].try_into().unwrap()),
            flags: bytes[8],
            lives: i32::from_le_bytes(bytes[9..13].try_into().unwrap()),
        }
    }
}

/// The worker's answer to a make request: what it built and what it will send.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Handshake {
    pub protocol: u32,
    /// `"shm"` (frames in the shared two-slot file the request named) or `"pipe"`.
    #[serde(default = "pipe")]
    pub transport: String,
    /// `"ale"` (DreamerV2 preprocessing in the worker) or `"generic"` (frames as they are).
    pub pipeline: String,
    /// `[height, width, channels]` of every frame on the wire (before the Rust-side resize).
    pub frame_shape: [usize; 3],
    pub dtype: String,
    pub n_actions: usize,
    pub action_meanings: Option<Vec<String>>,
    /// The ROM name for ALE ids.
    pub game: Option<String>,
    /// Versions of python, gymnasium, ale_py and numpy in the worker, for provenance.
    pub versions: std::collections::BTreeMap<String, String>,
}

fn pipe() -> String {
    "pipe".into()
}

/// A worker's error reply.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default)]
pub struct ErrorReply {
    pub kind: String,
    pub message: String,
    pub traceback: String,
    pub package: Option<String>,
    pub id: Option<String>,
    pub suggestions: Vec<String>,
    pub game: Option<String>,
    pub observation: Option<String>,
    pub action: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_little_endian() {
        assert_eq!(step_request(0x0102_0304, true), [b'S', 4, 3, 2, 1, 1]);
        let r = reset_request(Some(258));
        assert_eq!(r[..4], [b'R', 1, 2, 1]);
        assert_eq!(reset_request(None)[1], 0);
        let m = json_request(OP_MAKE, &serde_json::json!({"a": 1}));
        assert_eq!(m[0], b'M');
        assert_eq!(
            u32::from_le_bytes(m[1..5].try_into().unwrap()) as usize,
            m.len() - 5
        );
    }

    #[test]
    fn step_header_decodes() {
        let mut b = [0u8; STEP_HEADER_LEN];
        b[..8].copy_from_slice(&2.5f64.to_le_bytes());
        b[8] = FLAG_TERMINATED | FLAG_RESET;
        b[9..].copy_from_slice(&(-1i32).to_le_bytes());
        let h = StepHeader::decode(&b);
        assert_eq!(
            h,
            StepHeader {
                reward: 2.5,
                flags: 5,
                lives: -1
            }
        );
    }
}
