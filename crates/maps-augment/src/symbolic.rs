//! Transforms of MiniGrid symbolic observations (`[x][y][c]`, channels object, colour, state).

use maps_env::grid::code;
use maps_env::grid_aux::{AuxObs, GridAux};
use maps_replay::Rng;

use crate::sprites::Role;

/// The object code a role is shown with in symbolic observations.
fn role_code(r: Role) -> u8 {
    match r {
        Role::Agent => code::AGENT,
        Role::Key => code::KEY,
        Role::Door => code::DOOR,
    }
}

/// Colour index `c` becomes `perm[c]` on every cell that holds an object (walls, doors, keys,
/// goal …). Empty and unseen cells keep their fixed (code, 0, 0), and the agent (full views)
/// keeps its red, as it does in RGB frames.
pub fn permute_colors(perm: &[u8; 6], data: &mut [u8]) {
    for cell in data.chunks_exact_mut(3) {
        if cell[0] >= code::WALL && cell[0] != code::AGENT && cell[1] < 6 {
            cell[1] = perm[cell[1] as usize];
        }
    }
}

/// The world cell each observation cell shows, for views and full grids.
///
/// # Shapes
/// `shape = [d0, d1, 3]` of the observation; cell `(i, j)` is `data[(i * d1 + j) * 3..]`.
fn world_of(aux: &GridAux, i: usize, j: usize) -> (isize, isize) {
    match aux.obs {
        AuxObs::SymbolicView | AuxObs::RgbView => aux.view_to_world(i, j),
        AuxObs::SymbolicFull | AuxObs::RgbFull => (i as isize, j as isize),
    }
}

/// Walls on (or beyond) the world's outer ring take colour `color`.
pub fn exterior_color(aux: &GridAux, shape: [usize; 3], color: u8, data: &mut [u8]) {
    let [d0, d1, _] = shape;
    for i in 0..d0 {
        for j in 0..d1 {
            let o = (i * d1 + j) * 3;
            if data[o] == code::WALL {
                let (x, y) = world_of(aux, i, j);
                if aux.is_exterior(x, y) {
                    data[o + 1] = color;
                }
            }
        }
    }
}

/// Empty cells get a random colour code each (their object code stays "empty").
pub fn floor_noise(rng: &mut Rng, data: &mut [u8]) {
    for cell in data.chunks_exact_mut(3) {
        if cell[0] == code::EMPTY {
            cell[1] = rng.index(6) as u8;
        }
    }
}

/// Cells showing role `r` show role `perm(r)` instead (object code only; colour and state
/// channels stay, so a door's lock state is still observable).
pub fn swap_roles(perm: &[Role; 3], data: &mut [u8]) {
    let roles = [Role::Agent, Role::Key, Role::Door];
    for cell in data.chunks_exact_mut(3) {
        if let Some(k) = roles.iter().position(|&r| role_code(r) == cell[0]) {
            cell[0] = role_code(perm[k]);
        }
    }
}

/// Alternative object codes for key and door: set 1 shows the key as a ball and the door as
/// a box, set 2 the key as a box and the door as a ball (colour and state channels stay).
pub fn sprite_set(set: u8, data: &mut [u8]) {
    let (key, door) = if set == 1 {
        (code::BALL, code::BOX)
    } else {
        (code::BOX, code::BALL)
    };
    for cell in data.chunks_exact_mut(3) {
        if cell[0] == code::KEY {
            cell[0] = key;
        } else if cell[0] == code::DOOR {
            cell[0] = door;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_skips_empty_unseen_and_agent() {
        let mut perm = [0u8; 6];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = ((i + 1) % 6) as u8;
        }
        let mut d = vec![0, 0, 0, 1, 0, 0, 2, 5, 0, 4, 4, 2, 10, 0, 1, 8, 1, 0];
        permute_colors(&perm, &mut d);
        assert_eq!(
            d,
            vec![0, 0, 0, 1, 0, 0, 2, 0, 0, 4, 5, 2, 10, 0, 1, 8, 2, 0]
        );
    }

    #[test]
    fn role_swap_and_sprite_sets_change_codes_only() {
        let perm = [Role::Key, Role::Door, Role::Agent];
        let mut d = vec![5, 4, 0, 4, 4, 2, 2, 5, 0];
        swap_roles(&perm, &mut d);
        assert_eq!(d, vec![4, 4, 0, 10, 4, 2, 2, 5, 0]);
        let mut e = vec![5, 4, 0, 4, 4, 2];
        sprite_set(1, &mut e);
        assert_eq!(e, vec![6, 4, 0, 7, 4, 2]);
    }
}
