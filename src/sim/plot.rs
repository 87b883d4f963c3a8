//! The paper's figures from one or more runs (Figures 5-9 of the paper): yaw rate against its
//! reference, body sideslip, rho2_max, and the path with the cones (or, without a course, the
//! steering-wheel angle). SVG or PNG by the file's extension; several runs overlay in one
//! figure, as the paper compares its controllers.

use std::ops::Range;
use std::path::Path as FsPath;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::driver::Path;
use super::scenario::Course;
use super::trace::TraceRow;

/// A figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The extension is neither .svg nor .png.
    #[error("unknown figure format `{0}` (use .svg or .png)")]
    Format(String),
    /// Nothing to draw.
    #[error("no data to draw")]
    Empty,
    /// The drawing backend failed (file, font).
    #[error("{0}")]
    Backend(String),
}

/// A figure file's format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FigureFormat {
    /// `.svg`
    Svg,
    /// `.png`
    Png,
}

impl FigureFormat {
    /// The format `file`'s extension names (any case); callers check it before a long run
    /// so that a bad name fails at once, not after the work.
    pub fn of(file: &FsPath) -> Result<Self, PlotError> {
        let ext = file
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "svg" => Ok(Self::Svg),
            "png" => Ok(Self::Png),
            other => Err(PlotError::Format(other.to_string())),
        }
    }
}

/// One run to draw.
#[derive(Clone, Copy, Debug)]
pub struct PlotRun<'a> {
    /// Legend label (the controller).
    pub label: &'a str,
    /// Its trace.
    pub rows: &'a [TraceRow],
}

fn color_of(label: &str, k: usize) -> RGBColor {
    match label {
        "off" => RGBColor(200, 40, 40),
        "nonpredictive" => RGBColor(30, 90, 200),
        "mpc" => RGBColor(20, 140, 60),
        "mpc-coupled" => RGBColor(150, 60, 180),
        _ => {
            let (r, g, b) = Palette99::pick(k).to_rgba().rgb();
            RGBColor(r, g, b)
        }
    }
}

/// Plot at most this many points per series (10 ms at the 5 ms trace rate for 8 s runs),
/// which keeps an SVG small without changing what the eye sees.
const MAX_POINTS: usize = 800;

fn every(rows: &[TraceRow]) -> impl Iterator<Item = &TraceRow> + Clone {
    let k = rows.len().div_ceil(MAX_POINTS).max(1);
    rows.iter().step_by(k)
}

fn be<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Backend(e.to_string())
}

/// Range of `f` over every row of every run, padded by 5 % (and never empty).
fn range(runs: &[PlotRun], f: impl Fn(&TraceRow) -> f64, extra: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for r in runs {
        for row in r.rows {
            let v = f(row);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    for &v in extra {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// The chart of one panel, on f64 axes.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A panel with the figure's common frame (caption, margins, axis labels, light mesh), so
/// that all four look alike.
fn panel<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    x: Range<f64>,
    y: Range<f64>,
) -> Result<Chart<'a, DB>, PlotError>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(x, y)
        .map_err(be)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(be)?;
    Ok(chart)
}

/// One line per run in its controller's colour, drawn last so it lies over the reference
/// lines, then the legend.
fn draw_runs<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    runs: &[PlotRun],
    point: impl Fn(&TraceRow) -> (f64, f64),
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    for (k, run) in runs.iter().enumerate() {
        let c = color_of(run.label, k);
        chart
            .draw_series(LineSeries::new(
                every(run.rows).map(&point),
                c.stroke_width(2),
            ))
            .map_err(be)?
            .label(run.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(be)?;
    Ok(())
}

fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    runs: &[PlotRun],
    f: impl Fn(&TraceRow) -> f64 + Copy,
    reference: Option<&dyn Fn(&TraceRow) -> f64>,
    limit_line: Option<f64>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let t_max = runs
        .iter()
        .filter_map(|r| r.rows.last().map(|x| x.t_s))
        .fold(0.0, f64::max)
        .max(0.01);
    let mut extra: Vec<f64> = limit_line.into_iter().collect();
    if let Some(rf) = reference {
        let (lo, hi) = range(runs, rf, &[]);
        extra.push(lo);
        extra.push(hi);
    }
    let (lo, hi) = range(runs, f, &extra);
    let mut chart = panel(area, caption, "t [s]", y_desc, 0.0..t_max, lo..hi)?;
    if let Some(l) = limit_line {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, l), (t_max, l)],
                6,
                4,
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(be)?;
    }
    if let (Some(rf), Some(last)) = (reference, runs.last()) {
        chart
            .draw_series(DashedLineSeries::new(
                every(last.rows).map(|r| (r.t_s, rf(r))),
                8,
                5,
                BLACK.stroke_width(2),
            ))
            .map_err(be)?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    draw_runs(&mut chart, runs, |r| (r.t_s, f(r)))
}

fn path_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[PlotRun],
    course: Option<&Course>,
    path: Option<&Path>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let mut extra_y = Vec::new();
    let mut x_hi = f64::NEG_INFINITY;
    for run in runs {
        if let Some(r) = run.rows.last() {
            x_hi = x_hi.max(r.truth.x_m);
        }
    }
    if let Some(c) = course {
        for g in &c.gates {
            extra_y.push(g.y_left_m);
            extra_y.push(g.y_right_m);
            x_hi = x_hi.max(g.x1_m);
        }
    }
    let (x_lo, x_hi2) = range(runs, |r| r.truth.x_m, &[0.0, x_hi]);
    let (y_lo, y_hi) = range(runs, |r| r.truth.y_m, &extra_y);
    let mut chart = panel(
        area,
        "Path of the CG",
        "x [m]",
        "y [m]",
        x_lo..x_hi2,
        y_lo..y_hi,
    )?;
    if let Some(p) = path {
        chart
            .draw_series(DashedLineSeries::new(
                p.x_m
                    .iter()
                    .zip(&p.y_m)
                    .map(|(&x, &y)| (x, y))
                    .filter(|&(x, _)| x <= x_hi2),
                6,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(be)?
            .label("driver's path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6)));
    }
    if let Some(c) = course {
        let cone = RGBColor(240, 130, 0);
        let mut cones = Vec::new();
        for g in &c.gates {
            let n = ((g.x1_m - g.x0_m) / 3.0).ceil().max(1.0) as usize;
            for k in 0..=n {
                let x = g.x0_m + (g.x1_m - g.x0_m) * k as f64 / n as f64;
                cones.push((x, g.y_left_m));
                cones.push((x, g.y_right_m));
            }
        }
        chart
            .draw_series(cones.into_iter().map(|p| Circle::new(p, 3, cone.filled())))
            .map_err(be)?
            .label("cones (ISO 3888-2)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, cone.filled()));
    }
    draw_runs(&mut chart, runs, |r| (r.truth.x_m, r.truth.y_m))
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    runs: &[PlotRun],
    course: Option<&Course>,
    path: Option<&Path>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(be)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(be)?;
    let areas = root.split_evenly((2, 2));
    let deg = f64::to_degrees;
    time_panel(
        &areas[0],
        "Yaw rate",
        "r [deg/s]",
        runs,
        |r| deg(r.truth.r_radps),
        Some(&|r: &TraceRow| deg(r.yaw_rate_ref_radps)),
        None,
    )?;
    time_panel(
        &areas[1],
        "Body sideslip angle",
        "beta [deg]",
        runs,
        |r| deg(r.truth.beta_rad),
        None,
        None,
    )?;
    time_panel(
        &areas[2],
        "Largest tire utilisation (Eq 20)",
        "rho2_max [-]",
        runs,
        |r| r.truth.rho2_max(),
        None,
        Some(1.0),
    )?;
    if course.is_some() || path.is_some() {
        path_panel(&areas[3], runs, course, path)?;
    } else {
        time_panel(
            &areas[3],
            "Steering-wheel angle",
            "steer [deg]",
            runs,
            |r| deg(r.steer_wheel_rad),
            None,
            None,
        )?;
    }
    root.present().map_err(be)?;
    Ok(())
}

/// Draw `runs` into `file` (.svg or .png), 1200 x 900 pixels.
pub fn draw(
    file: &FsPath,
    title: &str,
    runs: &[PlotRun],
    course: Option<&Course>,
    path: Option<&Path>,
) -> Result<(), PlotError> {
    if runs.iter().all(|r| r.rows.is_empty()) {
        return Err(PlotError::Empty);
    }
    let size = (1200, 900);
    match FigureFormat::of(file)? {
        FigureFormat::Svg => draw_on(
            SVGBackend::new(file, size).into_drawing_area(),
            title,
            runs,
            course,
            path,
        ),
        FigureFormat::Png => draw_on(
            BitMapBackend::new(file, size).into_drawing_area(),
            title,
            runs,
            course,
            path,
        ),
    }
}
