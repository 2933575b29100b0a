//! RGB rendering of a [`Grid`], byte-identical to MiniGrid 3.2's `Grid.render`.
//!
//! A frame is a mosaic of tiles. Each tile depends only on (the cell's object, the agent's
//! direction if it stands there, whether the cell is highlighted, the tile size), exactly the
//! key of MiniGrid's tile cache, so [`Renderer`] draws each distinct tile once and afterwards
//! only copies rows: rendering is a few hundred `memcpy`s per frame.
//!
//! The drawing itself is split by concern: [`shapes`] holds MiniGrid's point tests with their
//! float32/float64 roundings, [`sprites`] how each object kind is drawn, [`tile`] the
//! supersampling, highlight and downsampling.

pub mod shapes;
pub mod sprites;
pub mod tile;

use crate::grid::{Color, DoorState, Grid, Object};
use crate::observation::{ObsKind, Observation};

/// Where the agent stands and which way it faces, for drawing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AgentPose {
    pub x: usize,
    pub y: usize,
    /// MiniGrid's direction: 0 right, 1 down, 2 left, 3 up.
    pub dir: u8,
}

/// Distinct cell contents: empty, then wall, floor, door (× 3 states), key, ball, box per
/// colour, then goal and lava.
const OBJECT_SLOTS: usize = 1 + 6 + 6 + 18 + 6 + 6 + 6 + 1 + 1;
/// No agent, or the agent facing one of 4 directions.
const AGENT_SLOTS: usize = 5;
/// Tiles per tile size: every (object, agent, highlight) combination.
const TILE_SLOTS: usize = OBJECT_SLOTS * AGENT_SLOTS * 2;

/// A dense index for a cell's content; equal indices ⇔ equal MiniGrid encodings.
fn object_slot(obj: Option<Object>) -> usize {
    let c = |c: Color| c.index() as usize;
    match obj {
        None => 0,
        Some(Object::Wall(k)) => 1 + c(k),
        Some(Object::Floor(k)) => 7 + c(k),
        Some(Object::Door { color, state }) => {
            let s = match state {
                DoorState::Open => 0,
                DoorState::Closed => 1,
                DoorState::Locked => 2,
            };
            13 + c(color) * 3 + s
        }
        Some(Object::Key(k)) => 31 + c(k),
        Some(Object::Ball(k)) => 37 + c(k),
        Some(Object::Box(k)) => 43 + c(k),
        Some(Object::Goal) => 49,
        Some(Object::Lava) => 50,
    }
}

/// Every tile of one tile size drawn so far.
#[derive(Debug)]
struct TileCache {
    tile_size: usize,
    /// Byte offset of each slot's tile in `pixels`, indexed by
    /// `(object_slot * AGENT_SLOTS + agent) * 2 + highlight`; `None` until drawn.
    offsets: Vec<Option<usize>>,
    /// The drawn tiles back to back, in the order they were first needed (so memory grows
    /// with the tiles actually used, not with all 510 combinations).
    pixels: Vec<u8>,
}

/// Draws grids to RGB frames, caching tiles across calls. One renderer per thread.
#[derive(Debug, Default)]
pub struct Renderer {
    caches: Vec<TileCache>,
    /// Per cell, the offset of its tile in the cache; reused so rendering allocates nothing.
    cell_tiles: Vec<usize>,
}

impl Renderer {
    /// A renderer with an empty tile cache.
    pub fn new() -> Self {
        Renderer {
            caches: Vec::new(),
            cell_tiles: Vec::new(),
        }
    }

    /// Like MiniGrid's `Grid.render(tile_size, agent_pos, agent_dir, highlight_mask)`.
    ///
    /// `highlight`, when given, has one flag per cell indexed `y * width + x`.
    ///
    /// # Shapes
    /// Returns an [`ObsKind::Rgb`] observation of shape
    /// `[height * tile_size, width * tile_size, 3]`.
    pub fn render(
        &mut self,
        grid: &Grid,
        agent: Option<AgentPose>,
        highlight: Option<&[bool]>,
        tile_size: usize,
    ) -> Observation {
        let shape = [grid.height() * tile_size, grid.width() * tile_size, 3];
        let mut data = vec![0u8; shape[0] * shape[1] * 3];
        self.render_into(grid, agent, highlight, tile_size, &mut data);
        Observation::new(ObsKind::Rgb, shape, data)
    }

    /// [`Renderer::render`] into a caller's buffer of `height * tile_size * width * tile_size
    /// * 3` bytes (row-major HWC). Allocates nothing once every tile it needs is cached.
    ///
    /// An agent outside the grid is not drawn, as in MiniGrid.
    ///
    /// # Panics
    /// If `out` or `highlight` has the wrong length, `tile_size` is 0 or `agent.dir > 3`.
    pub fn render_into(
        &mut self,
        grid: &Grid,
        agent: Option<AgentPose>,
        highlight: Option<&[bool]>,
        tile_size: usize,
        out: &mut [u8],
    ) {
        let (w, h, t) = (grid.width(), grid.height(), tile_size);
        assert!(t > 0, "tile size must be positive");
        assert_eq!(
            out.len(),
            h * t * w * t * 3,
            "output buffer does not match a {w}×{h} grid at tile size {t}"
        );
        if let Some(mask) = highlight {
            assert_eq!(
                mask.len(),
                w * h,
                "highlight mask needs one flag per cell ({w}×{h})"
            );
        }
        if let Some(a) = agent {
            assert!(a.dir < 4, "agent direction {} is not in 0..4", a.dir);
        }

        // Pass 1: find (drawing if needed) every cell's tile.
        let ci = self.cache_index(t);
        let cache = &mut self.caches[ci];
        self.cell_tiles.resize(w * h, 0);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let hl = match highlight {
                    Some(m) => m[i],
                    None => false,
                };
                self.cell_tiles[i] = cache.tile_offset(grid.get(x, y), None, hl);
            }
        }
        if let Some(a) = agent.filter(|a| a.x < w && a.y < h) {
            let i = a.y * w + a.x;
            let hl = highlight.is_some_and(|m| m[i]);
            self.cell_tiles[i] = cache.tile_offset(grid.get(a.x, a.y), Some(a.dir), hl);
        }

        // Pass 2: copy rows. A constant row length lets the compiler inline each copy instead of
        // calling memcpy, which is most of the time at small tiles.
        let (pixels, cells) = (&cache.pixels[..], &self.cell_tiles[..]);
        match t {
            8 => blit::<24>(pixels, cells, w, t, out),
            16 => blit::<48>(pixels, cells, w, t, out),
            32 => blit::<96>(pixels, cells, w, t, out),
            _ => blit_any(pixels, cells, w, t, out),
        }
    }

    /// Index of the cache for `tile_size`, created on first use.
    fn cache_index(&mut self, tile_size: usize) -> usize {
        match self.caches.iter().position(|c| c.tile_size == tile_size) {
            Some(i) => i,
            None => {
                self.caches.push(TileCache {
                    tile_size,
                    offsets: vec![None; TILE_SLOTS],
                    pixels: Vec::new(),
                });
                self.caches.len() - 1
            }
        }
    }
}

/// Pastes tiles whose rows are `ROW` bytes (`tile_size * 3`) into the frame.
fn blit<const ROW: usize>(pixels: &[u8], cells: &[usize], w: usize, t: usize, out: &mut [u8]) {
    debug_assert_eq!(ROW, t * 3);
    for (k, frame_row) in out.chunks_exact_mut(w * ROW).enumerate() {
        let (y, r) = (k / t, k % t);
        let row_cells = &cells[y * w..(y + 1) * w];
        for (dst, &off) in frame_row.chunks_exact_mut(ROW).zip(row_cells) {
            let src: &[u8; ROW] = pixels[off + r * ROW..off + (r + 1) * ROW]
                .try_into()
                .unwrap();
            dst.copy_from_slice(src);
        }
    }
}

/// [`blit`] for any tile size.
fn blit_any(pixels: &[u8], cells: &[usize], w: usize, t: usize, out: &mut [u8]) {
    let row = t * 3;
    for (k, frame_row) in out.chunks_exact_mut(w * row).enumerate() {
        let (y, r) = (k / t, k % t);
        let row_cells = &cells[y * w..(y + 1) * w];
        for (dst, &off) in frame_row.chunks_exact_mut(row).zip(row_cells) {
            dst.copy_from_slice(&pixels[off + r * row..off + (r + 1) * row]);
        }
    }
}

impl TileCache {
    /// Offset in `pixels` of the tile for this cell, drawn now if it was never drawn before.
    #[inline]
    fn tile_offset(&mut self, obj: Option<Object>, dir: Option<u8>, highlight: bool) -> usize {
        let agent = dir.map_or(0, |d| 1 + d as usize);
        let slot = (object_slot(obj) * AGENT_SLOTS + agent) * 2 + highlight as usize;
        if let Some(off) = self.offsets[slot] {
            return off;
        }
        let bytes = self.tile_size * self.tile_size * 3;
        let off = self.pixels.len();
        self.pixels.resize(off + bytes, 0);
        tile::draw_tile(obj, dir, highlight, self.tile_size, &mut self.pixels[off..]);
        self.offsets[slot] = Some(off);
        off
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_slots_are_distinct_and_dense() {
        let mut objs = vec![None];
        for c in Color::ALL {
            objs.push(Some(Object::Wall(c)));
            objs.push(Some(Object::Floor(c)));
            for state in [DoorState::Open, DoorState::Closed, DoorState::Locked] {
                objs.push(Some(Object::Door { color: c, state }));
            }
            objs.push(Some(Object::Key(c)));
            objs.push(Some(Object::Ball(c)));
            objs.push(Some(Object::Box(c)));
        }
        objs.push(Some(Object::Goal));
        objs.push(Some(Object::Lava));
        let mut slots: Vec<usize> = objs.iter().map(|&o| object_slot(o)).collect();
        slots.sort_unstable();
        assert_eq!(slots, (0..OBJECT_SLOTS).collect::<Vec<_>>());
    }

    #[test]
    fn frame_has_grid_shape_and_cached_tiles_repeat() {
        let mut grid = Grid::new(3, 2);
        grid.set(1, 0, Some(Object::Wall(Color::Grey)));
        let mut r = Renderer::new();
        let agent = Some(AgentPose { x: 2, y: 1, dir: 3 });
        let a = r.render(&grid, agent, None, 5);
        assert_eq!(a.shape, [10, 15, 3]);
        assert_eq!(a.kind, ObsKind::Rgb);
        // The wall tile's centre is grey; a second render (from the cache) is identical.
        assert_eq!(a.at(2, 7, 0), 100);
        assert_eq!(r.render(&grid, agent, None, 5), a);
    }
}
