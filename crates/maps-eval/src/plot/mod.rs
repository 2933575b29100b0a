//! Figures without a plotting dependency: primitives written as SVG or rasterised to PNG with
//! the embedded font ([`figure`], [`text`]), and the report's chart types ([`charts`]).

pub mod charts;
pub mod figure;
pub mod text;

pub use charts::{
    method_color, IntervalChart, IntervalLayout, IntervalPanel, IntervalRow, LineChart, LineMark,
    Mark, PanelLayout, Series,
};
pub use figure::{encode_png, Anchor, Figure, Rect, Rgb};
