//! The agent's egocentric view: which world cells it sees and how they are laid out.
//!
//! MiniGrid builds the view by slicing the world around the agent, rotating the slice so the
//! agent looks "up" (toward view row 0), and then running `Grid.process_vis`. Here the same
//! view is computed directly into fixed buffers without building any intermediate grid: view
//! cell `(vx, vy)` holds world cell `agent + f·(n−1−vy) + r·(vx − n/2)`, with `f` the facing
//! vector and `r` the vector to its right. Cells outside the world are grey walls, as
//! MiniGrid's `Grid.slice` makes them.

use crate::grid::{Color, Grid, Object};

/// MiniGrid's `DIR_TO_VEC`: 0 faces +x (east), 1 faces +y (south), 2 west, 3 north.
pub(crate) const DIR_TO_VEC: [(isize, isize); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];

/// The facing vector `f` and the right vector `r = (−f_y, f_x)` for direction `dir`.
#[inline]
pub(crate) fn basis(dir: u8) -> ((isize, isize), (isize, isize)) {
    let (fx, fy) = DIR_TO_VEC[dir as usize];
    ((fx, fy), (-fy, fx))
}

/// The world cell shown at view cell `(vx, vy)` of an `n × n` view, which may lie outside
/// the world.
#[inline]
pub(crate) fn view_to_world(
    agent: (usize, usize),
    dir: u8,
    n: usize,
    vx: usize,
    vy: usize,
) -> (isize, isize) {
    let ((fx, fy), (rx, ry)) = basis(dir);
    let ahead = (n - 1 - vy) as isize;
    let side = vx as isize - (n / 2) as isize;
    (
        agent.0 as isize + fx * ahead + rx * side,
        agent.1 as isize + fy * ahead + ry * side,
    )
}

/// Fills `cells` (indexed `vy * n + vx`) with the unrotated-into-view world cells, before any
/// visibility is applied.
pub(crate) fn fill_view(
    world: &Grid,
    agent: (usize, usize),
    dir: u8,
    n: usize,
    cells: &mut [Option<Object>],
) {
    let (w, h) = (world.width() as isize, world.height() as isize);
    for vy in 0..n {
        for vx in 0..n {
            let (x, y) = view_to_world(agent, dir, n, vx, vy);
            cells[vy * n + vx] = if 0 <= x && x < w && 0 <= y && y < h {
                world.get(x as usize, y as usize)
            } else {
                Some(Object::Wall(Color::Grey))
            };
        }
    }
}

/// MiniGrid's `Grid.process_vis` on an `n × n` view with the agent at `(n/2, n−1)`: light
/// spreads row by row away from the agent, sideways within a row and diagonally up, and stops
/// at cells that cannot be seen behind (walls, closed doors). Writes the mask into `vis`
/// (indexed `vy * n + vx`) and, as MiniGrid does, empties every cell that is not visible.
pub(crate) fn process_vis(cells: &mut [Option<Object>], n: usize, vis: &mut [bool]) {
    vis[..n * n].fill(false);
    vis[(n - 1) * n + n / 2] = true;
    let clear = |c: Option<Object>| c.is_none_or(Object::see_behind);
    for j in (0..n).rev() {
        let row = j * n;
        for i in 0..n - 1 {
            if !vis[row + i] || !clear(cells[row + i]) {
                continue;
            }
            vis[row + i + 1] = true;
            if j > 0 {
                vis[row - n + i + 1] = true;
                vis[row - n + i] = true;
            }
        }
        for i in (1..n).rev() {
            if !vis[row + i] || !clear(cells[row + i]) {
                continue;
            }
            vis[row + i - 1] = true;
            if j > 0 {
                vis[row - n + i - 1] = true;
                vis[row - n + i] = true;
            }
        }
    }
    for (c, &v) in cells.iter_mut().zip(vis.iter()).take(n * n) {
        if !v {
            *c = None;
        }
    }
}

/// The whole view as MiniGrid's `gen_obs_grid` returns it: cells after visibility, with the
/// carried object (or nothing) at the agent's own view cell `(n/2, n−1)`.
pub(crate) fn gen_view(
    world: &Grid,
    agent: (usize, usize),
    dir: u8,
    carrying: Option<Object>,
    n: usize,
    cells: &mut [Option<Object>],
    vis: &mut [bool],
) {
    fill_view(world, agent, dir, n, cells);
    process_vis(cells, n, vis);
    cells[(n - 1) * n + n / 2] = carrying;
}

/// MiniGrid's `Grid.encode(vis_mask)` of a view into `out`, in MiniGrid's `[x][y][c]` array
/// order: invisible cells are (0, 0, 0), empty visible cells (1, 0, 0).
pub(crate) fn encode_view(cells: &[Option<Object>], vis: &[bool], n: usize, out: &mut [u8]) {
    for vx in 0..n {
        for vy in 0..n {
            let k = vy * n + vx;
            let code = if vis[k] {
                cells[k].map_or(crate::grid::EMPTY_ENCODING, Object::encode)
            } else {
                [0, 0, 0]
            };
            let o = (vx * n + vy) * 3;
            out[o..o + 3].copy_from_slice(&code);
        }
    }
}

/// MiniGrid's highlight mask of `get_full_render`: the world cells the agent sees, indexed
/// `y * width + x`.
pub(crate) fn highlight_mask(
    world: &Grid,
    agent: (usize, usize),
    dir: u8,
    vis: &[bool],
    n: usize,
    out: &mut [bool],
) {
    let (w, h) = (world.width() as isize, world.height() as isize);
    out.fill(false);
    for vy in 0..n {
        for vx in 0..n {
            if !vis[vy * n + vx] {
                continue;
            }
            let (x, y) = view_to_world(agent, dir, n, vx, vy);
            if 0 <= x && x < w && 0 <= y && y < h {
                out[y as usize * w as usize + x as usize] = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::DoorState;

    #[test]
    fn agent_sits_at_bottom_centre_of_its_view() {
        for dir in 0..4 {
            assert_eq!(view_to_world((4, 5), dir, 7, 3, 6), (4, 5));
        }
        // Facing east (dir 0), straight ahead is +x and the right side is +y.
        assert_eq!(view_to_world((4, 5), 0, 7, 3, 5), (5, 5));
        assert_eq!(view_to_world((4, 5), 0, 7, 4, 6), (4, 6));
        // Facing north (dir 3), the right side is +x.
        assert_eq!(view_to_world((4, 5), 3, 7, 4, 6), (5, 5));
        assert_eq!(view_to_world((4, 5), 3, 7, 3, 0), (4, -1));
    }

    #[test]
    fn walls_and_closed_doors_block_light() {
        // A 3x3 view; the agent at (1, 2) faces a wall across the row above it.
        let n = 3;
        let wall = Some(Object::Wall(Color::Grey));
        let door = Some(Object::Door {
            color: Color::Yellow,
            state: DoorState::Closed,
        });
        let mut cells = vec![None, None, None, wall, door, wall, None, None, None];
        let mut vis = vec![false; 9];
        process_vis(&mut cells, n, &mut vis);
        // Bottom row and the blocking row are seen; nothing behind them is.
        assert_eq!(
            vis,
            [false, false, false, true, true, true, true, true, true]
        );
        assert_eq!(cells[..3], [None, None, None]);
        assert_eq!(cells[4], door);
    }
}
