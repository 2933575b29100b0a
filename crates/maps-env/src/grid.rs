//! The grid-world data model shared by the DoorKey task, its views and its renderer.
//!
//! Codes follow MiniGrid's `OBJECT_TO_IDX`, `COLOR_TO_IDX` and `STATE_TO_IDX` tables exactly,
//! because the symbolic observation is these codes.

/// Object colours, in MiniGrid's index order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Color {
    Red = 0,
    Green = 1,
    Blue = 2,
    Purple = 3,
    Yellow = 4,
    Grey = 5,
}

impl Color {
    /// Every colour in index order.
    pub const ALL: [Color; 6] = [
        Color::Red,
        Color::Green,
        Color::Blue,
        Color::Purple,
        Color::Yellow,
        Color::Grey,
    ];

    /// MiniGrid's colour index.
    pub fn index(self) -> u8 {
        self as u8
    }

    /// The colour with MiniGrid index `i`, if any.
    pub fn from_index(i: u8) -> Option<Color> {
        Color::ALL.get(i as usize).copied()
    }

    /// MiniGrid's RGB value for this colour.
    pub fn rgb(self) -> [u8; 3] {
        match self {
            Color::Red => [255, 0, 0],
            Color::Green => [0, 255, 0],
            Color::Blue => [0, 0, 255],
            Color::Purple => [112, 39, 195],
            Color::Yellow => [255, 255, 0],
            Color::Grey => [100, 100, 100],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Color::Red => "red",
            Color::Green => "green",
            Color::Blue => "blue",
            Color::Purple => "purple",
            Color::Yellow => "yellow",
            Color::Grey => "grey",
        }
    }
}

/// A door's state, with MiniGrid's state codes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DoorState {
    Open = 0,
    Closed = 1,
    Locked = 2,
}

/// MiniGrid object type codes (`OBJECT_TO_IDX`).
pub mod code {
    pub const UNSEEN: u8 = 0;
    pub const EMPTY: u8 = 1;
    pub const WALL: u8 = 2;
    pub const FLOOR: u8 = 3;
    pub const DOOR: u8 = 4;
    pub const KEY: u8 = 5;
    pub const BALL: u8 = 6;
    pub const BOX: u8 = 7;
    pub const GOAL: u8 = 8;
    pub const LAVA: u8 = 9;
    pub const AGENT: u8 = 10;
}

/// Something that occupies a grid cell. An empty cell is `None` in a [`Grid`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Object {
    Wall(Color),
    Floor(Color),
    Door {
        color: Color,
        state: DoorState,
    },
    Key(Color),
    Ball(Color),
    Box(Color),
    /// MiniGrid's goal is always green.
    Goal,
    /// MiniGrid's lava is always red.
    Lava,
}

impl Object {
    /// The (object, colour, state) triple of MiniGrid's `WorldObj.encode()`.
    pub fn encode(self) -> [u8; 3] {
        match self {
            Object::Wall(c) => [code::WALL, c.index(), 0],
            Object::Floor(c) => [code::FLOOR, c.index(), 0],
            Object::Door { color, state } => [code::DOOR, color.index(), state as u8],
            Object::Key(c) => [code::KEY, c.index(), 0],
            Object::Ball(c) => [code::BALL, c.index(), 0],
            Object::Box(c) => [code::BOX, c.index(), 0],
            Object::Goal => [code::GOAL, Color::Green.index(), 0],
            Object::Lava => [code::LAVA, Color::Red.index(), 0],
        }
    }

    /// The object's colour.
    pub fn color(self) -> Color {
        match self {
            Object::Wall(c)
            | Object::Floor(c)
            | Object::Key(c)
            | Object::Ball(c)
            | Object::Box(c) => c,
            Object::Door { color, .. } => color,
            Object::Goal => Color::Green,
            Object::Lava => Color::Red,
        }
    }

    /// Whether the agent may walk onto this object's cell (MiniGrid's `can_overlap`).
    pub fn can_overlap(self) -> bool {
        match self {
            Object::Floor(_) | Object::Goal | Object::Lava => true,
            Object::Door { state, .. } => state == DoorState::Open,
            Object::Wall(_) | Object::Key(_) | Object::Ball(_) | Object::Box(_) => false,
        }
    }

    /// Whether the agent may pick this object up (MiniGrid's `can_pickup`).
    pub fn can_pickup(self) -> bool {
        matches!(self, Object::Key(_) | Object::Ball(_) | Object::Box(_))
    }

    /// Whether light passes through this object (MiniGrid's `see_behind`).
    pub fn see_behind(self) -> bool {
        match self {
            Object::Wall(_) => false,
            Object::Door { state, .. } => state == DoorState::Open,
            _ => true,
        }
    }
}

/// The symbolic code of an empty cell (`None`): MiniGrid encodes it as (empty, red, 0).
pub const EMPTY_ENCODING: [u8; 3] = [code::EMPTY, 0, 0];

/// A `width × height` grid of cells, indexed `(x, y)` with x the column and y the row,
/// origin top-left, as in MiniGrid.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Grid {
    width: usize,
    height: usize,
    /// Row-major: cell (x, y) is at `y * width + x`, as MiniGrid stores it.
    cells: Vec<Option<Object>>,
}

impl Grid {
    /// An empty grid.
    pub fn new(width: usize, height: usize) -> Self {
        Grid {
            width,
            height,
            cells: vec![None; width * height],
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The object at (x, y). Panics outside the grid.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> Option<Object> {
        assert!(
            x < self.width && y < self.height,
            "cell ({x}, {y}) is outside the grid"
        );
        self.cells[y * self.width + x]
    }

    /// Puts `obj` at (x, y). Panics outside the grid.
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, obj: Option<Object>) {
        assert!(
            x < self.width && y < self.height,
            "cell ({x}, {y}) is outside the grid"
        );
        self.cells[y * self.width + x] = obj;
    }

    /// A horizontal line of walls of `length` cells starting at (x, y).
    pub fn horz_wall(&mut self, x: usize, y: usize, length: usize, obj: Object) {
        for i in 0..length {
            self.set(x + i, y, Some(obj));
        }
    }

    /// A vertical line of walls of `length` cells starting at (x, y).
    pub fn vert_wall(&mut self, x: usize, y: usize, length: usize, obj: Object) {
        for j in 0..length {
            self.set(x, y + j, Some(obj));
        }
    }

    /// Walls around the border of the rectangle with top-left (x, y) and size w × h.
    pub fn wall_rect(&mut self, x: usize, y: usize, w: usize, h: usize, obj: Object) {
        self.horz_wall(x, y, w, obj);
        self.horz_wall(x, y + h - 1, w, obj);
        self.vert_wall(x, y, h, obj);
        self.vert_wall(x + w - 1, y, h, obj);
    }

    /// The symbolic encoding of cell (x, y).
    #[inline]
    pub fn encode_cell(&self, x: usize, y: usize) -> [u8; 3] {
        self.get(x, y).map_or(EMPTY_ENCODING, Object::encode)
    }
}
