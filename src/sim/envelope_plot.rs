//! Where the stability envelope acts (`tvgw simulate --envelope-plot`): the phase plane of
//! the sideslip the envelope reads against the linear car's (beta - beta_lin) and the
//! measured sideslip rate, with the band's edges, one trajectory per run and the cycles in
//! which it clamped the reference marked; and the yaw rate, the reference before and after
//! the envelope, and the band, against time.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::plot::{FigureFormat, PlotError};
use super::trace::TraceRow;
use crate::control::envelope::{allowance, EnvelopeReport};
use crate::control::ControllerParams;

/// One run: its label, its trace and the envelope's report of each row's cycle.
pub struct EnvelopeRun<'a> {
    /// Legend label.
    pub label: &'a str,
    /// The trace.
    pub rows: &'a [TraceRow],
    /// The envelope's report per row (the same length as `rows`).
    pub reports: &'a [EnvelopeReport],
}

fn be<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Backend(e.to_string())
}

/// The series' legend in the upper right corner of `chart`.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(be)?;
    Ok(())
}

fn color(k: usize) -> RGBColor {
    const C: [RGBColor; 4] = [
        RGBColor(200, 40, 40),
        RGBColor(30, 90, 200),
        RGBColor(20, 140, 60),
        RGBColor(150, 60, 180),
    ];
    C[k % C.len()]
}

/// Why this is long: one chart drawn in the order a reader sees it (axes, the band's two edges, one trajectory and its clamped cycles per run, the legend); split, the pieces would pass the chart and its ranges around.
fn phase<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &ControllerParams,
    runs: &[EnvelopeRun],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let deg = f64::to_degrees;
    let pts = |r: &EnvelopeRun| -> Vec<(f64, f64, bool)> {
        r.reports
            .iter()
            .filter(|e| e.beta_rate_radps != 0.0 || e.beta_rad != 0.0)
            .map(|e| {
                (
                    deg(e.beta_rad - e.beta_lin_rad),
                    deg(e.beta_rate_radps),
                    e.active,
                )
            })
            .collect()
    };
    let (mut xm, mut ym) = (
        2.0 * deg(p.envelope_beta_margin_rad),
        deg(p.envelope_beta_rate_radps) * 1.5,
    );
    for r in runs {
        for (x, y, _) in pts(r) {
            xm = xm.max(x.abs().min(15.0));
            ym = ym.max(y.abs().min(40.0));
        }
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            "Phase plane: sideslip past the linear car's and its rate (x: clamped)",
            ("sans-serif", 15),
        )
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(52)
        .build_cartesian_2d(-xm..xm, -ym..ym)
        .map_err(be)?;
    chart
        .configure_mesh()
        .x_desc("beta - beta_lin [deg]")
        .y_desc("beta' [deg/s]")
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(be)?;
    // The band: beta' >= -A(e) and beta' <= A(-e), at the dry road's c2.
    let (c2, db, c1) = (
        p.envelope_beta_rate_radps,
        p.envelope_beta_margin_rad,
        p.envelope_beta_gain_per_s,
    );
    let edge = |sign: f64| {
        (0..=200).map(move |k| {
            let x = -xm + 2.0 * xm * k as f64 / 200.0;
            let e = x.to_radians();
            let y = if sign < 0.0 {
                -allowance(e, c2, db, c1)
            } else {
                allowance(-e, c2, db, c1)
            };
            (x, deg(y).clamp(-ym, ym))
        })
    };
    for s in [-1.0, 1.0] {
        chart
            .draw_series(LineSeries::new(edge(s), BLACK.stroke_width(2)))
            .map_err(be)?;
    }
    for (k, r) in runs.iter().enumerate() {
        let c = color(k);
        let p = pts(r);
        chart
            .draw_series(LineSeries::new(
                p.iter().map(|q| (q.0.clamp(-xm, xm), q.1.clamp(-ym, ym))),
                c.mix(0.7).stroke_width(1),
            ))
            .map_err(be)?
            .label(r.label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
        chart
            .draw_series(
                p.iter()
                    .filter(|q| q.2)
                    .step_by(4)
                    .map(|q| Cross::new((q.0.clamp(-xm, xm), q.1.clamp(-ym, ym)), 3, c)),
            )
            .map_err(be)?;
    }
    legend(&mut chart)
}

/// Why this is long: one chart: its ranges from the data, the band, the yaw rate and the
/// reference, in drawing order.
fn time<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &EnvelopeRun,
    k: usize,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let deg = f64::to_degrees;
    let t1 = run.rows.last().map_or(1.0, |r| r.t_s).max(0.1);
    let mut lo: f64 = -1.0;
    let mut hi: f64 = 1.0;
    for (row, e) in run.rows.iter().zip(run.reports) {
        for v in [
            row.truth.r_radps,
            row.yaw_rate_ref_radps,
            e.lower_radps,
            e.upper_radps,
        ] {
            if v.is_finite() {
                lo = lo.min(deg(v).max(-90.0));
                hi = hi.max(deg(v).min(90.0));
            }
        }
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "{}: yaw rate, reference after the envelope, the band",
                run.label
            ),
            ("sans-serif", 15),
        )
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..t1, lo..hi)
        .map_err(be)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("[deg/s]")
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(be)?;
    let c = color(k);
    let active = |e: &EnvelopeReport| e.active || e.lower_radps != 0.0 || e.upper_radps != 0.0;
    let band = |f: fn(&EnvelopeReport) -> f64| {
        run.rows
            .iter()
            .zip(run.reports)
            .filter(|(_, e)| active(e))
            .map(move |(r, e)| (r.t_s, deg(f(e)).clamp(lo, hi)))
            .collect::<Vec<_>>()
    };
    for f in [
        |e: &EnvelopeReport| e.lower_radps,
        |e: &EnvelopeReport| e.upper_radps,
    ] {
        chart
            .draw_series(
                band(f)
                    .into_iter()
                    .map(|p| Circle::new(p, 1, BLACK.mix(0.25).filled())),
            )
            .map_err(be)?;
    }
    chart
        .draw_series(LineSeries::new(
            run.rows
                .iter()
                .map(|r| (r.t_s, deg(r.truth.r_radps).clamp(lo, hi))),
            c.stroke_width(2),
        ))
        .map_err(be)?
        .label("r")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            run.rows
                .iter()
                .filter(|r| r.yaw_rate_ref_radps.is_finite())
                .map(|r| (r.t_s, deg(r.yaw_rate_ref_radps).clamp(lo, hi))),
            BLACK.stroke_width(1),
        ))
        .map_err(be)?
        .label("r_d (after the envelope)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.stroke_width(1)));
    legend(&mut chart)
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    p: &ControllerParams,
    runs: &[EnvelopeRun],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(be)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(be)?;
    let (top, bottom) = root.split_vertically(420);
    phase(&top, p, runs)?;
    let rows = bottom.split_evenly((runs.len().max(1), 1));
    for (k, (area, run)) in rows.iter().zip(runs).enumerate() {
        time(area, run, k)?;
    }
    root.present().map_err(be)?;
    Ok(())
}

/// Draw `runs` (controller parameters `p`) into `file` (.svg or .png).
pub fn draw(
    file: &Path,
    title: &str,
    p: &ControllerParams,
    runs: &[EnvelopeRun],
) -> Result<(), PlotError> {
    if runs.is_empty() {
        return Err(PlotError::Empty);
    }
    let size = (1100, 420 + 260 * runs.len() as u32);
    match FigureFormat::of(file)? {
        FigureFormat::Svg => draw_on(
            SVGBackend::new(file, size).into_drawing_area(),
            title,
            p,
            runs,
        ),
        FigureFormat::Png => draw_on(
            BitMapBackend::new(file, size).into_drawing_area(),
            title,
            p,
            runs,
        ),
    }
}
