//! Edits of a grid RGB frame's [`FrameSpec`] (palette, exterior walls, sprite roles, sprite
//! set) and the pixel noise on empty cells. Redrawing the edited spec gives the augmented frame.

use maps_env::grid::Color;
use maps_env::grid_aux::GridAux;
use maps_replay::Rng;

use crate::sprites::{alt_glyph, FrameSpec, Layer, Role};

/// Every object colour `c` becomes `perm[c]` (the agent and lava keep theirs).
pub fn permute_colors(spec: &mut FrameSpec, perm: &[u8; 6]) {
    let map = |l: Layer| match l.color {
        Some(c) => l.recolored(Color::from_index(perm[c.index() as usize]).unwrap_or(c)),
        None => l,
    };
    for t in &mut spec.tiles {
        t.base = t.base.map(map);
        t.top = t.top.map(map);
    }
}

/// Walls on (or beyond) the outer ring take colour `color`.
pub fn exterior_color(spec: &mut FrameSpec, aux: &GridAux, color: Color) {
    for (t, world) in spec.tiles.iter_mut().zip(&spec.world) {
        let outside = match *world {
            Some((x, y)) => aux.is_exterior(x as isize, y as isize),
            None => true,
        };
        if let Some(base) = t
            .base
            .filter(|b| outside && b.glyph == crate::sprites::Glyph::Wall)
        {
            t.base = Some(base.recolored(color));
        }
    }
}

/// Draws each role's sprite where role `perm⁻¹` stood: the cell of role `r` shows the sprite
/// of role `perm[r]` (roles ordered agent, key, door). Mechanics are untouched; only the
/// drawing moves. A role not on screen (a carried key) lends MiniGrid's default look.
pub fn swap_roles(spec: &mut FrameSpec, perm: &[Role; 3]) {
    let roles = [Role::Agent, Role::Key, Role::Door];
    let idx = |r: Role| roles.iter().position(|&x| x == r).unwrap_or(0);
    // The look of each role as drawn now.
    let mut look: [Option<Layer>; 3] = [None; 3];
    for t in &spec.tiles {
        for l in [t.base, t.top].into_iter().flatten() {
            if let Some(r) = l.role() {
                look[idx(r)].get_or_insert(l);
            }
        }
    }
    let default = |r: Role| match r {
        Role::Agent => Layer::agent(0),
        Role::Key => Layer::of_object(maps_env::Object::Key(Color::Yellow)),
        Role::Door => Layer::of_object(maps_env::Object::Door {
            color: Color::Yellow,
            state: maps_env::DoorState::Locked,
        }),
    };
    let look = |r: Role| look[idx(r)].unwrap_or_else(|| default(r));
    for t in &mut spec.tiles {
        let base_role = t.base.and_then(Layer::role);
        let top_role = t.top.and_then(Layer::role);
        if base_role.is_none() && top_role.is_none() {
            continue;
        }
        let mut base = if base_role.is_some() { None } else { t.base };
        let mut top = None;
        // Objects first, then the agent, whose sprite wins a shared cell as MiniGrid draws the
        // agent over its cell.
        for r in [base_role, top_role].into_iter().flatten() {
            let s = look(perm[idx(r)]);
            if s.role() == Some(Role::Agent) {
                top = Some(s);
            } else {
                base = Some(s);
            }
        }
        t.base = base;
        t.top = top;
    }
}

/// Draws agent, key, door and goal with alternative sprite set `set`.
pub fn sprite_set(spec: &mut FrameSpec, set: u8) {
    let alt = |l: Layer| Layer {
        glyph: alt_glyph(l.glyph, set),
        ..l
    };
    for t in &mut spec.tiles {
        t.base = t.base.map(alt);
        t.top = t.top.map(alt);
    }
}

/// Adds `U{0..=amplitude}` to every channel of every pixel of the empty cells.
///
/// # Shapes
/// `frame`: `[height · tile, width · tile, 3]` as painted from `spec`.
pub fn floor_noise(spec: &FrameSpec, amplitude: u8, rng: &mut Rng, frame: &mut [u8]) {
    if amplitude == 0 {
        return;
    }
    let t = spec.tile_size;
    let stride = spec.width * t * 3;
    let span = u32::from(amplitude) + 1;
    for y in 0..spec.height {
        for x in 0..spec.width {
            let ts = &spec.tiles[y * spec.width + x];
            if ts.base.is_some() || ts.top.is_some() {
                continue;
            }
            for r in 0..t {
                let o = (y * t + r) * stride + x * t * 3;
                // One 64-bit draw gives eight bytes of noise, each `(byte · span) >> 8`, which
                // is uniform on 0..=amplitude to within 1/256.
                for chunk in frame[o..o + t * 3].chunks_mut(8) {
                    let mut bits = rng.next_u64();
                    for v in chunk {
                        *v = v.saturating_add(((bits as u8 as u32 * span) >> 8) as u8);
                        bits >>= 8;
                    }
                }
            }
        }
    }
}
