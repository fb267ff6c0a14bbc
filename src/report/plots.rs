//! Plots, as PNG for people and SVG for papers, drawn by `plotters`.
//!
//! A chart implements [`Chart`] once, generically over the drawing backend, and
//! [`render`] draws it on both backends and writes both files atomically.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{write_atomic, write_error};
use crate::error::Result;
use crate::model::ModelResult;

/// Result of drawing on a backend.
pub type DrawResult<DB> =
    std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Something that can be drawn on any plotters backend.
pub trait Chart {
    /// Draws the chart on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Draws `chart` into `<stem>.png` and `<stem>.svg` in `dir`.
///
/// The PNG is drawn into memory and encoded as plotters' own encoder does (fast
/// deflate, adaptive filters: the same bytes), then written like every other report
/// file: to a temporary file, synced, renamed.
pub fn render(chart: &impl Chart, dir: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
    let png = dir.join(format!("{stem}.png"));
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|_| chart.draw(&root))
            .and_then(|_| root.present())
            .map_err(|e| write_error(&png, e))?;
    }
    write_atomic(&png, |w| {
        let mut encoder = png::Encoder::new(w, size.0, size.1);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        encoder
            .write_header()
            .and_then(|mut writer| writer.write_image_data(&pixels))
            .map_err(std::io::Error::other)
    })?;

    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|_| chart.draw(&root))
            .and_then(|_| root.present())
            .map_err(|e| write_error(&svg_path, e))?;
    }
    write_atomic(&svg_path, |w| w.write_all(svg.as_bytes()))
}

/// A polyline through `points` as separate two-point segments. Drawn as one thick
/// line, plotters' bitmap backend mitres its joins, and where a path turns back on
/// itself (a centroid jumping back a few centimetres for a frame) the mitre shoots
/// a spike across the whole chart; segments have no joins.
pub fn segments<Coord: Clone + 'static>(
    points: &[Coord],
    style: ShapeStyle,
) -> impl Iterator<Item = PathElement<Coord>> + '_ {
    points
        .windows(2)
        .map(move |w| PathElement::new(vec![w[0].clone(), w[1].clone()], style))
}

/// The corner of a chart's plotting area (`x`, `y`: its data ranges; `area_px`: its
/// size in pixels) where a legend of `lines` entries, the longest `chars` characters,
/// covers the fewest of `points` (data coordinates): upper right, upper left, lower
/// right, lower left, the first of them on a tie. The legend's size is estimated
/// from plotters' default label font (about 7 px a character, 20 px a line).
pub fn legend_corner(
    points: impl IntoIterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
    area_px: (u32, u32),
    lines: usize,
    chars: usize,
) -> SeriesLabelPosition {
    let fx = ((chars as f64 * 7.0 + 50.0) / area_px.0.max(1) as f64).min(1.0);
    let fy = ((lines as f64 * 20.0 + 20.0) / area_px.1.max(1) as f64).min(1.0);
    let (left, right) = (x.0 + fx * (x.1 - x.0), x.1 - fx * (x.1 - x.0));
    let (low, high) = (y.0 + fy * (y.1 - y.0), y.1 - fy * (y.1 - y.0));
    let mut counts = [0usize; 4];
    for (px, py) in points {
        let (l, r, b, t) = (px <= left, px >= right, py <= low, py >= high);
        counts[0] += usize::from(r && t);
        counts[1] += usize::from(l && t);
        counts[2] += usize::from(r && b);
        counts[3] += usize::from(l && b);
    }
    let corners = [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ];
    let best = (0..4).min_by_key(|&k| counts[k]).unwrap_or(0);
    corners[best].clone()
}

/// Colours of actuators 1, 2, 3.
const ACTUATOR_COLOURS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// The paper's Fig. 7: actuator length changes over one period, one panel per section.
pub struct JointsChart<'a> {
    /// The model run.
    pub result: &'a ModelResult,
    /// Metres → output units.
    pub scale: f64,
    /// Output unit symbol.
    pub units: &'a str,
    /// Title line.
    pub title: String,
}

impl Chart for JointsChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let steps = &self.result.steps;
        let sections = self.result.geometry.sections;
        let (title_area, body) = root.split_vertically(40);
        title_area.titled(&self.title, ("sans-serif", 22))?;
        let cols = if sections > 1 { 2 } else { 1 };
        let rows = sections.div_ceil(cols);
        let panels = body.split_evenly((rows, cols));
        let extent = steps
            .iter()
            .flat_map(|s| s.joints.iter().flat_map(|q| q.lengths()))
            .fold(0.0f64, |m, l| m.max(l.abs()))
            * self.scale;
        let extent = if extent > 0.0 { extent * 1.1 } else { 1.0 };
        // One period; with a gait, the curve is closed by repeating step 0 at t/T = 1.
        let periodic = self.result.gait.is_some();
        let x_max = if periodic {
            1.0
        } else {
            steps.last().map_or(1.0, |s| s.phase).max(1e-9)
        };
        for (i, panel) in panels.iter().enumerate().take(sections) {
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("Section {}", i + 1), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..x_max, -extent..extent)?;
            chart
                .configure_mesh()
                .x_desc("t / T")
                .y_desc(format!("length change ({})", self.units))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            for (j, colour) in ACTUATOR_COLOURS.iter().enumerate() {
                let mut points: Vec<(f64, f64)> = steps
                    .iter()
                    .map(|s| (s.phase, s.joints[i].lengths()[j] * self.scale))
                    .collect();
                if periodic {
                    if let Some(first) = steps.first() {
                        points.push((1.0, first.joints[i].lengths()[j] * self.scale));
                    }
                }
                chart
                    .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
                    .label(format!("l{}{}", i + 1, j + 1))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                chart.draw_series(points.iter().map(|&p| Circle::new(p, 2, colour.filled())))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
        Ok(())
    }
}

/// The paper's Figs. 5B / 6B: fitted body shapes (thick, coloured by phase) over the
/// target curves (thin grey), in the base frame {O_b}, in 3D and seen along x_b.
pub struct ShapesChart<'a> {
    /// The model run.
    pub result: &'a ModelResult,
    /// Metres → output units.
    pub scale: f64,
    /// Output unit symbol.
    pub units: &'a str,
    /// Title line.
    pub title: String,
}

/// A colour for phase t/T along a blue → red ramp.
fn phase_colour(phase: f64) -> RGBColor {
    let t = phase.clamp(0.0, 1.0);
    let hsl = HSLColor(0.66 * (1.0 - t), 0.75, 0.45);
    let (r, g, b) = hsl.rgb();
    RGBColor(r, g, b)
}

impl Chart for ShapesChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let steps = &self.result.steps;
        let s = self.scale;
        let all = steps
            .iter()
            .flat_map(|st| st.fit.iter().chain(st.targets.iter().flatten()))
            .map(|p| [p.x * s, p.y * s, p.z * s]);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in all {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        // Equal scales on every axis: a cube around the points.
        let half = (0..3)
            .map(|k| hi[k] - lo[k])
            .fold(0.0f64, f64::max)
            .max(1e-9)
            / 2.0
            * 1.05;
        let range = |k: usize| {
            let mid = (lo[k] + hi[k]) / 2.0;
            (mid - half)..(mid + half)
        };
        let (title_area, body) = root.split_vertically(40);
        title_area.titled(&self.title, ("sans-serif", 22))?;
        let (left, right) = body.split_horizontally(body.dim_in_pixel().0 * 3 / 5);

        let mut chart = ChartBuilder::on(&left)
            .caption(
                format!(
                    "3D in the base frame {{O_b}} ({}); vertical axis: y_b",
                    self.units
                ),
                ("sans-serif", 16),
            )
            .margin(30)
            .build_cartesian_3d(range(0), range(1), range(2))?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.6;
            pb.pitch = 0.35;
            pb.scale = 0.85;
            pb.into_matrix()
        });
        chart
            .configure_axes()
            .light_grid_style(RGBColor(230, 230, 230))
            .max_light_lines(3)
            .draw()?;
        for st in steps {
            if let Some(targets) = &st.targets {
                chart.draw_series(LineSeries::new(
                    targets.iter().map(|p| (p.x * s, p.y * s, p.z * s)),
                    RGBColor(150, 150, 150).stroke_width(1),
                ))?;
            }
        }
        for st in steps {
            chart.draw_series(LineSeries::new(
                st.fit.iter().map(|p| (p.x * s, p.y * s, p.z * s)),
                phase_colour(st.phase).stroke_width(3),
            ))?;
        }

        let mut side = ChartBuilder::on(&right)
            .caption("seen along x_b: y_b against z_b", ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(range(2), range(1))?;
        side.configure_mesh()
            .x_desc(format!("z_b ({})", self.units))
            .y_desc(format!("y_b ({})", self.units))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for st in steps {
            if let Some(targets) = &st.targets {
                side.draw_series(LineSeries::new(
                    targets.iter().map(|p| (p.z * s, p.y * s)),
                    RGBColor(150, 150, 150).stroke_width(1),
                ))?;
            }
        }
        for st in steps {
            side.draw_series(LineSeries::new(
                st.fit.iter().map(|p| (p.z * s, p.y * s)),
                phase_colour(st.phase).stroke_width(2),
            ))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Red pixels of a 200 × 200 bitmap with `draw` drawn on it.
    fn red_pixels<F>(draw: F) -> Vec<(usize, usize)>
    where
        F: for<'a, 'b> Fn(
            &'b DrawingArea<BitMapBackend<'a>, Shift>,
        ) -> DrawResult<BitMapBackend<'a>>,
    {
        let mut buffer = vec![255u8; 200 * 200 * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buffer, (200, 200)).into_drawing_area();
            draw(&root).expect("drawn");
            root.present().expect("presented");
        }
        buffer
            .chunks(3)
            .enumerate()
            .filter(|(_, p)| p[0] > 150 && p[1] < 100 && p[2] < 100)
            .map(|(i, _)| (i % 200, i / 200))
            .collect()
    }

    #[test]
    fn a_path_that_turns_back_is_drawn_without_a_spike() {
        // Out along a line and straight back over it, thick: every red pixel lies
        // within a few pixels of the path (x 50–100, y about 100).
        let path = vec![(50, 100), (100, 101), (60, 100), (90, 99)];
        let style = RED.stroke_width(2);
        let near = |(x, y): (usize, usize)| (46..=104).contains(&x) && (95..=106).contains(&y);
        // (Drawn as one polyline, the same path put 108 pixels off it, measured with
        // plotters 0.3.7: the spike this guards against.)
        let split = red_pixels(|root| {
            for segment in segments(&path, style) {
                root.draw(&segment)?;
            }
            Ok(())
        });
        assert!(
            !split.is_empty() && split.iter().all(|&p| near(p)),
            "{split:?}"
        );
    }

    #[test]
    fn a_legend_goes_to_the_corner_the_data_leave_free() {
        let range = ((0.0, 10.0), (0.0, 10.0));
        let at = |points: &[(f64, f64)]| {
            legend_corner(points.iter().copied(), range.0, range.1, (800, 400), 3, 20)
        };
        // Nothing drawn, or nothing in any corner: upper right.
        assert_eq!(at(&[]), SeriesLabelPosition::UpperRight);
        assert_eq!(at(&[(5.0, 5.0)]), SeriesLabelPosition::UpperRight);
        // A curve along the top: a lower corner, the right one first.
        let top: Vec<(f64, f64)> = (0..=100).map(|k| (k as f64 / 10.0, 9.5)).collect();
        assert_eq!(at(&top), SeriesLabelPosition::LowerRight);
        // Points in three corners: the fourth.
        let three = [(9.9, 9.9), (0.1, 9.9), (9.9, 0.1)];
        assert_eq!(at(&three), SeriesLabelPosition::LowerLeft);
    }
}
