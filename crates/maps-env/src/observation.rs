//! The one observation type that crosses crate boundaries.

/// How the bytes of an [`Observation`] are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObsKind {
    /// MiniGrid's symbolic encoding: `shape = [width, height, 3]` in MiniGrid's array order
    /// `[x][y][c]`, channels (object, colour, state).
    Symbolic,
    /// An RGB image: `shape = [height, width, 3]`, row-major HWC.
    Rgb,
    /// A grayscale image: `shape = [height, width, 1]`.
    Gray,
}

impl ObsKind {
    /// Short lowercase name used in CLI flags and logs.
    pub fn name(self) -> &'static str {
        match self {
            ObsKind::Symbolic => "symbolic",
            ObsKind::Rgb => "rgb",
            ObsKind::Gray => "gray",
        }
    }
}

/// A u8 observation: a symbolic grid or an image frame. Observations are never stored as f32.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Observation {
    pub kind: ObsKind,
    /// Three dimensions; see [`ObsKind`] for their meaning.
    pub shape: [usize; 3],
    /// `shape[0] * shape[1] * shape[2]` bytes, last dimension fastest.
    pub data: Vec<u8>,
}

impl Observation {
    /// Builds an observation, checking that `data` has as many bytes as `shape` says.
    pub fn new(kind: ObsKind, shape: [usize; 3], data: Vec<u8>) -> Self {
        assert_eq!(
            data.len(),
            shape[0] * shape[1] * shape[2],
            "observation data length does not match shape {shape:?}"
        );
        Observation { kind, shape, data }
    }

    /// An all-zero observation of the given kind and shape.
    pub fn zeros(kind: ObsKind, shape: [usize; 3]) -> Self {
        Observation {
            kind,
            shape,
            data: vec![0; shape[0] * shape[1] * shape[2]],
        }
    }

    /// Index of element `(i, j, k)` in `data`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.shape[1] + j) * self.shape[2] + k
    }

    /// Element `(i, j, k)`.
    #[inline]
    pub fn at(&self, i: usize, j: usize, k: usize) -> u8 {
        self.data[self.index(i, j, k)]
    }

    /// The bytes as lowercase hex, in array order (the CLI's rollout format).
    pub fn to_hex(&self) -> String {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut s = String::with_capacity(self.data.len() * 2);
        for &b in &self.data {
            s.push(DIGITS[(b >> 4) as usize] as char);
            s.push(DIGITS[(b & 15) as usize] as char);
        }
        s
    }
}
