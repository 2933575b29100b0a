//! Observations as pictures, for figures: any observation drawn as RGB
//! (symbolic views with MiniGrid's sprites, [`display`]), where two observations differ
//! ([`difference`] of two pictures' pixels, [`cell_difference`] of two symbolic views' cells),
//! and nearest-neighbour upscaling. Pure: callers write the PNGs.

use maps_env::grid::code;
use maps_env::grid_aux::decode_object;
use maps_env::{Color, Object, ObsKind, Observation};

use crate::sprites::{FrameSpec, Layer, Painter, TileSpec};

/// Pixels per cell of a symbolic view drawn by [`display`] (and by [`cell_difference`]).
pub const CELL: usize = 8;

/// An observation as an RGB picture: RGB unchanged, grayscale repeated into three channels,
/// symbolic views drawn with MiniGrid's sprites at [`CELL`] pixels a cell (the observing agent
/// at the view's bottom centre facing up, seen cells highlighted, unseen ones dark; an empty
/// cell given a colour code by `floor-noise` is drawn as floor of that colour). A symbolic
/// observation of other than MiniGrid's three codes a cell is drawn cell by cell too, each
/// cell gray as its first code.
pub fn display(obs: &Observation, painter: &mut Painter) -> Observation {
    match obs.kind {
        ObsKind::Rgb => obs.clone(),
        ObsKind::Gray => Observation::new(
            ObsKind::Rgb,
            [obs.shape[0], obs.shape[1], 3],
            obs.data.iter().flat_map(|&v| [v, v, v]).collect(),
        ),
        ObsKind::Symbolic if obs.shape[2] != 3 => cell_picture(obs, |cell| {
            let v = cell[0];
            [v, v, v]
        }),
        ObsKind::Symbolic => {
            let [w, h, _] = obs.shape;
            let mut tiles = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    let i = (x * h + y) * 3;
                    let e = [obs.data[i], obs.data[i + 1], obs.data[i + 2]];
                    let base = match e[0] {
                        code::EMPTY if e[1] != 0 => {
                            Color::from_index(e[1]).map(|c| Layer::of_object(Object::Floor(c)))
                        }
                        code::AGENT => None,
                        _ => decode_object(e).ok().flatten().map(Layer::of_object),
                    };
                    let observer = w == h && x == w / 2 && y == h - 1;
                    let top = if e[0] == code::AGENT {
                        Some(Layer::agent(e[2] & 3))
                    } else {
                        observer.then(|| Layer::agent(3))
                    };
                    tiles.push(TileSpec {
                        base,
                        top,
                        highlight: e[0] != code::UNSEEN,
                    });
                }
            }
            let spec = FrameSpec {
                width: w,
                height: h,
                tile_size: CELL,
                tiles,
                world: vec![None; w * h],
            };
            let mut data = vec![0u8; spec.frame_len()];
            painter.paint(&spec, &mut data);
            Observation::new(ObsKind::Rgb, [h * CELL, w * CELL, 3], data)
        }
    }
}

/// Where two symbolic views of one shape differ, as a picture of their cells ([`CELL`] pixels
/// each, like [`display`]): black where all of a cell's codes agree, red in proportion to how
/// many differ.
///
/// # Panics
/// When the two views have other shapes.
pub fn cell_difference(a: &Observation, b: &Observation) -> Observation {
    assert_eq!(a.shape, b.shape, "views of one shape");
    let codes = a.shape[2];
    let mut i = 0;
    cell_picture(a, |cell| {
        let other = &b.data[i..i + codes];
        i += codes;
        let differ = cell.iter().zip(other).filter(|(p, q)| p != q).count();
        let of = |full: usize| (full * differ / codes.max(1)) as u8;
        [of(255), of(60), of(60)]
    })
}

/// A symbolic observation `[w, h, codes]` (column-major) as an RGB picture of [`CELL`] ×
/// [`CELL`] blocks, each cell the colour `color` gives its codes. Cells are visited column by
/// column, in the order of the observation's bytes.
fn cell_picture(obs: &Observation, mut color: impl FnMut(&[u8]) -> [u8; 3]) -> Observation {
    let [w, h, codes] = obs.shape;
    let mut data = vec![0u8; h * CELL * w * CELL * 3];
    for x in 0..w {
        for y in 0..h {
            let i = (x * h + y) * codes;
            let rgb = color(&obs.data[i..i + codes]);
            for py in y * CELL..(y + 1) * CELL {
                for px in x * CELL..(x + 1) * CELL {
                    let at = (py * w * CELL + px) * 3;
                    data[at..at + 3].copy_from_slice(&rgb);
                }
            }
        }
    }
    Observation::new(ObsKind::Rgb, [h * CELL, w * CELL, 3], data)
}

/// Per-pixel absolute differences of two pictures of one shape (RGB, as [`display`] draws
/// them).
///
/// # Panics
/// When the two pictures have other shapes.
pub fn difference(a: &Observation, b: &Observation) -> Observation {
    assert_eq!(a.shape, b.shape, "pictures of one shape");
    let data = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(&p, &q)| p.abs_diff(q))
        .collect();
    Observation::new(ObsKind::Rgb, a.shape, data)
}

/// Where observation `b` differs from `a` (of one kind and shape), as a picture beside
/// theirs: [`cell_difference`] for symbolic views, the [`difference`] of their pictures
/// `pa` and `pb` (as [`display`] drew them) for images.
pub fn difference_of(
    a: &Observation,
    b: &Observation,
    pa: &Observation,
    pb: &Observation,
) -> Observation {
    match a.kind {
        ObsKind::Symbolic => cell_difference(a, b),
        ObsKind::Rgb | ObsKind::Gray => difference(pa, pb),
    }
}

/// Nearest-neighbour upscaling of a picture by an integer factor (`k` pixels a pixel).
pub fn upscale(f: &Observation, k: usize) -> Observation {
    if k == 1 {
        return f.clone();
    }
    let [h, w, c] = f.shape;
    let mut data = Vec::with_capacity(h * w * c * k * k);
    for y in 0..h * k {
        for x in 0..w * k {
            let i = ((y / k) * w + x / k) * c;
            data.extend_from_slice(&f.data[i..i + c]);
        }
    }
    Observation::new(f.kind, [h * k, w * k, c], data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(cells: &[[u8; 3]]) -> Observation {
        Observation::new(ObsKind::Symbolic, [1, cells.len(), 3], cells.concat())
    }

    /// A cell is as red as the share of its three codes that differ; agreeing cells are black.
    #[test]
    fn cells_that_differ_are_red_in_proportion() {
        let a = view(&[[2, 5, 0], [1, 0, 0], [8, 1, 0]]);
        let b = view(&[[2, 5, 0], [1, 3, 0], [9, 2, 1]]);
        let d = cell_difference(&a, &b);
        assert_eq!(d.shape, [3 * CELL, CELL, 3]);
        let pixel = |y: usize, x: usize| &d.data[(y * CELL + x) * 3..(y * CELL + x) * 3 + 3];
        // Column-major views: cell (x = 0, y) is row y of the picture.
        assert_eq!(pixel(0, 0), [0, 0, 0]);
        assert_eq!(pixel(CELL + 3, 5), [85, 20, 20]);
        assert_eq!(pixel(2 * CELL + 7, 7), [255, 60, 60]);
    }

    /// A symbolic observation that is no MiniGrid view (one code a cell) is drawn cell by cell
    /// in gray, and its differences as the share of its codes that differ.
    #[test]
    fn other_symbolic_observations_are_drawn_cell_by_cell() {
        let a = Observation::new(ObsKind::Symbolic, [1, 2, 1], vec![0, 200]);
        let b = Observation::new(ObsKind::Symbolic, [1, 2, 1], vec![0, 100]);
        let picture = display(&a, &mut Painter::new());
        assert_eq!(
            (picture.kind, picture.shape),
            (ObsKind::Rgb, [2 * CELL, CELL, 3])
        );
        assert_eq!(&picture.data[..3], [0, 0, 0]);
        assert_eq!(picture.data[(CELL * CELL) * 3..][..3], [200, 200, 200]);
        let d = cell_difference(&a, &b);
        assert_eq!(d.shape, picture.shape);
        assert_eq!(&d.data[..3], [0, 0, 0]);
        assert_eq!(d.data[(CELL * CELL) * 3..][..3], [255, 60, 60]);
    }

    #[test]
    fn pixel_differences_are_absolute() {
        let a = Observation::new(ObsKind::Rgb, [1, 2, 3], vec![0, 10, 200, 255, 3, 7]);
        let b = Observation::new(ObsKind::Rgb, [1, 2, 3], vec![5, 10, 100, 0, 9, 7]);
        assert_eq!(difference(&a, &b).data, [5, 0, 100, 255, 6, 0]);
        assert_eq!(difference_of(&a, &b, &a, &b), difference(&a, &b));
    }

    #[test]
    fn upscaling_repeats_each_pixel() {
        let f = Observation::new(ObsKind::Rgb, [1, 2, 3], vec![1, 2, 3, 4, 5, 6]);
        let up = upscale(&f, 2);
        assert_eq!(up.shape, [2, 4, 3]);
        assert_eq!(up.data, [1, 2, 3, 1, 2, 3, 4, 5, 6, 4, 5, 6].repeat(2));
        assert_eq!(upscale(&f, 1), f);
    }
}
