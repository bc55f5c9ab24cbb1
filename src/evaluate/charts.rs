//! Charts of error against cost, drawn with plotters into SVG and PNG: one line per method
//! through its ladder (in rung order), its Pareto frontier drawn thick with filled markers,
//! rungs off the frontier hollow, the target errors as grey lines.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::frontier::{Point, frontier, short};
use crate::error::{Error, Result};
use crate::output;

/// One method's points through its ladder.
#[derive(Clone, Debug)]
pub struct Series {
    /// Method name (the legend).
    pub name: String,
    /// (cost, error) per successful rung, in ladder order.
    pub points: Vec<Point>,
}

/// A log–log chart of error against cost.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Caption.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// One series per method.
    pub series: Vec<Series>,
    /// Target errors, drawn as horizontal lines.
    pub targets: Vec<f64>,
}

/// Pixel size of the charts.
pub const SIZE: (u32, u32) = (800, 520);

/// The font every chart's text uses: DejaVu Sans, built in, so the PNGs look the same on
/// every machine (the SVGs name `sans-serif`).
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is built in and valid; should registering fail, text is left out.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Colour of series `i`, distinct for the first ten.
pub fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// A log axis range around `values` (positive), a little wider than they are.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    let pad = ((hi / lo).log10() * 0.08).max(0.15);
    (lo / 10f64.powf(pad), hi * 10f64.powf(pad))
}

/// The series' usable points (positive, finite).
fn usable(s: &Series) -> Vec<(f64, f64)> {
    s.points
        .iter()
        .filter(|p| p.cost.is_finite() && p.cost > 0.0 && p.error.is_finite() && p.error > 0.0)
        .map(|p| (p.cost, p.error))
        .collect()
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let xs = chart.series.iter().flat_map(usable).map(|p| p.0);
    let (x0, x1) = log_range(xs);
    let ys = chart
        .series
        .iter()
        .flat_map(usable)
        .map(|p| p.1)
        .chain(chart.targets.iter().copied());
    let (y0, y1) = log_range(ys);
    // Room above the data for the legend (upper right): the top third of the chart.
    let y1 = y1 * (y1 / y0).powf(0.5);
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
    c.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .x_labels(6)
        .y_labels(8)
        .x_label_formatter(&|v| short(*v))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let grey = RGBColor(150, 150, 150);
    for &t in &chart.targets {
        c.draw_series(DashedLineSeries::new(
            [(x0, t), (x1, t)],
            6,
            4,
            grey.stroke_width(1),
        ))?;
    }
    for (i, s) in chart.series.iter().enumerate() {
        let col = colour(i);
        let points = usable(s);
        if points.is_empty() {
            continue;
        }
        let on: Vec<usize> = frontier(&s.points);
        c.draw_series(LineSeries::new(points.clone(), col.stroke_width(1)))?
            .label(s.name.as_str())
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (22, 0)], col.stroke_width(3))
                    + Circle::new((11, 0), 4, col.filled())
            });
        let front: Vec<(f64, f64)> = on
            .iter()
            .map(|&j| (s.points[j].cost, s.points[j].error))
            .collect();
        c.draw_series(LineSeries::new(front.clone(), col.stroke_width(3)))?;
        c.draw_series(front.iter().map(|&p| Circle::new(p, 5, col.filled())))?;
        let off: Vec<(f64, f64)> = (0..s.points.len())
            .filter(|j| !on.contains(j))
            .map(|j| (s.points[j].cost, s.points[j].error))
            .filter(|p| p.0 > 0.0 && p.1 > 0.0 && p.0.is_finite() && p.1.is_finite())
            .collect();
        c.draw_series(
            off.iter()
                .map(|&p| Circle::new(p, 5, ShapeStyle::from(&WHITE).filled()) as Circle<_, _>),
        )?;
        c.draw_series(off.iter().map(|&p| Circle::new(p, 5, col.stroke_width(2))))?;
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()
}

fn failed(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: format!("drawing the chart: {e}"),
    }
}

/// Draw `chart` into `<stem>.svg` and `<stem>.png`.
pub fn write(chart: &Chart, stem: &Path) -> Result<()> {
    register_font();
    let svg_path = stem.with_extension("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, chart).map_err(|e| failed(&svg_path, e))?;
    }
    output::write_atomic(&svg_path, |w| {
        use std::io::Write;
        w.write_all(svg.as_bytes())
            .map_err(|e| Error::io(&svg_path, e))
    })?;
    let png_path = stem.with_extension("png");
    let mut rgb = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(&root, chart).map_err(|e| failed(&png_path, e))?;
    }
    output::write_png_rgb8(&png_path, SIZE.0, SIZE.1, &rgb)
}
