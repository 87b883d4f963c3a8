//! The suite's figure: the sine with dwell's yaw-rate ratio and sideslip against amplitude,
//! the ISO 7401 Bode plot, and the ISO 3888-2 stability scans, one line per controller.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::suite::{lane_limit_kph, Entrant, VehicleRuns};
use super::{Run, Test};
use crate::control::Mode;
use crate::sim::plot::{FigureFormat, PlotError};

fn be<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Backend(e.to_string())
}

fn color(mode: Mode) -> RGBColor {
    match mode {
        Mode::Off => RGBColor(200, 40, 40),
        Mode::Nonpredictive => RGBColor(30, 90, 200),
        Mode::Mpc => RGBColor(20, 140, 60),
        Mode::MpcCoupled => RGBColor(150, 60, 180),
    }
}

/// Points (x, y) of `runs`: for each x, the worst (largest) y of the runs that `pick` takes.
fn worst_by_x(runs: &[Run], pick: impl Fn(&Run) -> Option<(f64, f64)>) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for r in runs {
        if let Some((x, y)) = pick(r) {
            match pts.iter_mut().find(|p| (p.0 - x).abs() < 1e-6) {
                Some(p) => p.1 = p.1.max(y),
                None => pts.push((x, y)),
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts
}

/// One line of a panel: label, controller, points.
type Series = (String, Mode, Vec<(f64, f64)>);

struct Panel<'a> {
    caption: String,
    x_desc: &'a str,
    y_desc: &'a str,
    limit: Option<f64>,
    clip: f64,
    series: Vec<Series>,
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let pts = p.series.iter().flat_map(|s| s.2.iter());
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, p.limit.unwrap_or(0.0));
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y1 = y1.max(y.min(p.clip));
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        (x0, x1) = (0.0, 1.0);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(52)
        .build_cartesian_2d(x0..x1, 0.0..y1 * 1.05 + 1e-9)
        .map_err(be)?;
    chart
        .configure_mesh()
        .x_desc(p.x_desc)
        .y_desc(p.y_desc)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(be)?;
    if let Some(l) = p.limit {
        chart
            .draw_series(DashedLineSeries::new(
                [(x0, l), (x1, l)],
                6,
                4,
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(be)?;
    }
    for (label, mode, pts) in &p.series {
        let c = color(*mode);
        let clipped: Vec<(f64, f64)> = pts.iter().map(|&(x, y)| (x, y.min(p.clip))).collect();
        chart
            .draw_series(LineSeries::new(clipped.iter().copied(), c.stroke_width(2)))
            .map_err(be)?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
        chart
            .draw_series(clipped.iter().map(|&q| Circle::new(q, 2, c.filled())))
            .map_err(be)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 11))
        .draw()
        .map_err(be)?;
    Ok(())
}

/// The figure's panels, one per test, each a table of which runs and which figure it plots.
/// Why this is long: a declarative list of the catalogue's panels, one entry per test.
fn panels(v: &VehicleRuns, entrants: &[Entrant]) -> Vec<Panel<'static>> {
    let each = |f: &dyn Fn(&Run) -> Option<(f64, f64)>, label: &dyn Fn(usize) -> String| {
        entrants
            .iter()
            .zip(&v.entrants)
            .enumerate()
            .map(|(k, (e, runs))| (label(k), e.mode, worst_by_x(runs, f)))
            .collect::<Vec<_>>()
    };
    let name = |k: usize| entrants[k].name().to_string();
    let swd = |mu: f64, metric: &'static str| {
        move |r: &Run| {
            (r.test == Test::SineWithDwell && r.group == format!("mu {mu:.2}"))
                .then(|| (r.metric("amplitude_deg"), r.metric(metric)))
        }
    };
    let bode = |col: usize| {
        move |k: usize| -> Vec<(f64, f64)> {
            v.entrants[k]
                .iter()
                .filter(|r| r.test == Test::FrequencyResponse)
                .flat_map(|r| {
                    r.curve
                        .iter()
                        .map(move |p| (p[0], if col == 2 { -p[2] } else { p[1] }))
                })
                .collect()
        }
    };
    let scan = |mu: f64| {
        move |r: &Run| {
            (r.test == Test::LaneChangeStability && r.group == format!("mu {mu:.2}"))
                .then(|| (r.metric("speed_kph"), r.metric("peak_beta_deg")))
        }
    };
    let with_limit = |mu: f64| {
        move |k: usize| {
            format!(
                "{} (limit {} km/h)",
                entrants[k].name(),
                lane_limit_kph(&v.entrants[k], mu)
            )
        }
    };
    let bode_series = |col: usize| {
        entrants
            .iter()
            .enumerate()
            .map(|(k, e)| (name(k), e.mode, bode(col)(k)))
            .collect::<Vec<_>>()
    };
    vec![
        Panel {
            caption: "Sine with dwell, mu 1.0: yaw rate 1 s after COS / peak (worst direction)"
                .into(),
            x_desc: "steering-wheel amplitude [deg]",
            y_desc: "ratio [%]",
            limit: Some(35.0),
            clip: 150.0,
            series: each(&swd(1.0, "ratio_1s_pct"), &name),
        },
        Panel {
            caption: "Sine with dwell, mu 0.3: peak |beta| (worst direction)".into(),
            x_desc: "steering-wheel amplitude [deg]",
            y_desc: "peak |beta| [deg]",
            limit: None,
            clip: 20.0,
            series: each(&swd(0.3, "peak_beta_deg"), &name),
        },
        Panel {
            caption: "ISO 7401, 80 km/h: yaw-rate gain".into(),
            x_desc: "frequency [Hz]",
            y_desc: "r / steering-wheel angle [1/s]",
            limit: None,
            clip: f64::INFINITY,
            series: bode_series(1),
        },
        Panel {
            caption: "ISO 7401, 80 km/h: yaw-rate phase lag".into(),
            x_desc: "frequency [Hz]",
            y_desc: "lag [deg]",
            limit: None,
            clip: f64::INFINITY,
            series: bode_series(2),
        },
        Panel {
            caption: "ISO 3888-2, mu 0.75: peak |beta| of the worst attempt".into(),
            x_desc: "entry speed [km/h]",
            y_desc: "peak |beta| [deg]",
            limit: Some(5.0),
            clip: 20.0,
            series: each(&scan(0.75), &with_limit(0.75)),
        },
        Panel {
            caption: "ISO 3888-2, mu 0.5: peak |beta| of the worst attempt".into(),
            x_desc: "entry speed [km/h]",
            y_desc: "peak |beta| [deg]",
            limit: Some(5.0),
            clip: 20.0,
            series: each(&scan(0.5), &with_limit(0.5)),
        },
    ]
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    v: &VehicleRuns,
    entrants: &[Entrant],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(be)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(be)?;
    let areas = root.split_evenly((3, 2));
    for (area, p) in areas.iter().zip(panels(v, entrants)) {
        draw_panel(area, &p)?;
    }
    root.present().map_err(be)?;
    Ok(())
}

/// Draw the figure of vehicle `v` into `file` (.svg or .png).
pub fn draw(
    file: &Path,
    title: &str,
    v: &VehicleRuns,
    entrants: &[Entrant],
) -> Result<(), PlotError> {
    let size = (1200, 1260);
    match FigureFormat::of(file)? {
        FigureFormat::Svg => draw_on(
            SVGBackend::new(file, size).into_drawing_area(),
            title,
            v,
            entrants,
        ),
        FigureFormat::Png => draw_on(
            BitMapBackend::new(file, size).into_drawing_area(),
            title,
            v,
            entrants,
        ),
    }
}
