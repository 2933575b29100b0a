//! Point-in-shape tests and the supersampled canvas they fill, matching MiniGrid's
//! `minigrid/utils/rendering.py` bit for bit.
//!
//! Shapes live in the unit square: x to the right, y down, both in [0, 1]. Most of MiniGrid's
//! tests are plain Python float (f64) maths, but the line and triangle tests keep their
//! vertices in numpy float32 arrays and let numpy promote: float32 with float32 stays float32,
//! anything touching the float64 sample point becomes float64. numpy's `np.dot` of two
//! 2-vectors goes to OpenBLAS, whose float64 kernel computes `fma(a1, b1, a0 * b0)` and whose
//! float32 kernel computes `a0 * b0 + a1 * b1` without fusing (measured on the x86-64 machine
//! that produced the fixtures). Every function here spells those roundings out.
//!
//! How much this matters, measured against an all-f64 version: at the tile sizes in use (up to
//! 40) no pixel changes; the agent triangle's float32 denominator first flips subpixels at tile
//! 100 (pinned in the fixtures), and the lava waves' differences stay hidden under the
//! neighbouring segment up to tile 256. Keeping numpy's roundings makes that a non-question.

/// A region of the unit square that [`Canvas::fill`] paints.
pub trait Region {
    /// Whether the sample point (x, y) lies in the region.
    fn contains(&self, x: f64, y: f64) -> bool;
}

/// Python's `float` → numpy `float32` conversion of a vertex coordinate (the literal is first
/// rounded to f64, then to f32, exactly as `np.array([...], dtype=np.float32)` does).
#[inline]
fn f32_of(v: f64) -> f32 {
    v as f32
}

/// numpy's float64 `np.dot` of two 2-vectors (OpenBLAS `ddot`): `fma(a1, b1, a0 * b0)`.
#[inline]
fn ddot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[1].mul_add(b[1], a[0] * b[0])
}

/// numpy's float32 `np.dot` of two 2-vectors (OpenBLAS `sdot`): unfused, in f32.
#[inline]
fn sdot2(a: [f32; 2], b: [f32; 2]) -> f32 {
    a[0] * b[0] + a[1] * b[1]
}

/// An axis-aligned rectangle, bounds included (`point_in_rect`).
#[derive(Clone, Copy, Debug)]
pub struct Rect {
    pub xmin: f64,
    pub xmax: f64,
    pub ymin: f64,
    pub ymax: f64,
}

/// The rectangle `[xmin, xmax] × [ymin, ymax]`.
pub fn rect(xmin: f64, xmax: f64, ymin: f64, ymax: f64) -> Rect {
    Rect {
        xmin,
        xmax,
        ymin,
        ymax,
    }
}

impl Region for Rect {
    #[inline]
    fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.xmin && x <= self.xmax && y >= self.ymin && y <= self.ymax
    }
}

/// A closed disc (`point_in_circle`), tested in f64.
#[derive(Clone, Copy, Debug)]
pub struct Circle {
    pub cx: f64,
    pub cy: f64,
    pub r: f64,
}

/// The disc of radius `r` around (cx, cy).
pub fn circle(cx: f64, cy: f64, r: f64) -> Circle {
    Circle { cx, cy, r }
}

impl Region for Circle {
    #[inline]
    fn contains(&self, x: f64, y: f64) -> bool {
        (x - self.cx) * (x - self.cx) + (y - self.cy) * (y - self.cy) <= self.r * self.r
    }
}

/// The points within `r` of a segment (`point_in_line`). The segment's ends, direction and
/// length are float32; the distance test is float64.
#[derive(Clone, Copy, Debug)]
pub struct Line {
    p0: [f32; 2],
    dir: [f32; 2],
    dist: f32,
    r: f64,
    bounds: Rect,
}

/// The segment from (x0, y0) to (x1, y1), thickened by `r`.
pub fn line(x0: f64, y0: f64, x1: f64, y1: f64, r: f64) -> Line {
    let p0 = [f32_of(x0), f32_of(y0)];
    let p1 = [f32_of(x1), f32_of(y1)];
    let d = [p1[0] - p0[0], p1[1] - p0[1]];
    let dist = sdot2(d, d).sqrt();
    let dir = [d[0] / dist, d[1] / dist];
    // The quick rejection box uses the original f64 coordinates.
    let bounds = rect(
        x0.min(x1) - r,
        x0.max(x1) + r,
        y0.min(y1) - r,
        y0.max(y1) + r,
    );
    Line {
        p0,
        dir,
        dist,
        r,
        bounds,
    }
}

impl Region for Line {
    fn contains(&self, x: f64, y: f64) -> bool {
        if !self.bounds.contains(x, y) {
            return false;
        }
        let p0 = [self.p0[0] as f64, self.p0[1] as f64];
        let dir = [self.dir[0] as f64, self.dir[1] as f64];
        let pq = [x - p0[0], y - p0[1]];
        // np.clip(a, 0, dist): max then min.
        let a = ddot2(pq, dir).max(0.0).min(self.dist as f64);
        let p = [p0[0] + a * dir[0], p0[1] + a * dir[1]];
        let qp = [x - p[0], y - p[1]];
        ddot2(qp, qp).sqrt() <= self.r
    }
}

/// A triangle by barycentric coordinates (`point_in_triangle`): float32 vertices and edge
/// products, float64 products with the sample point.
#[derive(Clone, Copy, Debug)]
pub struct Triangle {
    a: [f32; 2],
    v0: [f32; 2],
    v1: [f32; 2],
    dot00: f32,
    dot01: f32,
    dot11: f32,
    inv_denom: f32,
}

/// The triangle with corners `a`, `b`, `c`.
pub fn triangle(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> Triangle {
    let a = [f32_of(a.0), f32_of(a.1)];
    let b = [f32_of(b.0), f32_of(b.1)];
    let c = [f32_of(c.0), f32_of(c.1)];
    let v0 = [c[0] - a[0], c[1] - a[1]];
    let v1 = [b[0] - a[0], b[1] - a[1]];
    let dot00 = sdot2(v0, v0);
    let dot01 = sdot2(v0, v1);
    let dot11 = sdot2(v1, v1);
    let inv_denom = 1.0 / (dot00 * dot11 - dot01 * dot01);
    Triangle {
        a,
        v0,
        v1,
        dot00,
        dot01,
        dot11,
        inv_denom,
    }
}

impl Region for Triangle {
    fn contains(&self, x: f64, y: f64) -> bool {
        let v2 = [x - self.a[0] as f64, y - self.a[1] as f64];
        let v0 = [self.v0[0] as f64, self.v0[1] as f64];
        let v1 = [self.v1[0] as f64, self.v1[1] as f64];
        let dot02 = ddot2(v0, v2);
        let dot12 = ddot2(v1, v2);
        let (d00, d01, d11) = (self.dot00 as f64, self.dot01 as f64, self.dot11 as f64);
        let inv = self.inv_denom as f64;
        let u = (d11 * dot02 - d01 * dot12) * inv;
        let v = (d00 * dot12 - d01 * dot02) * inv;
        u >= 0.0 && v >= 0.0 && (u + v) < 1.0
    }
}

/// A region turned by a multiple of a quarter turn around (cx, cy) (`rotate_fn`).
#[derive(Clone, Copy, Debug)]
pub struct Rotated<R> {
    inner: R,
    cx: f64,
    cy: f64,
    cos: f64,
    sin: f64,
}

/// `cos(-θ)` and `sin(-θ)` for θ = 0.5·π·k, k = 0..4, as Python's `math` computes them.
/// Pinned as constants so that no libm or constant folding can change a last bit.
const QUARTER_TURNS: [(f64, f64); 4] = [
    (1.0, -0.0),
    (6.123233995736766e-17, -1.0),
    (-1.0, -1.2246467991473532e-16),
    (-1.8369701987210297e-16, 1.0),
];

/// `inner` turned by `quarter_turns` × 90° around (cx, cy), clockwise on screen (y is down).
pub fn rotated<R: Region>(inner: R, cx: f64, cy: f64, quarter_turns: u8) -> Rotated<R> {
    let (cos, sin) = QUARTER_TURNS[quarter_turns as usize % 4];
    Rotated {
        inner,
        cx,
        cy,
        cos,
        sin,
    }
}

impl<R: Region> Region for Rotated<R> {
    #[inline]
    fn contains(&self, x: f64, y: f64) -> bool {
        let x = x - self.cx;
        let y = y - self.cy;
        let x2 = self.cx + x * self.cos - y * self.sin;
        let y2 = self.cy + y * self.cos + x * self.sin;
        self.inner.contains(x2, y2)
    }
}

/// A square RGB u8 image that shapes are painted into, before highlighting and downsampling.
#[derive(Clone, Debug)]
pub struct Canvas {
    side: usize,
    /// Row-major HWC.
    data: Vec<u8>,
}

impl Canvas {
    /// A black `side × side` canvas.
    pub fn new(side: usize) -> Self {
        Canvas {
            side,
            data: vec![0; side * side * 3],
        }
    }

    /// Pixels per side.
    pub fn side(&self) -> usize {
        self.side
    }

    /// The pixels, row-major HWC.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// Mutable pixels, row-major HWC.
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// Paints `color` on every pixel whose centre lies in `region` (`fill_coords`).
    pub fn fill(&mut self, region: &impl Region, color: [u8; 3]) {
        let n = self.side as f64;
        for y in 0..self.side {
            let yf = (y as f64 + 0.5) / n;
            for x in 0..self.side {
                let xf = (x as f64 + 0.5) / n;
                if region.contains(xf, yf) {
                    let i = (y * self.side + x) * 3;
                    self.data[i..i + 3].copy_from_slice(&color);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_includes_its_bounds() {
        let r = rect(0.25, 0.5, 0.0, 1.0);
        assert!(r.contains(0.25, 0.0) && r.contains(0.5, 1.0));
        assert!(!r.contains(0.2499, 0.5) && !r.contains(0.5001, 0.5));
    }

    #[test]
    fn quarter_turn_maps_right_to_down() {
        // The agent triangle points right; one quarter turn must make it point down.
        let tri = triangle((0.12, 0.19), (0.87, 0.50), (0.12, 0.81));
        let down = rotated(tri, 0.5, 0.5, 1);
        assert!(tri.contains(0.8, 0.5) && !tri.contains(0.5, 0.8));
        assert!(down.contains(0.5, 0.8) && !down.contains(0.8, 0.5));
    }

    #[test]
    fn line_is_thick_segment() {
        let l = line(0.1, 0.3, 0.3, 0.4, 0.03);
        assert!(l.contains(0.2, 0.35));
        assert!(!l.contains(0.2, 0.45));
        assert!(!l.contains(0.05, 0.3)); // beyond the end by more than r
    }
}
