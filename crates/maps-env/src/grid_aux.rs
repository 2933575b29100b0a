//! A compact per-step record of a grid world's state, for augmentations that must redraw an
//! observation (a permuted palette, recoloured exterior walls, swapped sprites) from a replay.
//!
//! An RGB frame or a symbolic view does not say which cells are exterior walls or where the
//! agent stands; [`Env::aux`](crate::Env::aux) hands this record to the replay next to every
//! observation, and the augmentation's sequence form redraws from it exactly what its
//! environment-wrapper form draws from the live world.
//!
//! # Format (version 1)
//! 16 header bytes — magic `0xA7`, version, observation kind (0 symbolic view, 1 full
//! symbolic, 2 full RGB, 3 RGB agent view), tile size, view size, width, height, agent x, y,
//! direction, the carried object's encoding (3 bytes, all 0 for none), 1 if the full RGB
//! frame is highlighted — then the world's `width × height` cell encodings (object, colour,
//! state) in row-major `y * width + x` order (the agent is not in it), then the agent view's
//! visibility (`view²` bits, `vy * view + vx`) and the full-grid highlight mask
//! (`width × height` bits), each packed little-endian into bytes. 8×8 DoorKey: 223 bytes,
//! 5×5: 102.

use maps_error::{Diagnostic, ExitClass};

use crate::grid::{code, Color, DoorState, Grid, Object};

const MAGIC: u8 = 0xA7;
const VERSION: u8 = 1;
const HEADER: usize = 16;

/// Which observation the world produced, as the record stores it (one byte): DoorKey's
/// `GridObs` (its `grid_aux()` makes the record), with the view and full-grid renderings apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AuxObs {
    /// The agent's symbolic view, `[view, view, 3]`.
    SymbolicView,
    /// The whole grid, symbolic, `[width, height, 3]`, agent encoded in its cell.
    SymbolicFull,
    /// The whole grid rendered RGB, `[height·tile, width·tile, 3]`.
    RgbFull,
    /// The agent's view rendered RGB, `[view·tile, view·tile, 3]`.
    RgbView,
}

impl AuxObs {
    fn code(self) -> u8 {
        match self {
            AuxObs::SymbolicView => 0,
            AuxObs::SymbolicFull => 1,
            AuxObs::RgbFull => 2,
            AuxObs::RgbView => 3,
        }
    }

    fn from_code(c: u8) -> Option<Self> {
        [
            AuxObs::SymbolicView,
            AuxObs::SymbolicFull,
            AuxObs::RgbFull,
            AuxObs::RgbView,
        ]
        .get(c as usize)
        .copied()
    }
}

/// Why an auxiliary record could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuxError {
    #[error(
        "auxiliary record is not a grid record (magic/version {magic:#x}/{version}, {len} bytes)"
    )]
    NotGridAux { magic: u8, version: u8, len: usize },
    #[error("grid auxiliary record has {got} bytes, its header says {expected}")]
    Length { got: usize, expected: usize },
    #[error("grid auxiliary record has an invalid cell encoding {encoding:?}")]
    BadCell { encoding: [u8; 3] },
}

/// A record that does not read is a failure of the run that stored it (exit code 1).
impl Diagnostic for AuxError {
    fn hint(&self) -> Option<String> {
        match self {
            AuxError::NotGridAux { .. } => Some(
                "grid augmentations need a replay filled from a grid world (microgrid, \
                 macrogrid) that stores env.aux()"
                    .into(),
            ),
            AuxError::Length { .. } => {
                Some("the record was truncated or written by another version".into())
            }
            AuxError::BadCell { .. } => None,
        }
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Failure
    }
}

/// One step's grid world state: everything needed to redraw its observation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GridAux {
    pub obs: AuxObs,
    pub tile_size: usize,
    pub view_size: usize,
    /// The world without the agent.
    pub grid: Grid,
    /// The agent's cell.
    pub agent_pos: (usize, usize),
    /// 0 east, 1 south, 2 west, 3 north.
    pub agent_dir: u8,
    pub carrying: Option<Object>,
    /// The agent view's visible cells, `vy * view + vx`.
    pub view_visible: Vec<bool>,
    /// The full render's highlighted cells, `y * width + x`, when the RGB frame is highlighted.
    pub highlight: Option<Vec<bool>>,
}

/// The object a MiniGrid (object, colour, state) encoding stands for; `Ok(None)` for an empty
/// cell (and for unseen, which no world cell is).
pub fn decode_object(e: [u8; 3]) -> Result<Option<Object>, AuxError> {
    let bad = AuxError::BadCell { encoding: e };
    let color = || Color::from_index(e[1]).ok_or(bad.clone());
    Ok(Some(match e[0] {
        code::UNSEEN | code::EMPTY => return Ok(None),
        code::WALL => Object::Wall(color()?),
        code::FLOOR => Object::Floor(color()?),
        code::DOOR => {
            let state = match e[2] {
                0 => DoorState::Open,
                1 => DoorState::Closed,
                2 => DoorState::Locked,
                _ => return Err(bad),
            };
            Object::Door {
                color: color()?,
                state,
            }
        }
        code::KEY => Object::Key(color()?),
        code::BALL => Object::Ball(color()?),
        code::BOX => Object::Box(color()?),
        code::GOAL => Object::Goal,
        code::LAVA => Object::Lava,
        _ => return Err(bad),
    }))
}

fn pack_bits(bits: &[bool], out: &mut Vec<u8>) {
    for chunk in bits.chunks(8) {
        out.push(
            chunk
                .iter()
                .enumerate()
                .fold(0u8, |b, (i, &v)| b | (u8::from(v) << i)),
        );
    }
}

fn unpack_bits(bytes: &[u8], n: usize) -> Vec<bool> {
    (0..n).map(|i| bytes[i / 8] >> (i % 8) & 1 == 1).collect()
}

impl GridAux {
    /// Bytes of the encoded record for a `width × height` world and a `view × view` view.
    pub fn encoded_len(width: usize, height: usize, view: usize) -> usize {
        HEADER + width * height * 3 + (view * view).div_ceil(8) + (width * height).div_ceil(8)
    }

    /// Appends the encoded record to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let (w, h) = (self.grid.width(), self.grid.height());
        let carry = self.carrying.map_or([0; 3], Object::encode);
        out.extend_from_slice(&[
            MAGIC,
            VERSION,
            self.obs.code(),
            self.tile_size as u8,
            self.view_size as u8,
            w as u8,
            h as u8,
            self.agent_pos.0 as u8,
            self.agent_pos.1 as u8,
            self.agent_dir,
            carry[0],
            carry[1],
            carry[2],
            u8::from(self.highlight.is_some()),
            0,
            0,
        ]);
        for y in 0..h {
            for x in 0..w {
                out.extend_from_slice(&self.grid.encode_cell(x, y));
            }
        }
        pack_bits(&self.view_visible, out);
        match &self.highlight {
            Some(mask) => pack_bits(mask, out),
            None => out.resize(out.len() + (w * h).div_ceil(8), 0),
        }
    }

    /// The encoded record.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::encoded_len(
            self.grid.width(),
            self.grid.height(),
            self.view_size,
        ));
        self.encode_into(&mut out);
        out
    }

    /// Reads a record written by [`GridAux::encode`].
    pub fn decode(bytes: &[u8]) -> Result<GridAux, AuxError> {
        if bytes.len() < HEADER || bytes[0] != MAGIC || bytes[1] != VERSION {
            return Err(AuxError::NotGridAux {
                magic: bytes.first().copied().unwrap_or(0),
                version: bytes.get(1).copied().unwrap_or(0),
                len: bytes.len(),
            });
        }
        let obs = AuxObs::from_code(bytes[2]).ok_or(AuxError::NotGridAux {
            magic: bytes[0],
            version: bytes[1],
            len: bytes.len(),
        })?;
        let (tile_size, view_size, w, h) = (
            bytes[3] as usize,
            bytes[4] as usize,
            bytes[5] as usize,
            bytes[6] as usize,
        );
        let expected = Self::encoded_len(w, h, view_size);
        if bytes.len() != expected {
            return Err(AuxError::Length {
                got: bytes.len(),
                expected,
            });
        }
        let carrying = decode_object([bytes[10], bytes[11], bytes[12]])?;
        let mut grid = Grid::new(w, h);
        let mut at = HEADER;
        for y in 0..h {
            for x in 0..w {
                grid.set(
                    x,
                    y,
                    decode_object([bytes[at], bytes[at + 1], bytes[at + 2]])?,
                );
                at += 3;
            }
        }
        let vn = view_size * view_size;
        let view_visible = unpack_bits(&bytes[at..], vn);
        at += vn.div_ceil(8);
        let highlight = (bytes[13] == 1).then(|| unpack_bits(&bytes[at..], w * h));
        Ok(GridAux {
            obs,
            tile_size,
            view_size,
            grid,
            agent_pos: (bytes[7] as usize, bytes[8] as usize),
            agent_dir: bytes[9],
            carrying,
            view_visible,
            highlight,
        })
    }

    /// The world cell shown at view cell `(vx, vy)`, which may lie outside the world: the agent
    /// sits at `(view/2, view−1)` looking toward row 0 (MiniGrid's egocentric view).
    pub fn view_to_world(&self, vx: usize, vy: usize) -> (isize, isize) {
        const DIR_TO_VEC: [(isize, isize); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];
        let (fx, fy) = DIR_TO_VEC[self.agent_dir as usize & 3];
        let (rx, ry) = (-fy, fx);
        let n = self.view_size;
        let ahead = (n - 1 - vy) as isize;
        let side = vx as isize - (n / 2) as isize;
        (
            self.agent_pos.0 as isize + fx * ahead + rx * side,
            self.agent_pos.1 as isize + fy * ahead + ry * side,
        )
    }

    /// True when world cell `(x, y)` is outside the world or on its outer wall ring.
    pub fn is_exterior(&self, x: isize, y: isize) -> bool {
        let (w, h) = (self.grid.width() as isize, self.grid.height() as isize);
        x <= 0 || y <= 0 || x >= w - 1 || y >= h - 1
    }

    /// The agent's view as a grid, like MiniGrid's `gen_obs_grid`: cells outside the world are
    /// grey walls, invisible cells are empty, and the agent's own cell `(view/2, view−1)` holds
    /// what it carries. Visibility comes from the record (it was computed by the world).
    pub fn view_grid(&self) -> Grid {
        let n = self.view_size;
        let (w, h) = (self.grid.width() as isize, self.grid.height() as isize);
        let mut g = Grid::new(n, n);
        for vy in 0..n {
            for vx in 0..n {
                if !self.view_visible[vy * n + vx] {
                    continue;
                }
                let (x, y) = self.view_to_world(vx, vy);
                let cell = if 0 <= x && x < w && 0 <= y && y < h {
                    self.grid.get(x as usize, y as usize)
                } else {
                    Some(Object::Wall(Color::Grey))
                };
                g.set(vx, vy, cell);
            }
        }
        g.set(n / 2, n - 1, self.carrying);
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> GridAux {
        let mut grid = Grid::new(5, 5);
        grid.wall_rect(0, 0, 5, 5, Object::Wall(Color::Grey));
        grid.set(3, 3, Some(Object::Goal));
        grid.set(
            2,
            1,
            Some(Object::Door {
                color: Color::Yellow,
                state: DoorState::Locked,
            }),
        );
        grid.set(1, 2, Some(Object::Key(Color::Yellow)));
        GridAux {
            obs: AuxObs::RgbFull,
            tile_size: 8,
            view_size: 7,
            grid,
            agent_pos: (1, 1),
            agent_dir: 2,
            carrying: Some(Object::Ball(Color::Blue)),
            view_visible: (0..49).map(|i| i % 3 == 0).collect(),
            highlight: Some((0..25).map(|i| i % 2 == 0).collect()),
        }
    }

    #[test]
    fn round_trips() {
        let a = sample();
        let bytes = a.encode();
        assert_eq!(bytes.len(), GridAux::encoded_len(5, 5, 7));
        assert_eq!(GridAux::decode(&bytes).unwrap(), a);
        let b = GridAux {
            highlight: None,
            carrying: None,
            obs: AuxObs::SymbolicView,
            ..a
        };
        assert_eq!(GridAux::decode(&b.encode()).unwrap(), b);
    }

    #[test]
    fn refuses_foreign_and_truncated_records() {
        assert!(matches!(
            GridAux::decode(&[1, 2, 3]),
            Err(AuxError::NotGridAux { .. })
        ));
        let bytes = sample().encode();
        assert!(matches!(
            GridAux::decode(&bytes[..bytes.len() - 1]),
            Err(AuxError::Length { .. })
        ));
    }

    #[test]
    fn view_mapping_matches_minigrid() {
        // Facing west (dir 2) from (1, 1): the view cell straight ahead of the agent, one row
        // up from it, is the world cell to the west.
        let a = sample();
        assert_eq!(a.view_to_world(3, 6), (1, 1));
        assert_eq!(a.view_to_world(3, 5), (0, 1));
        // Its right is north.
        assert_eq!(a.view_to_world(4, 6), (1, 0));
        assert!(a.is_exterior(0, 1) && a.is_exterior(-3, 2) && !a.is_exterior(2, 2));
    }
}
