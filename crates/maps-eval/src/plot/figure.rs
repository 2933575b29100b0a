//! A figure as a list of drawing primitives (filled polygons, strokes, circles, text) in a
//! coordinate system of points with y downwards, written out either as SVG or as a PNG
//! rasterised here: paths are filled with anti-aliased coverage (ab_glyph's rasteriser),
//! strokes are turned into polygons (a quad per segment, round joins), text comes from the
//! embedded font. Both outputs come from the same primitives, so they look alike.

use std::fmt::Write as _;

use ab_glyph_rasterizer::{point, Rasterizer};

use super::text;

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const WHITE: Rgb = Rgb(255, 255, 255);

    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// An axis-aligned rectangle: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

/// Horizontal placement of text relative to its anchor point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// One text item: `y` is the baseline.
#[derive(Clone, Debug, PartialEq)]
pub struct Text {
    pub x: f64,
    pub y: f64,
    pub text: String,
    pub size: f64,
    pub color: Rgb,
    pub anchor: Anchor,
    /// Turned a quarter to the left (reads bottom to top), around (x, y).
    pub vertical: bool,
}

#[derive(Clone, Debug, PartialEq)]
enum Item {
    Fill {
        points: Vec<(f64, f64)>,
        color: Rgb,
        alpha: f64,
        clip: Option<Rect>,
    },
    Stroke {
        points: Vec<(f64, f64)>,
        color: Rgb,
        alpha: f64,
        width: f64,
        dash: Option<(f64, f64)>,
        clip: Option<Rect>,
    },
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
        color: Rgb,
        alpha: f64,
    },
    Text(Text),
}

/// A figure of `width × height` points on a white background.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    pub width: f64,
    pub height: f64,
    items: Vec<Item>,
}

impl Figure {
    /// An empty figure.
    pub fn new(width: f64, height: f64) -> Self {
        Figure {
            width,
            height,
            items: Vec::new(),
        }
    }

    /// A filled polygon, optionally clipped to a rectangle.
    pub fn fill(&mut self, points: Vec<(f64, f64)>, color: Rgb, alpha: f64, clip: Option<Rect>) {
        if points.len() >= 3 {
            self.items.push(Item::Fill {
                points,
                color,
                alpha,
                clip,
            });
        }
    }

    /// A filled rectangle.
    pub fn rect(&mut self, r: Rect, color: Rgb, alpha: f64) {
        self.fill(
            vec![
                (r.x, r.y),
                (r.x + r.w, r.y),
                (r.x + r.w, r.y + r.h),
                (r.x, r.y + r.h),
            ],
            color,
            alpha,
            None,
        );
    }

    /// A polyline of `width` points, solid or dashed (`(on, off)` lengths), optionally
    /// clipped to a rectangle.
    pub fn stroke(
        &mut self,
        points: Vec<(f64, f64)>,
        color: Rgb,
        width: f64,
        dash: Option<(f64, f64)>,
        clip: Option<Rect>,
    ) {
        if points.len() >= 2 {
            self.items.push(Item::Stroke {
                points,
                color,
                alpha: 1.0,
                width,
                dash,
                clip,
            });
        }
    }

    /// A line segment.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), color: Rgb, width: f64) {
        self.stroke(vec![a, b], color, width, None, None);
    }

    /// A filled circle.
    pub fn circle(&mut self, cx: f64, cy: f64, r: f64, color: Rgb, alpha: f64) {
        self.items.push(Item::Circle {
            cx,
            cy,
            r,
            color,
            alpha,
        });
    }

    /// Horizontal text with its baseline at `y`.
    pub fn text(&mut self, x: f64, y: f64, s: &str, size: f64, color: Rgb, anchor: Anchor) {
        self.items.push(Item::Text(Text {
            x,
            y,
            text: s.to_string(),
            size,
            color,
            anchor,
            vertical: false,
        }));
    }

    /// Text reading bottom to top, its baseline on the vertical line through `x`.
    pub fn vtext(&mut self, x: f64, y: f64, s: &str, size: f64, color: Rgb, anchor: Anchor) {
        self.items.push(Item::Text(Text {
            x,
            y,
            text: s.to_string(),
            size,
            color,
            anchor,
            vertical: true,
        }));
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"{}\">",
            text::SVG_FONT_FAMILY,
            w = fmt(self.width),
            h = fmt(self.height)
        );
        let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>");
        let mut clips: Vec<Rect> = Vec::new();
        let mut clip_attr = |clip: &Option<Rect>, defs: &mut String| -> String {
            let Some(r) = clip else {
                return String::new();
            };
            let i = match clips.iter().position(|c| c == r) {
                Some(i) => i,
                None => {
                    clips.push(*r);
                    let _ = writeln!(
                        defs,
                        "<clipPath id=\"c{}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
                        clips.len() - 1,
                        fmt(r.x),
                        fmt(r.y),
                        fmt(r.w),
                        fmt(r.h)
                    );
                    clips.len() - 1
                }
            };
            format!(" clip-path=\"url(#c{i})\"")
        };
        for item in &self.items {
            match item {
                Item::Fill {
                    points,
                    color,
                    alpha,
                    clip,
                } => {
                    let c = clip_attr(clip, &mut s);
                    let _ = writeln!(
                        s,
                        "<path d=\"{}Z\" fill=\"{}\"{}{c}/>",
                        path_data(points),
                        color.hex(),
                        opacity("fill-opacity", *alpha)
                    );
                }
                Item::Stroke {
                    points,
                    color,
                    alpha,
                    width,
                    dash,
                    clip,
                } => {
                    let c = clip_attr(clip, &mut s);
                    let d = dash.map_or(String::new(), |(on, off)| {
                        format!(" stroke-dasharray=\"{} {}\"", fmt(on), fmt(off))
                    });
                    let _ = writeln!(
                        s,
                        "<path d=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\" stroke-linecap=\"butt\"{}{d}{c}/>",
                        path_data(points),
                        color.hex(),
                        fmt(*width),
                        opacity("stroke-opacity", *alpha)
                    );
                }
                Item::Circle {
                    cx,
                    cy,
                    r,
                    color,
                    alpha,
                } => {
                    let _ = writeln!(
                        s,
                        "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\"{}/>",
                        fmt(*cx),
                        fmt(*cy),
                        fmt(*r),
                        color.hex(),
                        opacity("fill-opacity", *alpha)
                    );
                }
                Item::Text(t) => {
                    let anchor = match t.anchor {
                        Anchor::Start => "start",
                        Anchor::Middle => "middle",
                        Anchor::End => "end",
                    };
                    let rotate = if t.vertical {
                        format!(" transform=\"rotate(-90 {} {})\"", fmt(t.x), fmt(t.y))
                    } else {
                        String::new()
                    };
                    let _ = writeln!(
                        s,
                        "<text x=\"{}\" y=\"{}\" font-size=\"{}\" fill=\"{}\" text-anchor=\"{anchor}\"{rotate}>{}</text>",
                        fmt(t.x),
                        fmt(t.y),
                        fmt(t.size),
                        t.color.hex(),
                        escape(&t.text)
                    );
                }
            }
        }
        s.push_str("</svg>\n");
        s
    }

    /// The figure rasterised at `scale` pixels per point, as RGB bytes (row-major).
    pub fn to_rgb(&self, scale: f64) -> (usize, usize, Vec<u8>) {
        let (w, h) = (
            (self.width * scale).round() as usize,
            (self.height * scale).round() as usize,
        );
        let mut canvas = Canvas {
            w,
            h,
            px: vec![[1.0f32; 3]; w * h],
        };
        let full = Rect {
            x: 0.0,
            y: 0.0,
            w: w as f64,
            h: h as f64,
        };
        let sc = |p: &(f64, f64)| (p.0 * scale, p.1 * scale);
        let sc_rect = |r: &Option<Rect>| {
            r.map_or(full, |r| Rect {
                x: r.x * scale,
                y: r.y * scale,
                w: r.w * scale,
                h: r.h * scale,
            })
        };
        for item in &self.items {
            match item {
                Item::Fill {
                    points,
                    color,
                    alpha,
                    clip,
                } => {
                    let pts: Vec<_> = points.iter().map(sc).collect();
                    canvas.fill(&[pts], sc_rect(clip), *color, *alpha);
                }
                Item::Stroke {
                    points,
                    color,
                    alpha,
                    width,
                    dash,
                    clip,
                } => {
                    let pts: Vec<_> = points.iter().map(sc).collect();
                    let pieces = match dash {
                        Some((on, off)) => dashes(&pts, on * scale, off * scale),
                        None => vec![pts],
                    };
                    let mut polys = Vec::new();
                    for piece in &pieces {
                        stroke_polygons(piece, width * scale / 2.0, &mut polys);
                    }
                    canvas.fill(&polys, sc_rect(clip), *color, *alpha);
                }
                Item::Circle {
                    cx,
                    cy,
                    r,
                    color,
                    alpha,
                } => {
                    let poly = circle_polygon(cx * scale, cy * scale, r * scale, 24);
                    canvas.fill(&[poly], full, *color, *alpha);
                }
                Item::Text(t) => canvas.text(t, scale),
            }
        }
        let data = canvas
            .px
            .iter()
            .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect();
        (w, h, data)
    }

    /// The figure as a PNG file's bytes, rasterised at `scale` pixels per point.
    pub fn to_png(&self, scale: f64) -> Vec<u8> {
        let (w, h, data) = self.to_rgb(scale);
        encode_png(w, h, &data)
    }
}

/// Encodes RGB bytes as a PNG file.
pub fn encode_png(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().expect("writing to memory");
        writer.write_image_data(rgb).expect("writing to memory");
    }
    out
}

fn fmt(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

fn opacity(attr: &str, alpha: f64) -> String {
    if alpha >= 1.0 {
        String::new()
    } else {
        format!(" {attr}=\"{}\"", fmt(alpha))
    }
}

fn path_data(points: &[(f64, f64)]) -> String {
    let mut d = String::new();
    for (i, (x, y)) in points.iter().enumerate() {
        let _ = write!(
            d,
            "{}{} {}",
            if i == 0 { "M" } else { "L" },
            fmt(*x),
            fmt(*y)
        );
    }
    d
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Pixels of the raster, linear in sRGB values (like SVG renderers blend).
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 3]>,
}

impl Canvas {
    /// Fills the union of `polys` (each clipped to `clip`) with `color` at `alpha`.
    fn fill(&mut self, polys: &[Vec<(f64, f64)>], clip: Rect, color: Rgb, alpha: f64) {
        let clip = intersect(
            clip,
            Rect {
                x: 0.0,
                y: 0.0,
                w: self.w as f64,
                h: self.h as f64,
            },
        );
        let clipped: Vec<Vec<(f64, f64)>> = polys
            .iter()
            .map(|p| clip_polygon(p, clip))
            .filter(|p| p.len() >= 3)
            .collect();
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(x, y) in clipped.iter().flatten() {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        if clipped.is_empty() || x1 <= x0 || y1 <= y0 {
            return;
        }
        let (bx, by) = (x0.floor().max(0.0) as usize, y0.floor().max(0.0) as usize);
        let bw = (x1.ceil() as usize).min(self.w) - bx;
        let bh = (y1.ceil() as usize).min(self.h) - by;
        if bw == 0 || bh == 0 {
            return;
        }
        let mut r = Rasterizer::new(bw, bh);
        for poly in &clipped {
            // One orientation for every polygon, so that overlapping ones add up rather than
            // cancel (coverage is clamped to 1 below).
            let forward = signed_area(poly) >= 0.0;
            let n = poly.len();
            for i in 0..n {
                let (a, b) = if forward {
                    (poly[i], poly[(i + 1) % n])
                } else {
                    (poly[(i + 1) % n], poly[i])
                };
                r.draw_line(
                    point((a.0 - bx as f64) as f32, (a.1 - by as f64) as f32),
                    point((b.0 - bx as f64) as f32, (b.1 - by as f64) as f32),
                );
            }
        }
        let c = [color.0, color.1, color.2].map(|v| f32::from(v) / 255.0);
        let alpha = alpha as f32;
        r.for_each_pixel_2d(|x, y, cov| {
            let a = cov.min(1.0) * alpha;
            if a > 0.0 {
                let p = &mut self.px[(by + y as usize) * self.w + bx + x as usize];
                for k in 0..3 {
                    p[k] = p[k] * (1.0 - a) + c[k] * a;
                }
            }
        });
    }

    fn text(&mut self, t: &Text, scale: f64) {
        let size = t.size * scale;
        let width = text::text_width(&t.text, size);
        let (ascent, descent) = text::extent(size);
        let (bw, bh) = (
            (width.ceil() as usize) + 4,
            (ascent + descent).ceil() as usize + 4,
        );
        let shift = match t.anchor {
            Anchor::Start => 0.0,
            Anchor::Middle => width / 2.0,
            Anchor::End => width,
        };
        // Coverage laid out horizontally, the baseline at (2, 2 + ascent) of the buffer.
        let cov = text::coverage(&t.text, size, 2.0, 2.0 + ascent, bw, bh);
        let (ax, ay) = (t.x * scale, t.y * scale);
        let c = [t.color.0, t.color.1, t.color.2].map(|v| f32::from(v) / 255.0);
        for v in 0..bh {
            for u in 0..bw {
                let a = cov[v * bw + u];
                if a <= 0.0 {
                    continue;
                }
                // Buffer (u, v) relative to the baseline origin.
                let (du, dv) = (u as f64 - 2.0 - shift, v as f64 - 2.0 - ascent);
                let (x, y) = if t.vertical {
                    (ax + dv, ay - du - 1.0)
                } else {
                    (ax + du, ay + dv)
                };
                let (x, y) = (x.round() as i64, y.round() as i64);
                if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
                    continue;
                }
                let p = &mut self.px[y as usize * self.w + x as usize];
                for k in 0..3 {
                    p[k] = p[k] * (1.0 - a) + c[k] * a;
                }
            }
        }
    }
}

fn intersect(a: Rect, b: Rect) -> Rect {
    let x = a.x.max(b.x);
    let y = a.y.max(b.y);
    Rect {
        x,
        y,
        w: ((a.x + a.w).min(b.x + b.w) - x).max(0.0),
        h: ((a.y + a.h).min(b.y + b.h) - y).max(0.0),
    }
}

fn signed_area(p: &[(f64, f64)]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum::<f64>()
        / 2.0
}

/// Sutherland–Hodgman clipping of a polygon to a rectangle.
fn clip_polygon(poly: &[(f64, f64)], r: Rect) -> Vec<(f64, f64)> {
    let mut out = poly.to_vec();
    let edges: [(usize, f64, bool); 4] = [
        (0, r.x, true),
        (0, r.x + r.w, false),
        (1, r.y, true),
        (1, r.y + r.h, false),
    ];
    for (axis, bound, keep_above) in edges {
        if out.is_empty() {
            break;
        }
        let inside = |p: (f64, f64)| {
            let v = if axis == 0 { p.0 } else { p.1 };
            if keep_above {
                v >= bound
            } else {
                v <= bound
            }
        };
        let cross = |a: (f64, f64), b: (f64, f64)| {
            let (va, vb) = if axis == 0 { (a.0, b.0) } else { (a.1, b.1) };
            let t = (bound - va) / (vb - va);
            (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
        };
        let input = std::mem::take(&mut out);
        let n = input.len();
        for i in 0..n {
            let (cur, prev) = (input[i], input[(i + n - 1) % n]);
            match (inside(prev), inside(cur)) {
                (true, true) => out.push(cur),
                (true, false) => out.push(cross(prev, cur)),
                (false, true) => {
                    out.push(cross(prev, cur));
                    out.push(cur);
                }
                (false, false) => {}
            }
        }
    }
    out
}

fn circle_polygon(cx: f64, cy: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// A polyline as polygons: a rectangle per segment and a disc at every inner vertex.
fn stroke_polygons(pts: &[(f64, f64)], half: f64, out: &mut Vec<Vec<(f64, f64)>>) {
    for (i, w) in pts.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt();
        if len == 0.0 {
            continue;
        }
        let (nx, ny) = (-dy / len * half, dx / len * half);
        out.push(vec![
            (a.0 + nx, a.1 + ny),
            (b.0 + nx, b.1 + ny),
            (b.0 - nx, b.1 - ny),
            (a.0 - nx, a.1 - ny),
        ]);
        if i > 0 && half > 0.6 {
            out.push(circle_polygon(a.0, a.1, half, 12));
        }
    }
}

/// Splits a polyline into dashes of length `on` separated by `off`.
fn dashes(pts: &[(f64, f64)], on: f64, off: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = vec![pts[0]];
    let (mut drawing, mut left) = (true, on);
    for w in pts.windows(2) {
        let (mut a, b) = (w[0], w[1]);
        let mut seg = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        while seg > left {
            let t = left / seg;
            let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if drawing {
                cur.push(p);
                out.push(std::mem::take(&mut cur));
            } else {
                cur = vec![p];
            }
            drawing = !drawing;
            seg -= left;
            a = p;
            left = if drawing { on } else { off };
        }
        left -= seg;
        if drawing {
            cur.push(b);
        }
    }
    if drawing && cur.len() >= 2 {
        out.push(cur);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_filled_square_covers_its_pixels() {
        let mut f = Figure::new(10.0, 10.0);
        f.rect(
            Rect {
                x: 2.0,
                y: 2.0,
                w: 4.0,
                h: 4.0,
            },
            Rgb::BLACK,
            1.0,
        );
        let (w, _, px) = f.to_rgb(1.0);
        assert_eq!(px[(3 * w + 3) * 3], 0);
        assert_eq!(px[(7 * w + 7) * 3], 255);
        // Half-covered edge pixels are grey.
        let mut g = Figure::new(10.0, 10.0);
        g.rect(
            Rect {
                x: 2.5,
                y: 0.0,
                w: 4.0,
                h: 10.0,
            },
            Rgb::BLACK,
            1.0,
        );
        let (_, _, px) = g.to_rgb(1.0);
        assert!((120..=135).contains(&px[2 * 3]), "{}", px[2 * 3]);
    }

    #[test]
    fn clipping_keeps_the_inside() {
        let sq = vec![(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)];
        let c = clip_polygon(
            &sq,
            Rect {
                x: 0.0,
                y: 0.0,
                w: 10.0,
                h: 10.0,
            },
        );
        assert!((signed_area(&c).abs() - 25.0).abs() < 1e-9);
    }

    #[test]
    fn svg_has_the_items() {
        let mut f = Figure::new(100.0, 50.0);
        f.line((0.0, 0.0), (10.0, 10.0), Rgb(255, 0, 0), 1.5);
        f.text(5.0, 20.0, "a < b", 10.0, Rgb::BLACK, Anchor::Middle);
        let s = f.to_svg();
        assert!(s.contains("stroke=\"#ff0000\" stroke-width=\"1.5\""), "{s}");
        assert!(s.contains(">a &lt; b</text>"), "{s}");
    }

    #[test]
    fn dashes_alternate() {
        let d = dashes(&[(0.0, 0.0), (10.0, 0.0)], 2.0, 1.0);
        assert_eq!(d.len(), 4);
        assert_eq!(d[1], vec![(3.0, 0.0), (5.0, 0.0)]);
    }
}
