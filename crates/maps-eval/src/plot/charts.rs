//! The report's chart types: line charts with shaded bands (learning curves, performance
//! profiles) and interval charts (rows of intervals with their point estimates and the seeds,
//! like thesis Figs. 5.3b, 5.12, A.2 and rliable's aggregate plots).

use super::figure::{Anchor, Figure, Rect, Rgb};
use super::text::{cap_height, text_width};

const TICK: f64 = 11.0;
const LABEL: f64 = 12.5;
const TITLE: f64 = 14.0;
const INK: Rgb = Rgb(34, 34, 34);
const SOFT: Rgb = Rgb(110, 110, 110);
const GRID: Rgb = Rgb(228, 228, 228);

/// The colour of the method at `index` of the report's method list; `scratch` is always dark
/// grey so that the baseline reads the same everywhere.
pub fn method_color(index: usize, name: &str) -> Rgb {
    const PALETTE: [Rgb; 9] = [
        Rgb(31, 119, 180),
        Rgb(255, 127, 14),
        Rgb(44, 160, 44),
        Rgb(214, 39, 40),
        Rgb(148, 103, 189),
        Rgb(140, 86, 75),
        Rgb(227, 119, 194),
        Rgb(188, 189, 34),
        Rgb(23, 190, 207),
    ];
    if name == "scratch" {
        return Rgb(80, 80, 80);
    }
    PALETTE[index % PALETTE.len()]
}

/// A numeric axis: its range and tick positions.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub lo: f64,
    pub hi: f64,
    pub ticks: Vec<f64>,
    step: f64,
}

impl Axis {
    /// A range widened to whole multiples of a 1, 2, 2.5 or 5 × 10^k step giving about
    /// `target` intervals.
    pub fn nice(lo: f64, hi: f64, target: usize) -> Self {
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else if lo == 0.0 {
            (0.0, 1.0)
        } else {
            (lo - lo.abs() * 0.5, hi + hi.abs() * 0.5)
        };
        let raw = (hi - lo) / target.max(1) as f64;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 2.5, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| *s >= raw * 0.999)
            .unwrap_or(10.0 * mag);
        let (a, b) = ((lo / step + 1e-9).floor(), (hi / step - 1e-9).ceil());
        let ticks = (a as i64..=b as i64).map(|i| i as f64 * step).collect();
        Axis {
            lo: a * step,
            hi: b * step,
            ticks,
            step,
        }
    }

    /// A fixed range with nice ticks inside it.
    pub fn fixed(lo: f64, hi: f64, target: usize) -> Self {
        let mut a = Axis::nice(lo, hi, target);
        a.ticks.retain(|t| *t >= lo - 1e-9 && *t <= hi + 1e-9);
        a.lo = lo;
        a.hi = hi;
        a
    }

    /// A tick's label: plain numbers with as many decimals as the step needs.
    pub fn label(&self, v: f64) -> String {
        let decimals = (0..6)
            .find(|d| {
                let s = self.step * 10f64.powi(*d);
                (s - s.round()).abs() < 1e-6
            })
            .unwrap_or(6) as usize;
        let s = format!("{v:.decimals$}");
        if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
            s[1..].to_string()
        } else {
            s.replace('-', "−")
        }
    }
}

/// Environment steps for tick labels: 0, 500, 50k, 225k, 1M, 2.5M.
pub fn step_label(v: f64) -> String {
    let trim = |x: f64| {
        let s = format!("{x:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    if v.abs() >= 1e6 {
        format!("{}M", trim(v / 1e6))
    } else if v.abs() >= 1e3 {
        format!("{}k", trim(v / 1e3))
    } else {
        trim(v)
    }
}

/// Where a plot area sits and how data map into it.
struct Panel {
    r: Rect,
    x: Axis,
    y: Axis,
}

impl Panel {
    fn px(&self, x: f64) -> f64 {
        self.r.x + (x - self.x.lo) / (self.x.hi - self.x.lo) * self.r.w
    }
    fn py(&self, y: f64) -> f64 {
        self.r.y + self.r.h - (y - self.y.lo) / (self.y.hi - self.y.lo) * self.r.h
    }
}

/// Grid, spines, ticks, tick labels and axis labels of a panel.
fn draw_axes(
    f: &mut Figure,
    p: &Panel,
    xlabel: &str,
    ylabel: &str,
    xfmt: &dyn Fn(f64) -> String,
    y_ticks: bool,
) {
    let r = p.r;
    if y_ticks {
        for &t in &p.y.ticks {
            let y = p.py(t);
            f.line((r.x, y), (r.x + r.w, y), GRID, 0.8);
            f.line((r.x - 4.0, y), (r.x, y), INK, 0.9);
            f.text(
                r.x - 7.0,
                y + cap_height(TICK) / 2.0,
                &p.y.label(t),
                TICK,
                INK,
                Anchor::End,
            );
        }
    }
    for &t in &p.x.ticks {
        let x = p.px(t);
        f.line((x, r.y), (x, r.y + r.h), GRID, 0.8);
        f.line((x, r.y + r.h), (x, r.y + r.h + 4.0), INK, 0.9);
        f.text(
            x,
            r.y + r.h + 7.0 + cap_height(TICK),
            &xfmt(t),
            TICK,
            INK,
            Anchor::Middle,
        );
    }
    f.line((r.x, r.y + r.h), (r.x + r.w, r.y + r.h), INK, 1.0);
    f.line((r.x, r.y), (r.x, r.y + r.h), INK, 1.0);
    f.text(
        r.x + r.w / 2.0,
        r.y + r.h + 14.0 + cap_height(TICK) + LABEL,
        xlabel,
        LABEL,
        INK,
        Anchor::Middle,
    );
    if !ylabel.is_empty() {
        let widest =
            p.y.ticks
                .iter()
                .map(|t| text_width(&p.y.label(*t), TICK))
                .fold(0.0, f64::max);
        f.vtext(
            r.x - 14.0 - widest,
            r.y + r.h / 2.0,
            ylabel,
            LABEL,
            INK,
            Anchor::Middle,
        );
    }
}

/// Title and an optional smaller line under it, centred over `x0..x1`.
fn draw_title(f: &mut Figure, x0: f64, x1: f64, title: &str, subtitle: &str) {
    f.text(
        (x0 + x1) / 2.0,
        8.0 + TITLE,
        title,
        TITLE,
        INK,
        Anchor::Middle,
    );
    if !subtitle.is_empty() {
        f.text(
            (x0 + x1) / 2.0,
            12.0 + TITLE + TICK,
            subtitle,
            TICK,
            SOFT,
            Anchor::Middle,
        );
    }
}

/// A legend as a column of colour swatches and labels with its top-left at (x, y).
fn draw_legend(f: &mut Figure, x: f64, y: f64, entries: &[(String, Rgb)]) {
    for (i, (label, color)) in entries.iter().enumerate() {
        let cy = y + 9.0 + i as f64 * 19.0;
        f.stroke(vec![(x, cy), (x + 22.0, cy)], *color, 3.0, None, None);
        f.text(
            x + 29.0,
            cy + cap_height(TICK) / 2.0,
            label,
            TICK,
            INK,
            Anchor::Start,
        );
    }
}

fn legend_width(entries: &[(String, Rgb)]) -> f64 {
    entries
        .iter()
        .map(|(l, _)| text_width(l, TICK))
        .fold(0.0, f64::max)
        + 40.0
}

/// One line of a line chart with an optional band (`lo`/`hi` NaN where there is none).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub label: String,
    pub color: Rgb,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// A line chart.
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    pub title: String,
    pub subtitle: String,
    pub xlabel: String,
    pub ylabel: String,
    pub series: Vec<Series>,
    /// A dashed horizontal reference line and its label (e.g. the threshold).
    pub hline: Option<(f64, String)>,
    /// A fixed y range (e.g. [0, 1] for grid returns); else from the data.
    pub y_range: Option<(f64, f64)>,
    /// A fixed x range; else from the data.
    pub x_range: Option<(f64, f64)>,
    /// Format x ticks as environment steps (50k, 1M).
    pub x_steps: bool,
}

impl LineChart {
    /// Draws the chart.
    pub fn figure(&self) -> Figure {
        let entries: Vec<(String, Rgb)> = self
            .series
            .iter()
            .map(|s| (s.label.clone(), s.color))
            .collect();
        let lw = legend_width(&entries);
        let (pw, ph) = (470.0, 290.0);
        let (left, top) = (72.0, if self.subtitle.is_empty() { 36.0 } else { 50.0 });
        let width = left + pw + 24.0 + lw;
        let height: f64 = top + ph + 52.0;
        let mut f = Figure::new(width, height.max(top + 30.0 + 19.0 * entries.len() as f64));
        let finite = |v: &[f64]| {
            v.iter()
                .copied()
                .filter(|x| x.is_finite())
                .collect::<Vec<_>>()
        };
        let xs: Vec<f64> = self.series.iter().flat_map(|s| finite(&s.x)).collect();
        let ys: Vec<f64> = self
            .series
            .iter()
            .flat_map(|s| {
                finite(&s.y)
                    .into_iter()
                    .chain(finite(&s.lo))
                    .chain(finite(&s.hi))
            })
            .chain(self.hline.iter().map(|h| h.0))
            .collect();
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let x = match self.x_range {
            Some((a, b)) => Axis::fixed(a, b, 6),
            None if xs.is_empty() => Axis::nice(0.0, 1.0, 6),
            None => Axis::fixed(min(&xs).min(0.0), max(&xs), 6),
        };
        let y = match self.y_range {
            Some((a, b)) => Axis::fixed(a, b, 5),
            None if ys.is_empty() => Axis::nice(0.0, 1.0, 5),
            None => Axis::nice(min(&ys), max(&ys), 5),
        };
        let p = Panel {
            r: Rect {
                x: left,
                y: top,
                w: pw,
                h: ph,
            },
            x,
            y,
        };
        let xfmt = |v: f64| {
            if self.x_steps {
                step_label(v)
            } else {
                p.x.label(v)
            }
        };
        draw_axes(&mut f, &p, &self.xlabel, &self.ylabel, &xfmt, true);
        let clip = Some(Rect {
            x: p.r.x,
            y: p.r.y - 2.0,
            w: p.r.w + 2.0,
            h: p.r.h + 4.0,
        });
        for s in &self.series {
            // Bands first, where both bounds exist, split at gaps.
            for run in runs(&s.lo, &s.hi) {
                let mut poly: Vec<(f64, f64)> =
                    run.clone().map(|i| (p.px(s.x[i]), p.py(s.hi[i]))).collect();
                poly.extend(run.rev().map(|i| (p.px(s.x[i]), p.py(s.lo[i]))));
                f.fill(poly, s.color, 0.18, clip);
            }
        }
        // A reference line outside a fixed range is left out rather than drawn off the panel.
        let hline = self
            .hline
            .as_ref()
            .filter(|(v, _)| *v >= p.y.lo && *v <= p.y.hi);
        if let Some((v, label)) = hline {
            let yv = p.py(*v);
            f.stroke(
                vec![(p.r.x, yv), (p.r.x + p.r.w, yv)],
                SOFT,
                1.0,
                Some((5.0, 3.0)),
                None,
            );
            // At the left end, where learning curves are usually still low (at the right
            // they tend to reach the threshold and would run through the label).
            f.text(p.r.x + 4.0, yv - 4.0, label, TICK, SOFT, Anchor::Start);
        }
        for s in &self.series {
            let pts: Vec<(f64, f64)> = (0..s.x.len())
                .filter(|&i| s.y[i].is_finite())
                .map(|i| (p.px(s.x[i]), p.py(s.y[i])))
                .collect();
            let in_panel = |(x, y): (f64, f64)| {
                x >= p.r.x && x <= p.r.x + p.r.w && y >= p.r.y && y <= p.r.y + p.r.h
            };
            if pts.len() == 1 && in_panel(pts[0]) {
                f.circle(pts[0].0, pts[0].1, 2.5, s.color, 1.0);
            }
            f.stroke(pts, s.color, 1.9, None, clip);
        }
        draw_title(&mut f, p.r.x, p.r.x + p.r.w, &self.title, &self.subtitle);
        draw_legend(&mut f, p.r.x + p.r.w + 20.0, p.r.y, &entries);
        f
    }
}

/// Maximal index ranges where both bounds are finite.
fn runs(lo: &[f64], hi: &[f64]) -> Vec<std::ops::Range<usize>> {
    let ok = |i: usize| lo[i].is_finite() && hi[i].is_finite();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lo.len() {
        if ok(i) {
            let start = i;
            while i < lo.len() && ok(i) {
                i += 1;
            }
            if i - start >= 2 {
                out.push(start..i);
            }
        } else {
            i += 1;
        }
    }
    out
}

/// One row of an interval chart.
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalRow {
    pub label: String,
    pub color: Rgb,
    pub point: f64,
    /// NaN bounds draw the point only.
    pub lo: f64,
    pub hi: f64,
    /// Individual values (seeds) drawn as thin grey ticks.
    pub seeds: Vec<f64>,
}

/// One panel of an interval chart: a metric, its rows, an optional reference line.
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalPanel {
    pub title: String,
    pub xlabel: String,
    pub rows: Vec<IntervalRow>,
    pub reference: Option<f64>,
    /// A fixed x range; else from the data.
    pub x_range: Option<(f64, f64)>,
}

/// Panels side by side sharing the row labels (the rows of every panel must match).
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalChart {
    pub title: String,
    pub subtitle: String,
    pub panels: Vec<IntervalPanel>,
}

/// A data mark of an interval chart, in figure coordinates (points, y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    /// The bar of an interval.
    Bar(Rect),
    /// A vertical segment from `y0` to `y1` at `x`.
    Line {
        x: f64,
        y0: f64,
        y1: f64,
        what: LineMark,
    },
}

/// What a [`Mark::Line`] shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineMark {
    /// A point estimate (dark).
    Point,
    /// One seed's value (grey).
    Seed,
    /// The panel's reference value (dashed).
    Reference,
}

/// One panel of an interval chart as drawn: its plot area, its x axis and the marks inside.
/// Every mark lies inside `rect`: intervals are clipped to the axis range, and points, seeds
/// and the reference line outside it are not drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelLayout {
    pub rect: Rect,
    pub axis: Axis,
    /// Each mark with the colour of its row (the reference line: `None`).
    pub marks: Vec<(Mark, Option<Rgb>)>,
}

/// Where everything of an interval chart goes.
#[derive(Clone, Debug, PartialEq)]
pub struct IntervalLayout {
    pub width: f64,
    pub height: f64,
    pub row_h: f64,
    pub panels: Vec<PanelLayout>,
}

impl IntervalChart {
    /// The panels' plot areas, axes and data marks.
    pub fn layout(&self) -> IntervalLayout {
        let labels: Vec<&str> = self
            .panels
            .first()
            .map(|p| p.rows.iter().map(|r| r.label.as_str()).collect())
            .unwrap_or_default();
        let label_w = labels
            .iter()
            .map(|l| text_width(l, TICK))
            .fold(0.0, f64::max)
            + 14.0;
        let n_rows = labels.len().max(1);
        let row_h = 26.0;
        let pw = if self.panels.len() > 2 { 190.0 } else { 260.0 };
        let gap = 44.0;
        let top = if self.subtitle.is_empty() { 40.0 } else { 54.0 } + TICK + 8.0;
        let left = 16.0 + label_w;
        let ph = row_h * n_rows as f64;
        let width = (left + self.panels.len() as f64 * (pw + gap) + 10.0)
            .max(text_width(&self.subtitle, TICK) + 40.0)
            .max(text_width(&self.title, TITLE) + 40.0);
        let height = top + ph + 54.0;
        let panels = self
            .panels
            .iter()
            .enumerate()
            .map(|(k, panel)| {
                let rect = Rect {
                    x: left + k as f64 * (pw + gap),
                    y: top,
                    w: pw,
                    h: ph,
                };
                let axis = panel_axis(panel);
                let marks = panel_marks(panel, rect, &axis, row_h);
                PanelLayout { rect, axis, marks }
            })
            .collect();
        IntervalLayout {
            width,
            height,
            row_h,
            panels,
        }
    }

    /// Draws the chart.
    pub fn figure(&self) -> Figure {
        let layout = self.layout();
        let mut f = Figure::new(layout.width, layout.height);
        for (panel, pl) in self.panels.iter().zip(&layout.panels) {
            let p = Panel {
                r: pl.rect,
                x: pl.axis.clone(),
                y: Axis::fixed(0.0, panel.rows.len().max(1) as f64, 1),
            };
            draw_axes(&mut f, &p, &panel.xlabel, "", &|v| p.x.label(v), false);
            f.text(
                p.r.x + p.r.w / 2.0,
                p.r.y - 8.0,
                &panel.title,
                LABEL,
                INK,
                Anchor::Middle,
            );
            for (mark, color) in &pl.marks {
                match *mark {
                    Mark::Bar(r) => f.rect(r, color.unwrap_or(SOFT), 0.55),
                    Mark::Line { x, y0, y1, what } => match what {
                        LineMark::Point => f.line((x, y0), (x, y1), INK, 2.2),
                        LineMark::Seed => f.line((x, y0), (x, y1), Rgb(120, 120, 120), 0.9),
                        LineMark::Reference => {
                            f.stroke(vec![(x, y0), (x, y1)], SOFT, 1.0, Some((4.0, 3.0)), None)
                        }
                    },
                }
            }
        }
        if let Some(first) = layout.panels.first() {
            let labels = self.panels[0].rows.iter().map(|r| r.label.as_str());
            for (i, label) in labels.enumerate() {
                let cy = first.rect.y + (i as f64 + 0.5) * layout.row_h;
                f.text(
                    first.rect.x - 10.0,
                    cy + cap_height(TICK) / 2.0,
                    label,
                    TICK,
                    INK,
                    Anchor::End,
                );
            }
        }
        draw_title(&mut f, 0.0, layout.width, &self.title, &self.subtitle);
        f
    }
}

/// The x axis of a panel: its fixed range, or one around every finite value it shows.
fn panel_axis(panel: &IntervalPanel) -> Axis {
    if let Some((a, b)) = panel.x_range {
        return Axis::fixed(a, b, 4);
    }
    let values: Vec<f64> = panel
        .rows
        .iter()
        .flat_map(|r| {
            [r.point, r.lo, r.hi]
                .into_iter()
                .chain(r.seeds.iter().copied())
        })
        .chain(panel.reference)
        .filter(|v| v.is_finite())
        .collect();
    if values.is_empty() {
        return Axis::nice(0.0, 1.0, 4);
    }
    let (a, b) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let pad = ((b - a) * 0.05).max(1e-9);
    Axis::nice(a - pad, b + pad, 4)
}

/// The marks of one panel, each inside `r`: an interval is clipped to the axis range (and not
/// drawn when it lies wholly outside), a bar narrower than 1 point is widened to 1 point but
/// kept inside, and a point, seed or reference value outside the range is left out.
fn panel_marks(
    panel: &IntervalPanel,
    r: Rect,
    axis: &Axis,
    row_h: f64,
) -> Vec<(Mark, Option<Rgb>)> {
    let px = |x: f64| r.x + (x - axis.lo) / (axis.hi - axis.lo) * r.w;
    let inside = |v: f64| v.is_finite() && v >= axis.lo && v <= axis.hi;
    let mut out = Vec::new();
    if let Some(v) = panel.reference.filter(|v| inside(*v)) {
        let what = LineMark::Reference;
        out.push((
            Mark::Line {
                x: px(v),
                y0: r.y,
                y1: r.y + r.h,
                what,
            },
            None,
        ));
    }
    for (i, row) in panel.rows.iter().enumerate() {
        let cy = r.y + (i as f64 + 0.5) * row_h;
        let color = Some(row.color);
        if row.lo.is_finite() && row.hi.is_finite() && row.hi >= axis.lo && row.lo <= axis.hi {
            let (x0, x1) = (px(row.lo.max(axis.lo)), px(row.hi.min(axis.hi)));
            let w = (x1 - x0).max(1.0).min(r.w);
            let x = ((x0 + x1 - w) / 2.0).clamp(r.x, r.x + r.w - w);
            let bar = Rect {
                x,
                y: cy - 0.32 * row_h,
                w,
                h: 0.64 * row_h,
            };
            out.push((Mark::Bar(bar), color));
        }
        let line = |v: f64, half: f64, what: LineMark| Mark::Line {
            x: px(v),
            y0: cy - half * row_h,
            y1: cy + half * row_h,
            what,
        };
        for &s in row.seeds.iter().filter(|s| inside(**s)) {
            out.push((line(s, 0.22, LineMark::Seed), color));
        }
        if inside(row.point) {
            out.push((line(row.point, 0.36, LineMark::Point), color));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_axes() {
        let a = Axis::nice(0.0, 0.93, 5);
        assert_eq!(a.ticks, vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        assert_eq!(a.label(0.6000000000000001), "0.6");
        let b = Axis::nice(0.0, 225_000.0, 6);
        assert_eq!(b.hi, 250_000.0);
        assert_eq!(step_label(225_000.0), "225k");
        assert_eq!(step_label(2_500_000.0), "2.5M");
        assert_eq!(step_label(0.0), "0");
        assert_eq!(Axis::nice(-1.0, 1.0, 4).label(-0.5), "−0.5");
    }

    fn row(point: f64, lo: f64, hi: f64, seeds: &[f64]) -> IntervalRow {
        IntervalRow {
            label: "m".into(),
            color: Rgb(1, 2, 3),
            point,
            lo,
            hi,
            seeds: seeds.to_vec(),
        }
    }

    /// Whether a mark lies inside a rectangle (its geometry: bar corners, segment ends).
    pub(crate) fn mark_inside(m: &Mark, r: &Rect) -> bool {
        let eps = 1e-9;
        let within = |x: f64, y: f64| {
            x >= r.x - eps && x <= r.x + r.w + eps && y >= r.y - eps && y <= r.y + r.h + eps
        };
        match *m {
            Mark::Bar(b) => within(b.x, b.y) && within(b.x + b.w, b.y + b.h),
            Mark::Line { x, y0, y1, .. } => within(x, y0) && within(x, y1),
        }
    }

    #[test]
    fn interval_marks_stay_inside_their_panel() {
        // A 2-seed t-interval of a [0, 1] score (−4.08 to 4.78), seeds at the bounds, an
        // interval wholly outside, a point outside, a zero-width interval at the right edge.
        let rows = vec![
            row(0.349, -4.08, 4.78, &[0.0, 0.697]),
            row(0.5, 1.5, 2.0, &[]),
            row(1.7, f64::NAN, f64::NAN, &[-0.2, 1.2]),
            row(1.0, 1.0, 1.0, &[1.0]),
        ];
        let panel = |x_range| IntervalPanel {
            title: "t".into(),
            xlabel: "x".into(),
            rows: rows.clone(),
            reference: Some(0.5),
            x_range,
        };
        let chart = IntervalChart {
            title: "t".into(),
            subtitle: "s".into(),
            panels: vec![
                panel(Some((0.0, 1.0))),
                panel(Some((0.0, 1.0))),
                panel(None),
            ],
        };
        let layout = chart.layout();
        for (k, p) in layout.panels.iter().enumerate() {
            for (m, _) in &p.marks {
                assert!(
                    mark_inside(m, &p.rect),
                    "panel {k}: {m:?} outside {:?}",
                    p.rect
                );
            }
        }
        // Panels do not overlap, so no mark reaches a neighbour.
        for w in layout.panels.windows(2) {
            assert!(w[0].rect.x + w[0].rect.w < w[1].rect.x);
        }
        let p = &layout.panels[0];
        let bars: Vec<Rect> = p
            .marks
            .iter()
            .filter_map(|(m, _)| match m {
                Mark::Bar(b) => Some(*b),
                _ => None,
            })
            .collect();
        // The clipped interval fills the panel; the one outside is not drawn; the zero-width
        // one is 1 point wide, ending at the right edge.
        assert_eq!(bars.len(), 2, "{bars:?}");
        assert!((bars[0].x - p.rect.x).abs() < 1e-9 && (bars[0].w - p.rect.w).abs() < 1e-9);
        assert!(
            (bars[1].w - 1.0).abs() < 1e-9
                && (bars[1].x + 1.0 - (p.rect.x + p.rect.w)).abs() < 1e-9
        );
        let count = |what: LineMark| {
            p.marks
                .iter()
                .filter(|(m, _)| matches!(m, Mark::Line { what: w, .. } if *w == what))
                .count()
        };
        // Points 0.349, 0.5, 1.0 (1.7 left out); seeds 0, 0.697, 1.0 (−0.2, 1.2 left out).
        assert_eq!(
            (
                count(LineMark::Point),
                count(LineMark::Seed),
                count(LineMark::Reference)
            ),
            (3, 3, 1)
        );
        assert_eq!((p.axis.lo, p.axis.hi), (0.0, 1.0));
        // A panel without a fixed range covers every value.
        let free = &layout.panels[2];
        assert!(
            free.axis.lo <= -4.08 && free.axis.hi >= 4.78,
            "{:?}",
            free.axis
        );
        // The figure draws exactly these marks (one rect or line each) plus axes and text.
        let svg = chart.figure().to_svg();
        assert!(svg.starts_with("<svg"));
    }
}
