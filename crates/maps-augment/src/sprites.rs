//! Redrawing grid frames with changed sprites and colours: a tile painter over MiniGrid's
//! shapes (`maps_env::render`), and the alternative sprite sets of `sprite-set`.
//!
//! A frame is described cell by cell as [`TileSpec`]s (what is drawn under and over, in which
//! colour, highlighted or not). [`Painter`] draws a spec the way MiniGrid's `render_tile`
//! does — grid lines, object, agent, highlight, 3× supersampling averaged down with numpy's
//! truncations — so the specs of an unchanged world reproduce the environment's own frame
//! byte for byte (tested), and augmentations only edit specs. Tiles are cached by spec.

use std::collections::HashMap;

use maps_env::grid::{Color, DoorState, Object};
use maps_env::grid_aux::{AuxObs, GridAux};
use maps_env::render::shapes::{circle, line, rect, rotated, triangle, Canvas};
use maps_env::render::sprites;
use maps_env::render::tile::{finish_tile, SUBDIVS};

/// How many alternative sprite sets `sprite-set` knows.
pub const ALT_SETS: u8 = 2;

/// A shape a tile layer draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Glyph {
    Wall,
    Floor,
    Door(DoorState),
    Key,
    Ball,
    Box,
    Goal,
    Lava,
    /// MiniGrid's agent triangle facing `dir`.
    Agent(u8),
    /// Alternative sprite set `set` (1-based): the agent facing `dir`.
    AltAgent {
        set: u8,
        dir: u8,
    },
    AltKey {
        set: u8,
    },
    AltDoor {
        set: u8,
        state: DoorState,
    },
    AltGoal {
        set: u8,
    },
}

/// What a glyph stands for in the task, for `sprite-swap`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    Agent,
    Key,
    Door,
}

/// One drawn layer: a glyph in a colour. `color` is the object colour it was drawn in (for
/// palette permutations); the agent and lava have none.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layer {
    pub glyph: Glyph,
    pub color: Option<Color>,
    pub rgb: [u8; 3],
}

impl Layer {
    /// The layer MiniGrid draws for `obj`.
    pub fn of_object(obj: Object) -> Layer {
        let glyph = match obj {
            Object::Wall(_) => Glyph::Wall,
            Object::Floor(_) => Glyph::Floor,
            Object::Door { state, .. } => Glyph::Door(state),
            Object::Key(_) => Glyph::Key,
            Object::Ball(_) => Glyph::Ball,
            Object::Box(_) => Glyph::Box,
            Object::Goal => Glyph::Goal,
            Object::Lava => Glyph::Lava,
        };
        if obj == Object::Lava {
            return Layer {
                glyph,
                color: None,
                rgb: sprites::LAVA_RGB,
            };
        }
        Layer {
            glyph,
            color: Some(obj.color()),
            rgb: obj.color().rgb(),
        }
    }

    /// MiniGrid's agent facing `dir`.
    pub fn agent(dir: u8) -> Layer {
        Layer {
            glyph: Glyph::Agent(dir),
            color: None,
            rgb: sprites::AGENT_RGB,
        }
    }

    /// The same layer in another object colour (the agent and lava keep theirs).
    pub fn recolored(self, c: Color) -> Layer {
        match self.color {
            Some(_) => Layer {
                color: Some(c),
                rgb: c.rgb(),
                ..self
            },
            None => self,
        }
    }

    /// The task role of this layer, if it plays one `sprite-swap` permutes.
    pub fn role(self) -> Option<Role> {
        match self.glyph {
            Glyph::Agent(_) | Glyph::AltAgent { .. } => Some(Role::Agent),
            Glyph::Key | Glyph::AltKey { .. } => Some(Role::Key),
            Glyph::Door(_) | Glyph::AltDoor { .. } => Some(Role::Door),
            _ => None,
        }
    }
}

/// Everything one tile shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct TileSpec {
    /// The cell's object.
    pub base: Option<Layer>,
    /// Drawn over the object (the agent).
    pub top: Option<Layer>,
    pub highlight: bool,
}

/// A frame as tiles: `width × height` specs, row-major `y * width + x`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameSpec {
    pub width: usize,
    pub height: usize,
    pub tile_size: usize,
    pub tiles: Vec<TileSpec>,
    /// Which world cell each tile shows, `None` for view cells outside the world.
    pub world: Vec<Option<(usize, usize)>>,
}

impl FrameSpec {
    /// The frame an RGB grid world showed at this step, from its record: the full grid
    /// (MacroGrid) or the agent's view. `None` for symbolic observations.
    pub fn of_aux(aux: &GridAux) -> Option<FrameSpec> {
        match aux.obs {
            AuxObs::RgbFull => {
                let (w, h) = (aux.grid.width(), aux.grid.height());
                let mut tiles = Vec::with_capacity(w * h);
                let mut world = Vec::with_capacity(w * h);
                for y in 0..h {
                    for x in 0..w {
                        let top = ((x, y) == aux.agent_pos).then(|| Layer::agent(aux.agent_dir));
                        let highlight = aux.highlight.as_ref().is_some_and(|m| m[y * w + x]);
                        tiles.push(TileSpec {
                            base: aux.grid.get(x, y).map(Layer::of_object),
                            top,
                            highlight,
                        });
                        world.push(Some((x, y)));
                    }
                }
                Some(FrameSpec {
                    width: w,
                    height: h,
                    tile_size: aux.tile_size,
                    tiles,
                    world,
                })
            }
            AuxObs::RgbView => {
                let n = aux.view_size;
                let g = aux.view_grid();
                let (w, h) = (aux.grid.width() as isize, aux.grid.height() as isize);
                let mut tiles = Vec::with_capacity(n * n);
                let mut world = Vec::with_capacity(n * n);
                for vy in 0..n {
                    for vx in 0..n {
                        // MiniGrid draws the agent in its view facing up (direction 3).
                        let top = (vx == n / 2 && vy == n - 1).then(|| Layer::agent(3));
                        let highlight = aux.view_visible[vy * n + vx];
                        tiles.push(TileSpec {
                            base: g.get(vx, vy).map(Layer::of_object),
                            top,
                            highlight,
                        });
                        let (x, y) = aux.view_to_world(vx, vy);
                        world.push(
                            (0 <= x && x < w && 0 <= y && y < h)
                                .then_some((x as usize, y as usize)),
                        );
                    }
                }
                Some(FrameSpec {
                    width: n,
                    height: n,
                    tile_size: aux.tile_size,
                    tiles,
                    world,
                })
            }
            AuxObs::SymbolicView | AuxObs::SymbolicFull => None,
        }
    }

    /// Bytes of the rendered frame.
    pub fn frame_len(&self) -> usize {
        self.width * self.height * self.tile_size * self.tile_size * 3
    }
}

/// A fast hasher for tile keys (FxHash's multiply-rotate; keys are small and not adversarial).
#[derive(Debug, Default, Clone, Copy)]
pub struct TileHasher(u64);

impl std::hash::Hasher for TileHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u8(&mut self, i: u8) {
        self.write_u64(u64::from(i));
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
}

type TileCache = HashMap<(TileSpec, usize), Box<[u8]>, std::hash::BuildHasherDefault<TileHasher>>;

/// Draws [`FrameSpec`]s, caching each distinct tile.
#[derive(Debug, Default)]
pub struct Painter {
    cache: TileCache,
}

impl Painter {
    pub fn new() -> Self {
        Painter::default()
    }

    /// Renders `spec` into `out` (row-major HWC, [`FrameSpec::frame_len`] bytes).
    ///
    /// # Shapes
    /// `out`: `[height · tile, width · tile, 3]`.
    pub fn paint(&mut self, spec: &FrameSpec, out: &mut [u8]) {
        let t = spec.tile_size;
        assert_eq!(
            out.len(),
            spec.frame_len(),
            "frame buffer does not match the frame spec"
        );
        let row = t * 3;
        let stride = spec.width * row;
        for y in 0..spec.height {
            for x in 0..spec.width {
                let ts = spec.tiles[y * spec.width + x];
                let tile = self
                    .cache
                    .entry((ts, t))
                    .or_insert_with(|| draw_tile(&ts, t));
                let origin = y * t * stride + x * row;
                for r in 0..t {
                    out[origin + r * stride..origin + r * stride + row]
                        .copy_from_slice(&tile[r * row..(r + 1) * row]);
                }
            }
        }
    }
}

/// One tile as MiniGrid's `render_tile` draws it.
fn draw_tile(spec: &TileSpec, tile_size: usize) -> Box<[u8]> {
    let mut img = Canvas::new(tile_size * SUBDIVS);
    sprites::grid_lines(&mut img);
    for layer in [spec.base, spec.top].into_iter().flatten() {
        draw_glyph(&mut img, layer.glyph, layer.rgb);
    }
    let mut out = vec![0u8; tile_size * tile_size * 3].into_boxed_slice();
    finish_tile(&mut img, spec.highlight, tile_size, &mut out);
    out
}

const BLACK: [u8; 3] = [0, 0, 0];

fn draw_glyph(img: &mut Canvas, glyph: Glyph, c: [u8; 3]) {
    match glyph {
        Glyph::Wall => sprites::wall(img, c),
        Glyph::Floor => sprites::floor(img, c),
        Glyph::Door(DoorState::Open) => sprites::door_open(img, c),
        Glyph::Door(DoorState::Closed) => sprites::door_closed(img, c),
        Glyph::Door(DoorState::Locked) => sprites::door_locked(img, c),
        Glyph::Key => sprites::key(img, c),
        Glyph::Ball => sprites::ball(img, c),
        Glyph::Box => sprites::box_(img, c),
        Glyph::Goal => sprites::goal(img, c),
        Glyph::Lava => sprites::lava(img, c),
        Glyph::Agent(dir) => sprites::agent(img, dir, c),
        Glyph::AltAgent { set, dir } => alt_agent(img, set, dir, c),
        Glyph::AltKey { set } => alt_key(img, set, c),
        Glyph::AltDoor { set, state } => alt_door(img, set, state, c),
        Glyph::AltGoal { set } => alt_goal(img, set, c),
    }
}

/// Set 1 draws a disc with a black eye toward its heading; set 2 a chevron (an arrowhead with a
/// notch). Both keep the direction visible, as the triangle does.
fn alt_agent(img: &mut Canvas, set: u8, dir: u8, c: [u8; 3]) {
    if set == 1 {
        img.fill(&circle(0.5, 0.5, 0.34), c);
        // Drawn facing right, turned like the triangle.
        img.fill(&rotated(circle(0.72, 0.5, 0.09), 0.5, 0.5, dir), BLACK);
    } else {
        img.fill(
            &rotated(
                triangle((0.15, 0.15), (0.88, 0.5), (0.15, 0.85)),
                0.5,
                0.5,
                dir,
            ),
            c,
        );
        img.fill(
            &rotated(
                triangle((0.15, 0.3), (0.45, 0.5), (0.15, 0.7)),
                0.5,
                0.5,
                dir,
            ),
            BLACK,
        );
    }
}

/// Set 1: a diamond with a hole; set 2: a plus sign.
fn alt_key(img: &mut Canvas, set: u8, c: [u8; 3]) {
    if set == 1 {
        img.fill(&triangle((0.5, 0.15), (0.85, 0.5), (0.15, 0.5)), c);
        img.fill(&triangle((0.15, 0.5), (0.85, 0.5), (0.5, 0.85)), c);
        img.fill(&circle(0.5, 0.5, 0.1), BLACK);
    } else {
        img.fill(&rect(0.42, 0.58, 0.15, 0.85), c);
        img.fill(&rect(0.15, 0.85, 0.42, 0.58), c);
    }
}

/// Set 1: a door as a framed panel with a cross when locked, a bare frame when closed and a
/// corner when open. Set 2: vertical bars (locked), horizontal bars (closed), a bottom sill
/// (open).
fn alt_door(img: &mut Canvas, set: u8, state: DoorState, c: [u8; 3]) {
    if set == 1 {
        match state {
            DoorState::Locked => {
                img.fill(&rect(0.05, 0.95, 0.05, 0.95), c);
                img.fill(&rect(0.15, 0.85, 0.15, 0.85), BLACK);
                img.fill(&line(0.2, 0.2, 0.8, 0.8, 0.07), c);
                img.fill(&line(0.8, 0.2, 0.2, 0.8, 0.07), c);
            }
            DoorState::Closed => {
                img.fill(&rect(0.05, 0.95, 0.05, 0.95), c);
                img.fill(&rect(0.15, 0.85, 0.15, 0.85), BLACK);
            }
            DoorState::Open => {
                img.fill(&rect(0.05, 0.95, 0.80, 0.95), c);
                img.fill(&rect(0.05, 0.20, 0.05, 0.95), c);
            }
        }
    } else {
        match state {
            DoorState::Locked => {
                for i in 0..4 {
                    let x = 0.12 + 0.22 * i as f64;
                    img.fill(&rect(x, x + 0.1, 0.05, 0.95), c);
                }
            }
            DoorState::Closed => {
                for i in 0..4 {
                    let y = 0.12 + 0.22 * i as f64;
                    img.fill(&rect(0.05, 0.95, y, y + 0.1), c);
                }
            }
            DoorState::Open => img.fill(&rect(0.05, 0.95, 0.85, 0.95), c),
        }
    }
}

/// Set 1: a ring; set 2: a six-pointed star.
fn alt_goal(img: &mut Canvas, set: u8, c: [u8; 3]) {
    if set == 1 {
        img.fill(&circle(0.5, 0.5, 0.42), c);
        img.fill(&circle(0.5, 0.5, 0.25), BLACK);
        img.fill(&circle(0.5, 0.5, 0.12), c);
    } else {
        img.fill(&triangle((0.5, 0.08), (0.88, 0.72), (0.12, 0.72)), c);
        img.fill(&triangle((0.5, 0.92), (0.12, 0.28), (0.88, 0.28)), c);
    }
}

/// The sprite-set substitution: agent, key, door and goal glyphs drawn from set `set`.
pub fn alt_glyph(glyph: Glyph, set: u8) -> Glyph {
    match glyph {
        Glyph::Agent(dir) => Glyph::AltAgent { set, dir },
        Glyph::Key => Glyph::AltKey { set },
        Glyph::Door(state) => Glyph::AltDoor { set, state },
        Glyph::Goal => Glyph::AltGoal { set },
        g => g,
    }
}
