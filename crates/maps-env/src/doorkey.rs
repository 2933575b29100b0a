//! MiniGrid DoorKey, native: the same layouts for the same seed, the same dynamics and the same
//! observations as Farama `minigrid` 3.2.0's `MiniGrid-DoorKey-{5x5,6x6,8x8,16x16}-v0`.
//!
//! The agent must pick up the yellow key, unlock the yellow door in the wall that splits the
//! room, and walk onto the green goal in the bottom-right corner. Reward on success is
//! `1 − 0.9 · step_count / max_steps`, else 0; the episode is truncated at `max_steps`.
//!
//! Equality with Python is checked by `tests/differential.rs` against dumps of the real
//! package (`python/minigrid_dump.py`).

mod view;

use maps_error::{Diagnostic, ExitClass};

use crate::env::{Action, Env, EnvError, Step};
use crate::grid::{code, Color, DoorState, Grid, Object};
use crate::grid_aux::{AuxObs, GridAux};
use crate::observation::{ObsKind, Observation};
use crate::render::{AgentPose, Renderer};
use crate::rng::NpRandom;
use crate::space::{ActionSpace, ObservationSpace};

/// MiniGrid's action set (`minigrid.core.actions.Actions`).
pub mod action {
    use crate::env::Action;
    /// Turn left (counter-clockwise).
    pub const LEFT: Action = 0;
    /// Turn right (clockwise).
    pub const RIGHT: Action = 1;
    /// Move one cell forward if the cell can be entered.
    pub const FORWARD: Action = 2;
    /// Pick up the object in front, if nothing is carried.
    pub const PICKUP: Action = 3;
    /// Drop the carried object onto the empty cell in front.
    pub const DROP: Action = 4;
    /// Toggle the object in front (open, close or unlock a door).
    pub const TOGGLE: Action = 5;
    /// Does nothing (still counts as a step).
    pub const DONE: Action = 6;
    /// Number of actions.
    pub const COUNT: usize = 7;
}

/// Which observation a [`DoorKey`] returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GridObs {
    /// MiniGrid's own observation: the agent's `view × view × 3` symbolic view, `[x][y][c]`.
    Symbolic,
    /// `FullyObsWrapper`: the whole grid, `width × height × 3`, `[x][y][c]`, with the agent's
    /// cell encoded as (agent = 10, red = 0, direction).
    Full,
    /// `RGBImgObsWrapper`: the whole grid rendered, `(height·tile) × (width·tile) × 3`, with
    /// the agent's field of view highlighted when [`DoorKeyConfig::highlight`] is on.
    Rgb,
    /// `RGBImgPartialObsWrapper`: the agent's view rendered, `(view·tile)² × 3`, always with
    /// the visible cells highlighted (MiniGrid's agent-POV render ignores `highlight`).
    RgbPartial,
}

/// How to build a [`DoorKey`]. Defaults are MiniGrid's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DoorKeyConfig {
    /// Width and height of the square world, walls included (5, 6, 8, 16 are registered).
    pub size: usize,
    pub obs: GridObs,
    /// Steps before truncation; `None` means MiniGrid's default `10 · size²`.
    pub max_steps: Option<usize>,
    /// Pixels per cell for the RGB observations and [`Env::render`] (8 in MiniGrid's wrappers).
    pub tile_size: usize,
    /// Highlight the agent's field of view in full-grid renders (MiniGrid default: on).
    pub highlight: bool,
    /// Side of the agent's square view, odd and at least 3 (MiniGrid default: 7).
    pub agent_view_size: usize,
}

impl DoorKeyConfig {
    /// MiniGrid's defaults for a `size × size` world with the given observation.
    pub fn new(size: usize, obs: GridObs) -> Self {
        DoorKeyConfig {
            size,
            obs,
            max_steps: None,
            tile_size: 8,
            highlight: true,
            agent_view_size: 7,
        }
    }

    /// Checks what MiniGrid asserts (or would fail on) for these values.
    pub fn validate(&self) -> Result<(), DoorKeyConfigError> {
        if self.size < 5 {
            return Err(DoorKeyConfigError::SizeTooSmall { size: self.size });
        }
        if self.agent_view_size < 3 || self.agent_view_size.is_multiple_of(2) {
            return Err(DoorKeyConfigError::BadViewSize {
                size: self.agent_view_size,
            });
        }
        if self.max_steps == Some(0) {
            return Err(DoorKeyConfigError::ZeroMaxSteps);
        }
        if self.tile_size == 0 {
            return Err(DoorKeyConfigError::ZeroTileSize);
        }
        Ok(())
    }

    /// The step limit in force: `max_steps` or `10 · size²`.
    pub fn resolved_max_steps(&self) -> usize {
        self.max_steps.unwrap_or(10 * self.size * self.size)
    }
}

/// A [`DoorKeyConfig`] that MiniGrid would not accept.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum DoorKeyConfigError {
    #[error("DoorKey size {size} is too small")]
    SizeTooSmall { size: usize },
    #[error("agent view size {size} is not allowed")]
    BadViewSize { size: usize },
    #[error("max_steps is 0")]
    ZeroMaxSteps,
    #[error("tile size is 0")]
    ZeroTileSize,
}

/// Every configuration error is the caller's to fix (exit code 2).
impl Diagnostic for DoorKeyConfigError {
    fn hint(&self) -> Option<String> {
        Some(
            match self {
                DoorKeyConfigError::SizeTooSmall { .. } => {
                    "the room needs a splitting wall between two free columns; use size >= 5 \
                     (5, 6, 8 and 16 are registered)"
                }
                DoorKeyConfigError::BadViewSize { .. } => {
                    "MiniGrid needs an odd view size of at least 3 (default 7)"
                }
                DoorKeyConfigError::ZeroMaxSteps => {
                    "leave it unset for MiniGrid's 10 * size^2, or give a positive limit"
                }
                DoorKeyConfigError::ZeroTileSize => "MiniGrid's wrappers use 8 pixels per cell",
            }
            .into(),
        )
    }

    fn exit_class(&self) -> ExitClass {
        ExitClass::Usage
    }
}

/// The DoorKey world. See the module docs.
pub struct DoorKey {
    config: DoorKeyConfig,
    id: String,
    max_steps: usize,
    rng: NpRandom,
    grid: Grid,
    agent_pos: (usize, usize),
    agent_dir: u8,
    carrying: Option<Object>,
    step_count: usize,
    has_reset: bool,
    /// Scratch for the agent view, `view²` cells indexed `vy * view + vx`, reused every step.
    view_cells: Vec<Option<Object>>,
    view_vis: Vec<bool>,
    /// Scratch for the full-grid highlight mask, `size²` cells indexed `y * size + x`.
    highlight_buf: Vec<bool>,
    renderer: Renderer,
}

impl std::fmt::Debug for DoorKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DoorKey")
            .field("id", &self.id)
            .field("config", &self.config)
            .field("agent_pos", &self.agent_pos)
            .field("agent_dir", &self.agent_dir)
            .field("carrying", &self.carrying)
            .field("step_count", &self.step_count)
            .finish_non_exhaustive()
    }
}

impl DoorKey {
    /// A DoorKey world whose random stream is Gymnasium's `np_random(seed)`: the first
    /// `reset(None)` gives the layout Python's `env.reset(seed=seed)` gives.
    ///
    /// # Panics
    /// When the config is invalid; call [`DoorKeyConfig::validate`] first for a typed error.
    pub fn new(config: DoorKeyConfig, seed: u64) -> Self {
        if let Err(e) = config.validate() {
            panic!("invalid DoorKey config: {e}");
        }
        let n = config.agent_view_size;
        DoorKey {
            id: format!("MiniGrid-DoorKey-{0}x{0}-v0", config.size),
            max_steps: config.resolved_max_steps(),
            rng: NpRandom::from_seed(seed),
            grid: Grid::new(config.size, config.size),
            agent_pos: (0, 0),
            agent_dir: 0,
            carrying: None,
            step_count: 0,
            has_reset: false,
            view_cells: vec![None; n * n],
            view_vis: vec![false; n * n],
            highlight_buf: vec![false; config.size * config.size],
            renderer: Renderer::new(),
            config,
        }
    }

    /// Replaces the id reported by [`Env::id`] (the registry's name for this variant).
    pub fn with_id(mut self, id: impl Into<String>) -> Self {
        self.id = id.into();
        self
    }

    pub fn config(&self) -> &DoorKeyConfig {
        &self.config
    }

    /// The world (the agent is not in it; see [`DoorKey::agent_pos`]).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The agent's cell `(x, y)`.
    pub fn agent_pos(&self) -> (usize, usize) {
        self.agent_pos
    }

    /// 0 east (+x), 1 south (+y), 2 west, 3 north.
    pub fn agent_dir(&self) -> u8 {
        self.agent_dir
    }

    pub fn carrying(&self) -> Option<Object> {
        self.carrying
    }

    /// Steps taken in the current episode.
    pub fn step_count(&self) -> usize {
        self.step_count
    }

    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Width (= height) of the world.
    pub fn size(&self) -> usize {
        self.config.size
    }

    /// Generates a new layout, drawing from the generator in exactly MiniGrid's order
    /// (`DoorKeyEnv._gen_grid` with `place_agent` and `place_obj`).
    fn gen_grid(&mut self) {
        let (w, h) = (self.config.size, self.config.size);
        let wall = Object::Wall(Color::Grey);
        let mut grid = Grid::new(w, h);
        grid.wall_rect(0, 0, w, h, wall);
        grid.set(w - 2, h - 2, Some(Object::Goal));

        // integers(2, 3) on 5x5 has a span of one and draws nothing.
        let split = self.rng.integers(2, w as i64 - 2) as usize;
        grid.vert_wall(split, 0, h, wall);

        // place_agent: the agent is at (-1, -1) while its own cell is sampled, so only
        // occupied cells are rejected; then the direction is drawn.
        let agent = Self::sample_free(&mut self.rng, &grid, split, h, None);
        let dir = self.rng.integers(0, 4) as u8;

        let door_y = self.rng.integers(1, h as i64 - 2) as usize;
        grid.set(
            split,
            door_y,
            Some(Object::Door {
                color: Color::Yellow,
                state: DoorState::Locked,
            }),
        );

        let key = Self::sample_free(&mut self.rng, &grid, split, h, Some(agent));
        grid.set(key.0, key.1, Some(Object::Key(Color::Yellow)));

        self.grid = grid;
        self.agent_pos = agent;
        self.agent_dir = dir;
    }

    /// MiniGrid's `place_obj` rejection sampling over the rectangle `[0, w) × [0, h)`: draw x
    /// then y, reject occupied cells and the agent's cell.
    fn sample_free(
        rng: &mut NpRandom,
        grid: &Grid,
        w: usize,
        h: usize,
        agent: Option<(usize, usize)>,
    ) -> (usize, usize) {
        let (w, h) = (w.min(grid.width()), h.min(grid.height()));
        loop {
            let x = rng.integers(0, w as i64) as usize;
            let y = rng.integers(0, h as i64) as usize;
            if grid.get(x, y).is_some() || agent == Some((x, y)) {
                continue;
            }
            return (x, y);
        }
    }

    /// The cell in front of the agent.
    fn front_pos(&self) -> (usize, usize) {
        let (dx, dy) = view::DIR_TO_VEC[self.agent_dir as usize];
        // The agent never stands on the outer wall, so its front cell is inside the world.
        (
            (self.agent_pos.0 as isize + dx) as usize,
            (self.agent_pos.1 as isize + dy) as usize,
        )
    }

    fn reward(&self) -> f64 {
        // Python: 1 - 0.9 * (self.step_count / self.max_steps), with true division of ints.
        1.0 - 0.9 * (self.step_count as f64 / self.max_steps as f64)
    }

    /// Recomputes the agent view into the scratch buffers.
    fn update_view(&mut self) {
        view::gen_view(
            &self.grid,
            self.agent_pos,
            self.agent_dir,
            self.carrying,
            self.config.agent_view_size,
            &mut self.view_cells,
            &mut self.view_vis,
        );
    }

    /// The agent's symbolic view (MiniGrid's `obs["image"]`), `[x][y][c]`.
    ///
    /// # Shapes
    /// `[view, view, 3]`.
    pub fn symbolic_obs(&mut self) -> Observation {
        self.update_view();
        let n = self.config.agent_view_size;
        let mut data = vec![0u8; n * n * 3];
        view::encode_view(&self.view_cells, &self.view_vis, n, &mut data);
        Observation {
            kind: ObsKind::Symbolic,
            shape: [n, n, 3],
            data,
        }
    }

    /// `FullyObsWrapper`'s observation: the grid encoding with the agent's cell replaced by
    /// (agent, red, direction).
    ///
    /// # Shapes
    /// `[width, height, 3]`, `[x][y][c]`.
    pub fn full_obs(&self) -> Observation {
        let (w, h) = (self.grid.width(), self.grid.height());
        let mut data = vec![0u8; w * h * 3];
        for x in 0..w {
            for y in 0..h {
                let o = (x * h + y) * 3;
                data[o..o + 3].copy_from_slice(&self.grid.encode_cell(x, y));
            }
        }
        let (ax, ay) = self.agent_pos;
        let o = (ax * h + ay) * 3;
        data[o..o + 3].copy_from_slice(&[code::AGENT, Color::Red.index(), self.agent_dir]);
        Observation {
            kind: ObsKind::Symbolic,
            shape: [w, h, 3],
            data,
        }
    }

    /// The world cells the agent sees, indexed `y * width + x` (MiniGrid's `get_full_render`
    /// highlight mask).
    pub fn highlight_mask(&self) -> Vec<bool> {
        let n = self.config.agent_view_size;
        let mut cells = vec![None; n * n];
        let mut vis = vec![false; n * n];
        view::gen_view(
            &self.grid,
            self.agent_pos,
            self.agent_dir,
            self.carrying,
            n,
            &mut cells,
            &mut vis,
        );
        let mut mask = vec![false; self.grid.width() * self.grid.height()];
        view::highlight_mask(
            &self.grid,
            self.agent_pos,
            self.agent_dir,
            &vis,
            n,
            &mut mask,
        );
        mask
    }

    /// The agent's view as a grid (MiniGrid's `gen_obs_grid`): rotated so the agent looks
    /// toward row 0, invisible cells emptied, the carried object at the agent's view cell
    /// `(view/2, view−1)`; and its visibility mask, indexed `y * view + x`.
    pub fn view_grid(&self) -> (Grid, Vec<bool>) {
        let n = self.config.agent_view_size;
        let mut cells = vec![None; n * n];
        let mut vis = vec![false; n * n];
        view::gen_view(
            &self.grid,
            self.agent_pos,
            self.agent_dir,
            self.carrying,
            n,
            &mut cells,
            &mut vis,
        );
        let mut grid = Grid::new(n, n);
        for y in 0..n {
            for x in 0..n {
                grid.set(x, y, cells[y * n + x]);
            }
        }
        (grid, vis)
    }

    /// The record of the world's current state that augmentations redraw observations from
    /// (see [`crate::grid_aux`]).
    pub fn grid_aux(&self) -> GridAux {
        let cfg = &self.config;
        let obs = match cfg.obs {
            GridObs::Symbolic => AuxObs::SymbolicView,
            GridObs::Full => AuxObs::SymbolicFull,
            GridObs::Rgb => AuxObs::RgbFull,
            GridObs::RgbPartial => AuxObs::RgbView,
        };
        let (_, view_visible) = self.view_grid();
        let highlight = (cfg.obs == GridObs::Rgb && cfg.highlight).then(|| self.highlight_mask());
        GridAux {
            obs,
            tile_size: cfg.tile_size,
            view_size: cfg.agent_view_size,
            grid: self.grid.clone(),
            agent_pos: self.agent_pos,
            agent_dir: self.agent_dir,
            carrying: self.carrying,
            view_visible,
            highlight,
        }
    }

    /// The whole grid rendered like `get_frame(highlight, tile_size)`.
    ///
    /// # Shapes
    /// `[height · tile, width · tile, 3]`.
    pub fn render_full(&mut self, highlight: bool, tile_size: usize) -> Observation {
        let pose = AgentPose {
            x: self.agent_pos.0,
            y: self.agent_pos.1,
            dir: self.agent_dir,
        };
        if !highlight {
            return self
                .renderer
                .render(&self.grid, Some(pose), None, tile_size);
        }
        self.update_view();
        view::highlight_mask(
            &self.grid,
            self.agent_pos,
            self.agent_dir,
            &self.view_vis,
            self.config.agent_view_size,
            &mut self.highlight_buf,
        );
        self.renderer
            .render(&self.grid, Some(pose), Some(&self.highlight_buf), tile_size)
    }

    /// The agent's view rendered like `get_frame(tile_size=…, agent_pov=True)`: the view grid
    /// with the agent drawn facing up at its view cell and the visible cells highlighted.
    ///
    /// # Shapes
    /// `[view · tile, view · tile, 3]`.
    pub fn render_partial(&mut self, tile_size: usize) -> Observation {
        let n = self.config.agent_view_size;
        let (grid, vis) = self.view_grid();
        let pose = AgentPose {
            x: n / 2,
            y: n - 1,
            dir: 3,
        };
        self.renderer
            .render(&grid, Some(pose), Some(&vis), tile_size)
    }

    /// The observation the config asks for.
    fn observe(&mut self) -> Observation {
        match self.config.obs {
            GridObs::Symbolic => self.symbolic_obs(),
            GridObs::Full => self.full_obs(),
            GridObs::Rgb => self.render_full(self.config.highlight, self.config.tile_size),
            GridObs::RgbPartial => self.render_partial(self.config.tile_size),
        }
    }

    /// The grid as text, exactly like MiniGrid's `pprint_grid` (`str(env.unwrapped)`): two
    /// characters per cell (object letter, colour initial), the agent as `>>`, `VV`, `<<` or
    /// `^^`, an open door as `__`, a locked one as `L` + colour.
    pub fn ascii(&self) -> String {
        let (w, h) = (self.grid.width(), self.grid.height());
        let mut out = String::with_capacity((2 * w + 1) * h);
        for y in 0..h {
            for x in 0..w {
                if (x, y) == self.agent_pos {
                    let c = [">>", "VV", "<<", "^^"][self.agent_dir as usize];
                    out.push_str(c);
                    continue;
                }
                let Some(obj) = self.grid.get(x, y) else {
                    out.push_str("  ");
                    continue;
                };
                let initial = obj.color().name()[..1].to_ascii_uppercase();
                let letter = match obj {
                    Object::Door {
                        state: DoorState::Open,
                        ..
                    } => {
                        out.push_str("__");
                        continue;
                    }
                    Object::Door {
                        state: DoorState::Locked,
                        ..
                    } => "L",
                    Object::Door {
                        state: DoorState::Closed,
                        ..
                    } => "D",
                    Object::Wall(_) => "W",
                    Object::Floor(_) => "F",
                    Object::Key(_) => "K",
                    Object::Ball(_) => "A",
                    Object::Box(_) => "B",
                    Object::Goal => "G",
                    Object::Lava => "V",
                };
                out.push_str(letter);
                out.push_str(&initial);
            }
            if y + 1 < h {
                out.push('\n');
            }
        }
        out
    }

    /// Applies MiniGrid's `toggle` to the object at `pos`.
    fn toggle(&mut self, pos: (usize, usize), obj: Object) {
        match obj {
            // A locked door opens (unlocked and open at once) only for a key of its colour;
            // the key stays in hand.
            Object::Door {
                color,
                state: DoorState::Locked,
            } if self.carrying == Some(Object::Key(color)) => {
                self.grid.set(
                    pos.0,
                    pos.1,
                    Some(Object::Door {
                        color,
                        state: DoorState::Open,
                    }),
                );
            }
            Object::Door {
                state: DoorState::Locked,
                ..
            } => {}
            Object::Door { color, state } => {
                let state = if state == DoorState::Open {
                    DoorState::Closed
                } else {
                    DoorState::Open
                };
                self.grid
                    .set(pos.0, pos.1, Some(Object::Door { color, state }));
            }
            // A box is replaced by its contents; the grid model's boxes are always empty.
            Object::Box(_) => self.grid.set(pos.0, pos.1, None),
            _ => {}
        }
    }
}

impl Env for DoorKey {
    fn id(&self) -> &str {
        &self.id
    }

    fn observation_space(&self) -> ObservationSpace {
        let (s, n, t) = (
            self.config.size,
            self.config.agent_view_size,
            self.config.tile_size,
        );
        let (kind, shape) = match self.config.obs {
            GridObs::Symbolic => (ObsKind::Symbolic, [n, n, 3]),
            GridObs::Full => (ObsKind::Symbolic, [s, s, 3]),
            GridObs::Rgb => (ObsKind::Rgb, [s * t, s * t, 3]),
            GridObs::RgbPartial => (ObsKind::Rgb, [n * t, n * t, 3]),
        };
        ObservationSpace {
            kind,
            shape,
            high: 255,
        }
    }

    fn action_space(&self) -> ActionSpace {
        ActionSpace { n: action::COUNT }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Observation, EnvError> {
        if let Some(seed) = seed {
            self.rng = NpRandom::from_seed(seed);
        }
        self.gen_grid();
        self.carrying = None;
        self.step_count = 0;
        self.has_reset = true;
        Ok(self.observe())
    }

    fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        if !self.has_reset {
            return Err(EnvError::NotReset);
        }
        if action >= action::COUNT {
            return Err(EnvError::InvalidAction {
                action,
                n: action::COUNT,
            });
        }
        self.step_count += 1;
        let mut reward = 0.0;
        let mut terminated = false;
        let fwd = self.front_pos();
        let fwd_cell = self.grid.get(fwd.0, fwd.1);
        match action {
            action::LEFT => self.agent_dir = (self.agent_dir + 3) % 4,
            action::RIGHT => self.agent_dir = (self.agent_dir + 1) % 4,
            action::FORWARD => {
                if fwd_cell.is_none_or(Object::can_overlap) {
                    self.agent_pos = fwd;
                }
                match fwd_cell {
                    Some(Object::Goal) => {
                        terminated = true;
                        reward = self.reward();
                    }
                    Some(Object::Lava) => terminated = true,
                    _ => {}
                }
            }
            action::PICKUP => {
                if let Some(obj) = fwd_cell {
                    if obj.can_pickup() && self.carrying.is_none() {
                        self.carrying = Some(obj);
                        self.grid.set(fwd.0, fwd.1, None);
                    }
                }
            }
            action::DROP if fwd_cell.is_none() && self.carrying.is_some() => {
                self.grid.set(fwd.0, fwd.1, self.carrying.take());
            }
            action::TOGGLE => {
                if let Some(obj) = fwd_cell {
                    self.toggle(fwd, obj);
                }
            }
            _ => {} // DONE
        }
        let truncated = self.step_count >= self.max_steps;
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated,
        })
    }

    fn render(&mut self) -> Option<Observation> {
        Some(self.render_full(self.config.highlight, self.config.tile_size))
    }

    fn render_text(&self) -> Option<String> {
        Some(self.ascii())
    }

    /// The grid record augmentations redraw observations from ([`DoorKey::grid_aux`]).
    fn aux(&self) -> Option<Vec<u8>> {
        Some(self.grid_aux().encode())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(size: usize, seed: u64) -> DoorKey {
        DoorKey::new(DoorKeyConfig::new(size, GridObs::Symbolic), seed)
    }

    #[test]
    fn first_layouts_match_python() {
        // python3 -c "
        // import gymnasium as gym, minigrid
        // for s in (5, 8):
        //     e = gym.make(f'MiniGrid-DoorKey-{s}x{s}-v0'); e.reset(seed=0); print(repr(e.unwrapped.pprint_grid()))"
        let mut e = env(5, 0);
        e.reset(None).unwrap();
        assert_eq!(e.ascii(), PY_5X5_SEED0);
        let mut e = env(8, 0);
        e.reset(Some(0)).unwrap();
        assert_eq!(e.ascii(), PY_8X8_SEED0);
    }

    const PY_5X5_SEED0: &str = "WGWGWGWGWG\nWG  LY  WG\nWGKYWG  WG\nWG<<WGGGWG\nWGWGWGWGWG";
    const PY_8X8_SEED0: &str = "WGWGWGWGWGWGWGWG\nWG        WG  WG\nWG        LY  WG\nWG        WG  WG\nWG    VV  WG  WG\nWG      KYWG  WG\nWG        WGGGWG\nWGWGWGWGWGWGWGWG";

    #[test]
    fn step_before_reset_and_bad_actions_are_errors() {
        let mut e = env(5, 1);
        assert_eq!(e.step(0), Err(EnvError::NotReset));
        e.reset(None).unwrap();
        assert_eq!(e.step(7), Err(EnvError::InvalidAction { action: 7, n: 7 }));
        assert_eq!(e.step_count(), 0);
    }

    #[test]
    fn truncates_at_max_steps_and_counts_every_action() {
        let mut cfg = DoorKeyConfig::new(5, GridObs::Symbolic);
        cfg.max_steps = Some(3);
        let mut e = DoorKey::new(cfg, 3);
        e.reset(None).unwrap();
        assert!(!e.step(action::DONE).unwrap().truncated);
        assert!(!e.step(action::LEFT).unwrap().truncated);
        let s = e.step(action::DONE).unwrap();
        assert!(s.truncated && !s.terminated);
        assert_eq!(e.step_count(), 3);
    }

    /// A 5x5 world with the agent at (1, 2) facing east toward (2, 2).
    fn staged(front: Option<Object>, carrying: Option<Object>) -> DoorKey {
        let mut e = env(5, 0);
        e.reset(None).unwrap();
        let mut g = Grid::new(5, 5);
        g.wall_rect(0, 0, 5, 5, Object::Wall(Color::Grey));
        g.set(3, 3, Some(Object::Goal));
        g.set(2, 2, front);
        e.grid = g;
        e.agent_pos = (1, 2);
        e.agent_dir = 0;
        e.carrying = carrying;
        e
    }

    fn door(state: DoorState) -> Option<Object> {
        Some(Object::Door {
            color: Color::Yellow,
            state,
        })
    }

    #[test]
    fn locked_door_opens_only_with_its_key() {
        let mut e = staged(door(DoorState::Locked), None);
        e.step(action::TOGGLE).unwrap();
        assert_eq!(e.grid().get(2, 2), door(DoorState::Locked));
        e.carrying = Some(Object::Key(Color::Blue));
        e.step(action::TOGGLE).unwrap();
        assert_eq!(e.grid().get(2, 2), door(DoorState::Locked));
        e.carrying = Some(Object::Key(Color::Yellow));
        e.step(action::TOGGLE).unwrap();
        assert_eq!(e.grid().get(2, 2), door(DoorState::Open));
        assert_eq!(
            e.carrying(),
            Some(Object::Key(Color::Yellow)),
            "the key is kept"
        );
        // An unlocked door now toggles between closed and open, and only open lets through.
        e.step(action::TOGGLE).unwrap();
        assert_eq!(e.grid().get(2, 2), door(DoorState::Closed));
        e.step(action::FORWARD).unwrap();
        assert_eq!(e.agent_pos(), (1, 2));
        e.step(action::TOGGLE).unwrap();
        e.step(action::FORWARD).unwrap();
        assert_eq!(e.agent_pos(), (2, 2));
    }

    #[test]
    fn pickup_and_drop_need_free_hands_and_an_empty_cell() {
        let mut e = staged(
            Some(Object::Key(Color::Yellow)),
            Some(Object::Ball(Color::Red)),
        );
        e.step(action::PICKUP).unwrap();
        assert_eq!(
            e.grid().get(2, 2),
            Some(Object::Key(Color::Yellow)),
            "hands are full"
        );
        e.step(action::DROP).unwrap();
        assert_eq!(
            e.carrying(),
            Some(Object::Ball(Color::Red)),
            "cannot drop onto the key"
        );
        e.carrying = None;
        e.step(action::PICKUP).unwrap();
        assert_eq!(
            (e.carrying(), e.grid().get(2, 2)),
            (Some(Object::Key(Color::Yellow)), None)
        );
        e.step(action::DROP).unwrap();
        assert_eq!(
            (e.carrying(), e.grid().get(2, 2)),
            (None, Some(Object::Key(Color::Yellow)))
        );
    }

    #[test]
    fn goal_terminates_with_the_step_discounted_reward() {
        let mut e = staged(None, None);
        e.agent_pos = (3, 2);
        e.agent_dir = 1;
        e.step_count = 9;
        let s = e.step(action::FORWARD).unwrap();
        assert!(s.terminated && !s.truncated);
        assert_eq!(s.reward, 1.0 - 0.9 * (10.0 / 250.0));
        assert_eq!(e.agent_pos(), (3, 3), "the agent stands on the goal");
    }

    #[test]
    fn the_agent_sees_what_it_carries_at_its_own_view_cell() {
        let mut e = staged(None, Some(Object::Key(Color::Yellow)));
        let obs = e.symbolic_obs();
        assert_eq!(
            [obs.at(3, 6, 0), obs.at(3, 6, 1), obs.at(3, 6, 2)],
            [5, 4, 0]
        );
        // Facing east from (1, 2): straight ahead (view column 3) the wall at x = 4 is seen,
        // the cells beyond it are not.
        assert_eq!(obs.at(3, 3, 0), 2);
        assert_eq!([obs.at(3, 2, 0), obs.at(3, 0, 0)], [0, 0]);
        let (grid, vis) = e.view_grid();
        assert_eq!(grid.get(3, 6), Some(Object::Key(Color::Yellow)));
        assert!(vis[6 * 7 + 3] && !vis[2 * 7 + 3]);
    }

    #[test]
    fn construction_seed_equals_an_explicit_reset_seed() {
        let mut a = env(8, 12345);
        let mut b = env(8, 999);
        assert_eq!(a.reset(None), b.reset(Some(12345)));
        assert_eq!(a.ascii(), b.ascii());
        // Unseeded resets continue the same stream on both.
        assert_eq!(a.reset(None), b.reset(None));
        assert_eq!(a.ascii(), b.ascii());
    }

    #[test]
    fn config_validation_names_the_problem() {
        let mut c = DoorKeyConfig::new(4, GridObs::Symbolic);
        assert_eq!(
            c.validate(),
            Err(DoorKeyConfigError::SizeTooSmall { size: 4 })
        );
        c.size = 5;
        c.agent_view_size = 6;
        assert_eq!(
            c.validate(),
            Err(DoorKeyConfigError::BadViewSize { size: 6 })
        );
        c.agent_view_size = 7;
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.resolved_max_steps(), 250);
    }
}
