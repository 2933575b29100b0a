//! How each object kind and the agent are drawn: MiniGrid's `WorldObj.render` shapes, one
//! function per kind taking the colour it is drawn in.
//!
//! Keeping kind and colour apart is deliberate: an augmentation that swaps sprites (draw the
//! agent as a key) or palettes only has to pick a different function or colour in
//! [`draw_object`] / [`draw_agent`], not touch the shapes.

use super::shapes::{circle, line, rect, rotated, triangle, Canvas};
use crate::grid::{DoorState, Object};

/// Black, MiniGrid's background and cut-out colour.
const BLACK: [u8; 3] = [0, 0, 0];
/// The grid lines on every tile's top and left edges.
const GRID_LINE: [u8; 3] = [100, 100, 100];
/// The agent triangle's colour.
pub const AGENT_RGB: [u8; 3] = [255, 0, 0];
/// Lava's background colour (not one of the six object colours).
pub const LAVA_RGB: [u8; 3] = [255, 128, 0];

/// `factor * c` per channel in f64, truncated when numpy stores it into the u8 image.
fn scaled(c: [u8; 3], factor: f64) -> [u8; 3] {
    c.map(|v| (factor * v as f64) as u8)
}

/// The grey lines along a tile's top and left edges, drawn under everything.
pub fn grid_lines(img: &mut Canvas) {
    img.fill(&rect(0.0, 0.031, 0.0, 1.0), GRID_LINE);
    img.fill(&rect(0.0, 1.0, 0.0, 0.031), GRID_LINE);
}

/// Draws `obj` in its MiniGrid colour.
pub fn draw_object(img: &mut Canvas, obj: Object) {
    let c = obj.color().rgb();
    match obj {
        Object::Wall(_) => wall(img, c),
        Object::Floor(_) => floor(img, c),
        Object::Door {
            state: DoorState::Open,
            ..
        } => door_open(img, c),
        Object::Door {
            state: DoorState::Closed,
            ..
        } => door_closed(img, c),
        Object::Door {
            state: DoorState::Locked,
            ..
        } => door_locked(img, c),
        Object::Key(_) => key(img, c),
        Object::Ball(_) => ball(img, c),
        Object::Box(_) => box_(img, c),
        Object::Goal => goal(img, c),
        Object::Lava => lava(img, LAVA_RGB),
    }
}

/// Draws the agent facing `dir` (0 right, 1 down, 2 left, 3 up) on top of the tile.
pub fn draw_agent(img: &mut Canvas, dir: u8) {
    agent(img, dir, AGENT_RGB);
}

/// A solid square.
pub fn wall(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.0, 1.0, 0.0, 1.0), c);
}

/// A half-bright square that leaves the grid lines visible.
pub fn floor(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.031, 1.0, 0.031, 1.0), scaled(c, 0.5));
}

/// An open door: a thin outlined slab on the tile's right edge.
pub fn door_open(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.88, 1.00, 0.00, 1.00), c);
    img.fill(&rect(0.92, 0.96, 0.04, 0.96), BLACK);
}

/// A closed door: a double frame and a round handle.
pub fn door_closed(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.00, 1.00, 0.00, 1.00), c);
    img.fill(&rect(0.04, 0.96, 0.04, 0.96), BLACK);
    img.fill(&rect(0.08, 0.92, 0.08, 0.92), c);
    img.fill(&rect(0.12, 0.88, 0.12, 0.88), BLACK);
    img.fill(&circle(0.75, 0.50, 0.08), c);
}

/// A locked door: a darkened panel with a key slot.
pub fn door_locked(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.00, 1.00, 0.00, 1.00), c);
    img.fill(&rect(0.06, 0.94, 0.06, 0.94), scaled(c, 0.45));
    img.fill(&rect(0.52, 0.75, 0.50, 0.56), c);
}

/// A key: shaft, two teeth and a ring.
pub fn key(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.50, 0.63, 0.31, 0.88), c);
    img.fill(&rect(0.38, 0.50, 0.59, 0.66), c);
    img.fill(&rect(0.38, 0.50, 0.81, 0.88), c);
    img.fill(&circle(0.56, 0.28, 0.190), c);
    img.fill(&circle(0.56, 0.28, 0.064), BLACK);
}

/// A ball: a disc.
pub fn ball(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&circle(0.5, 0.5, 0.31), c);
}

/// A box: an outlined square with a horizontal slit.
pub fn box_(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.12, 0.88, 0.12, 0.88), c);
    img.fill(&rect(0.18, 0.82, 0.18, 0.82), BLACK);
    img.fill(&rect(0.16, 0.84, 0.47, 0.53), c);
}

/// The goal: a solid square.
pub fn goal(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.0, 1.0, 0.0, 1.0), c);
}

/// Lava: a solid square with three black zigzag waves.
pub fn lava(img: &mut Canvas, c: [u8; 3]) {
    img.fill(&rect(0.0, 1.0, 0.0, 1.0), c);
    for i in 0..3 {
        let ylo = 0.3 + 0.2 * i as f64;
        let yhi = 0.4 + 0.2 * i as f64;
        img.fill(&line(0.1, ylo, 0.3, yhi, 0.03), BLACK);
        img.fill(&line(0.3, yhi, 0.5, ylo, 0.03), BLACK);
        img.fill(&line(0.5, ylo, 0.7, yhi, 0.03), BLACK);
        img.fill(&line(0.7, yhi, 0.9, ylo, 0.03), BLACK);
    }
}

/// The agent: a triangle pointing right, turned a quarter turn per `dir`.
pub fn agent(img: &mut Canvas, dir: u8, c: [u8; 3]) {
    let tri = triangle((0.12, 0.19), (0.87, 0.50), (0.12, 0.81));
    img.fill(&rotated(tri, 0.5, 0.5, dir), c);
}
