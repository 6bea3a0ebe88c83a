//! Figures in the style of the article's: labelled axes with units, one line per algorithm, 95% confidence bars
//! (clipped at zero for non-negative values), a legend that draws each line as it is drawn (thick, dashed), a note
//! under the plot saying what the bars are and over how many runs, rendered to PNG and SVG without system fonts
//! (DejaVu Sans is embedded).

use crate::journal::atomic_write;
use anyhow::{Context, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::element::ErrorBar;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

/// The font family name the figures use.
const FONT: &str = "sans-serif";

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid TrueType; if registration failed the text would be missing, not wrong.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// One line of a chart: points `(x, y, ci95)`; the confidence half-width may be 0 (no bar drawn).
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points in increasing x.
    pub points: Vec<(f64, f64, f64)>,
    /// Draw the line thick (the article draws its own algorithm thick).
    pub thick: bool,
    /// Dashed line (drawn as markers joined by short segments).
    pub dashed: bool,
}

/// A line chart with confidence bars.
#[derive(Clone, Debug)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Optional vertical marker (for example the kidnapping step).
    pub marker_x: Option<f64>,
    /// A line under the plot: what the bars are and over how many runs (see [`bars_note`]); empty for none.
    pub note: String,
}

/// The usual figure note: "bars: 95% confidence intervals of the mean (Student's t), n = … runs per point".
pub fn bars_note(runs: usize) -> String {
    format!("bars: 95% confidence intervals of the mean (Student's t), n = {runs} runs per point")
}

/// A long series made readable: the largest `y` in each window `[k·width, (k + 1)·width)` of `x`, drawn at the
/// window's centre, for points in increasing `x`; no bars. On a logarithmic axis pass `floor` > 0 (values below it
/// are drawn at it).
pub fn window_maxima(points: &[(f64, f64)], width: f64, floor: f64) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for &(x, y) in points {
        let centre = ((x / width).floor() + 0.5) * width;
        match out.last_mut() {
            Some(last) if last.0 == centre => last.1 = last.1.max(y),
            _ => out.push((centre, y.max(floor), 0.0)),
        }
    }
    out
}

/// The lower end of a confidence bar: clipped at zero for a non-negative value (errors, times and counts cannot
/// be negative), at 5% of the value on a logarithmic axis.
fn bar_low(y: f64, ci: f64, log_y: bool) -> f64 {
    if log_y {
        (y - ci).max(y * 0.05)
    } else if y >= 0.0 {
        (y - ci).max(0.0)
    } else {
        y - ci
    }
}

/// Tick labels: integers without decimals, other values with the digits they need (at most four).
fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return String::new();
    }
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{}", v.round() as i64);
    }
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(213, 94, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
];

impl LineChart {
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let mut x = (f64::INFINITY, f64::NEG_INFINITY);
        let mut y = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &self.series {
            for &(px, py, ci) in &s.points {
                if px.is_finite() {
                    x = (x.0.min(px), x.1.max(px));
                }
                if py.is_finite() {
                    let lo = if self.log_y { py } else { bar_low(py, ci.max(0.0), false) };
                    y = (y.0.min(lo), y.1.max(py + ci.max(0.0)));
                }
            }
        }
        if !x.0.is_finite() {
            x = (0.0, 1.0);
        }
        if !y.0.is_finite() {
            y = (0.0, 1.0);
        }
        if x.1 <= x.0 {
            x.1 = x.0 + 1.0;
        }
        if self.log_y {
            y.0 = (y.0 * 0.8).max(1e-9);
            y.1 = (y.1 * 1.25).max(y.0 * 10.0);
        } else {
            y.0 = y.0.min(0.0);
            y.1 = if y.1 > y.0 { y.1 * 1.05 } else { y.0 + 1.0 };
        }
        if self.log_x {
            x.0 = x.0.max(1e-12);
        }
        (x, y)
    }

    /// Renders the chart as a PNG of `width × height` pixels into `path` (atomically).
    pub fn save_png(&self, path: &Path, width: u32, height: u32) -> Result<()> {
        register_fonts();
        let mut buf = vec![255u8; (width * height * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
            self.draw_any(&root)?;
            root.present().map_err(|e| anyhow::anyhow!("rendering {}: {e}", path.display()))?;
        }
        let img = image::RgbImage::from_raw(width, height, buf).context("image buffer has the wrong size")?;
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
        atomic_write(path, &png).with_context(|| format!("writing {}", path.display()))
    }

    /// Renders the chart as SVG into `path` (atomically).
    pub fn save_svg(&self, path: &Path, width: u32, height: u32) -> Result<()> {
        register_fonts();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
            self.draw_any(&root)?;
            root.present().map_err(|e| anyhow::anyhow!("rendering {}: {e}", path.display()))?;
        }
        atomic_write(path, svg.as_bytes()).with_context(|| format!("writing {}", path.display()))
    }

    fn draw_any<DB: DrawingBackend>(&self, root: &DrawingArea<DB, plotters::coord::Shift>) -> Result<()> {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing chart: {e}");
        root.fill(&WHITE).map_err(err)?;
        let plot = if self.note.is_empty() {
            root.clone()
        } else {
            let (_, height) = root.dim_in_pixel();
            let (plot, note) = root.split_vertically(height.saturating_sub(26));
            note.draw_text(&self.note, &(FONT, 13).into_font().color(&RGBColor(80, 80, 80)), (14, 4)).map_err(err)?;
            plot
        };
        let ((x0, x1), (y0, y1)) = self.ranges();
        match (self.log_x, self.log_y) {
            (false, false) => self.draw(&plot, x0..x1, y0..y1),
            (true, false) => self.draw(&plot, (x0..x1).log_scale(), y0..y1),
            (false, true) => self.draw(&plot, x0..x1, (y0..y1).log_scale()),
            (true, true) => self.draw(&plot, (x0..x1).log_scale(), (y0..y1).log_scale()),
        }
    }

    fn draw<DB, X, Y>(&self, root: &DrawingArea<DB, plotters::coord::Shift>, xs: X, ys: Y) -> Result<()>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing chart: {e}");
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT, 22).into_font())
            .margin(14)
            .margin_right(36)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(xs, ys)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .draw()
            .map_err(err)?;
        if let Some(mx) = self.marker_x {
            let (ylo, yhi) = self.ranges().1;
            chart
                .draw_series(LineSeries::new([(mx, ylo), (mx, yhi)], RGBColor(160, 160, 160).stroke_width(1)))
                .map_err(err)?;
        }
        for (k, s) in self.series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let width = if s.thick { 3 } else { 1 };
            let pts: Vec<(f64, f64)> =
                s.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|p| (p.0, p.1)).collect();
            let style = color.stroke_width(width);
            let anno = if s.dashed {
                chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled()))).map_err(err)?;
                chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, style)).map_err(err)?
            } else {
                chart.draw_series(LineSeries::new(pts.clone(), style)).map_err(err)?
            };
            // The legend draws the line as the plot does: two segments, with a gap between them when dashed.
            let gap = if s.dashed { 4 } else { 0 };
            anno.label(&s.name).legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (8, 0)], color.stroke_width(width))
                    + PathElement::new(vec![(8 + gap, 0), (20, 0)], color.stroke_width(width))
            });
            let bars: Vec<_> = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2 > 0.0)
                .map(|&(x, y, ci)| {
                    ErrorBar::new_vertical(x, bar_low(y, ci, self.log_y), y, y + ci, color.stroke_width(1), 6)
                })
                .collect();
            chart.draw_series(bars).map_err(err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

/// How a legend entry of a picture is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    /// A small dot (particles, scan end points).
    Dot,
    /// A disc (a pose).
    Disc,
    /// A line segment (a path).
    Line,
}

/// What [`overlay`] draws over a picture: a legend in the top-left corner, a scale bar in the bottom-left corner
/// and a stamp (step, time) in the top-right corner, each on a white box so it reads over any map.
#[derive(Clone, Debug, Default)]
pub struct Overlay {
    /// Legend entries: label, colour, mark.
    pub legend: Vec<(String, [u8; 3], Mark)>,
    /// Pixels per metre of the picture (no scale bar when not positive or not finite).
    pub pixels_per_metre: f64,
    /// Text for the top-right corner (empty: none).
    pub stamp: String,
}

/// The scale bar's length: the longest of 1, 2, 5 × 10ᵏ metres that fits in `max_px` pixels.
fn scale_bar_metres(pixels_per_metre: f64, max_px: f64) -> Option<f64> {
    if !(pixels_per_metre.is_finite() && pixels_per_metre > 0.0 && max_px >= 1.0) {
        return None;
    }
    let max_m = max_px / pixels_per_metre;
    let decade = 10f64.powf(max_m.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|f| f * decade).find(|&m| m <= max_m)
}

/// Draws `overlay` onto an RGB picture (`buf`: `width × height × 3` bytes, row-major), in place. Text uses the
/// embedded font; the font grows with the picture (12 px up to 600 px wide, then proportionally).
pub fn overlay(buf: &mut [u8], width: u32, height: u32, overlay: &Overlay) -> Result<()> {
    if buf.len() != (width as usize) * (height as usize) * 3 {
        anyhow::bail!("picture buffer of {} bytes for {width} × {height} pixels", buf.len());
    }
    if width < 120 || height < 80 {
        // Too small for readable text: leave the picture as it is.
        return Ok(());
    }
    register_fonts();
    let root = BitMapBackend::with_buffer(buf, (width, height)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing the picture's legend: {e}");
    let size = (12.0 * (f64::from(width) / 600.0).max(1.0)).round() as i32;
    let font = (FONT, size).into_font().color(&BLACK);
    let box_style = ShapeStyle { color: WHITE.mix(0.85), filled: true, stroke_width: 0 };
    let frame = ShapeStyle { color: RGBColor(90, 90, 90).to_rgba(), filled: false, stroke_width: 1 };
    let text_width = |t: &str| root.estimate_text_size(t, &font).map(|(w, _)| w as i32).unwrap_or(0);
    let pad = size / 2;
    if !overlay.legend.is_empty() {
        let row = size + pad;
        let widest = overlay.legend.iter().map(|(l, _, _)| text_width(l)).max().unwrap_or(0);
        let (x0, y0) = (pad, pad);
        let (x1, y1) = (x0 + 3 * pad + 2 * size + widest, y0 + pad + row * overlay.legend.len() as i32);
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], box_style)).map_err(err)?;
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], frame)).map_err(err)?;
        for (k, (label, [r, g, b], mark)) in overlay.legend.iter().enumerate() {
            let c = RGBColor(*r, *g, *b);
            let (mx, my) = (x0 + pad + size, y0 + pad + row * k as i32 + size / 2);
            match mark {
                Mark::Dot => root.draw(&Circle::new((mx, my), (size / 6).max(2), c.filled())).map_err(err)?,
                Mark::Disc => root.draw(&Circle::new((mx, my), (size / 3).max(3), c.filled())).map_err(err)?,
                Mark::Line => root
                    .draw(&PathElement::new(vec![(mx - size, my), (mx + size, my)], c.stroke_width(2)))
                    .map_err(err)?,
            }
            root.draw_text(label, &font, (mx + size + pad, my - size / 2)).map_err(err)?;
        }
    }
    let (w, h) = (width as i32, height as i32);
    if let Some(metres) = scale_bar_metres(overlay.pixels_per_metre, f64::from(width) / 4.0) {
        let px = (metres * overlay.pixels_per_metre).round() as i32;
        let label = if metres >= 1.0 { format!("{metres:.0} m") } else { format!("{:.0} cm", metres * 100.0) };
        let (x0, y1) = (pad, h - pad);
        let y0 = y1 - 2 * size - 2 * pad;
        let x1 = x0 + 2 * pad + px.max(text_width(&label));
        root.draw(&Rectangle::new([(x0, y0), (x1, y1)], box_style)).map_err(err)?;
        let bar_y = y1 - pad - size / 3;
        root.draw(&Rectangle::new([(x0 + pad, bar_y - size / 4), (x0 + pad + px, bar_y)], BLACK.filled()))
            .map_err(err)?;
        root.draw_text(&label, &font, (x0 + pad, y0 + pad / 2)).map_err(err)?;
    }
    if !overlay.stamp.is_empty() {
        let tw = text_width(&overlay.stamp);
        let (x1, y0) = (w - pad, pad);
        let x0 = x1 - tw - 2 * pad;
        root.draw(&Rectangle::new([(x0, y0), (x1, y0 + size + pad)], box_style)).map_err(err)?;
        root.draw_text(&overlay.stamp, &font, (x0 + pad, y0 + pad / 2)).map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn scale_bars_are_round_lengths_that_fit() {
        assert_eq!(scale_bar_metres(20.0, 150.0), Some(5.0)); // 7.5 m fit: 5 m
        assert_eq!(scale_bar_metres(20.0, 50.0), Some(2.0)); // 2.5 m fit: 2 m
        assert_eq!(scale_bar_metres(200.0, 150.0), Some(0.5));
        assert_eq!(scale_bar_metres(1.0, 150.0), Some(100.0));
        assert_eq!(scale_bar_metres(0.0, 150.0), None);
        assert_eq!(scale_bar_metres(f64::NAN, 150.0), None);
    }

    #[test]
    fn overlays_draw_in_their_corners_and_leave_the_rest() {
        let (w, h) = (400u32, 300u32);
        let grey = 128u8;
        let mut buf = vec![grey; (w * h * 3) as usize];
        let o = Overlay {
            legend: vec![("particles".into(), [220, 30, 30], Mark::Dot), ("path".into(), [240, 140, 0], Mark::Line)],
            pixels_per_metre: 20.0,
            stamp: "step 12".into(),
        };
        overlay(&mut buf, w, h, &o).unwrap();
        let changed = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (y0..y1).any(|y| (x0..x1).any(|x| buf[((y * w + x) * 3) as usize] != grey))
        };
        assert!(changed(0, 120, 0, 60), "legend");
        assert!(changed(0, 150, h - 50, h), "scale bar");
        assert!(changed(w - 100, w, 0, 30), "stamp");
        assert!(!changed(150, 300, 100, 200), "the middle stays untouched");
        // The legend's particle dot is drawn in its colour.
        assert!((0..60).any(|y| (0..60).any(|x| buf[((y * w + x) * 3) as usize..][..3] == [220, 30, 30])));
        // A wrong buffer size is refused.
        assert!(overlay(&mut buf[..10], w, h, &o).is_err());
    }

    use super::*;

    #[test]
    fn window_maxima_keep_the_largest_value_of_each_window() {
        let points = [(0.0, 1.0), (1.0, 3.0), (4.9, 2.0), (5.0, 0.5), (12.0, 0.0), (13.0, 7.0)];
        let w = window_maxima(&points, 5.0, 0.1);
        assert_eq!(w, vec![(2.5, 3.0, 0.0), (7.5, 0.5, 0.0), (12.5, 7.0, 0.0)]);
        assert_eq!(window_maxima(&[(1.0, 0.0)], 2.0, 0.1), vec![(1.0, 0.1, 0.0)]);
        assert!(window_maxima(&[], 1.0, 0.0).is_empty());
    }

    #[test]
    fn charts_render_to_png_and_svg() {
        let guard = tempfile::Builder::new().prefix("mcl-sim-plot-").tempdir().unwrap();
        let dir = guard.path();
        for (log_x, log_y) in [(false, false), (true, false), (true, true)] {
            let chart = LineChart {
                title: "test".into(),
                x_label: "noise [%]".into(),
                y_label: "error [cm]".into(),
                series: vec![
                    Series {
                        name: "a".into(),
                        points: vec![(1.0, 10.0, 2.0), (10.0, 20.0, 1.0)],
                        thick: true,
                        dashed: false,
                    },
                    Series {
                        name: "b".into(),
                        points: vec![(1.0, 5.0, 0.0), (10.0, 50.0, 3.0)],
                        thick: false,
                        dashed: true,
                    },
                ],
                log_x,
                log_y,
                marker_x: Some(5.0),
                note: bars_note(7),
            };
            let png = dir.join("c.png");
            chart.save_png(&png, 640, 480).unwrap();
            let img = image::open(&png).unwrap();
            assert_eq!((img.width(), img.height()), (640, 480));
            // Something other than white was drawn.
            assert!(img.to_rgb8().pixels().any(|p| p.0 != [255, 255, 255]));
            let svg = dir.join("c.svg");
            chart.save_svg(&svg, 640, 480).unwrap();
            let text = std::fs::read_to_string(&svg).unwrap();
            assert!(text.contains("<svg") && text.contains("noise [%]"));
            assert!(text.contains("n = 7 runs per point"), "the note is drawn");
        }
    }

    #[test]
    fn ticks_and_bars() {
        assert_eq!(tick_label(100.0), "100");
        assert_eq!(tick_label(-20.0), "-20");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(1.0 / 3.0), "0.3333");
        assert_eq!(bar_low(3.0, 5.0, false), 0.0);
        assert_eq!(bar_low(-3.0, 5.0, false), -8.0);
        assert_eq!(bar_low(10.0, 2.0, false), 8.0);
        assert!((bar_low(10.0, 20.0, true) - 0.5).abs() < 1e-12);
    }
}
