//! `tvgw sweep`: the tuning study (`sim::study`) from one command. Runs every controller and
//! weight set of the documented grid through the double lane change over a range of entry
//! speeds and frictions and through the step steer, in parallel; prints the table, writes the
//! per-run CSV and a figure of the best weight set of each controller.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::{ControllerParams, Mode};
use tvgw::sim::plot::FigureFormat;
use tvgw::sim::study::{self, Candidate, Maneuver, RunRow, StudySpec, Weights};

/// Arguments of `tvgw sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Write one CSV line per run here.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Draw peak |beta| and RMS yaw-rate error against entry speed of each controller's best
    /// weight set here (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Write the Markdown table here (it is printed too).
    #[arg(long, value_name = "FILE")]
    pub table: Option<PathBuf>,
    /// [km/h] lowest double-lane-change entry speed.
    #[arg(long, default_value_t = 40.0)]
    pub speed_min_kph: f64,
    /// [km/h] highest entry speed.
    #[arg(long, default_value_t = 120.0)]
    pub speed_max_kph: f64,
    /// [km/h] speed step.
    #[arg(long, default_value_t = 5.0)]
    pub speed_step_kph: f64,
    /// [-] road frictions of the lane change, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.75,0.5")]
    pub mu: Vec<f64>,
    /// [s] preview windows the lane-change driver tries, comma separated; each lane change
    /// keeps the best attempt (1.5 s, the paper's, cuts the course).
    #[arg(long, value_delimiter = ',', default_value = "0.4,0.5,0.6,0.7,0.8,1.0")]
    pub preview_s: Vec<f64>,
    /// Only each controller at its default weights and at Table 4 (a quick check), not the
    /// whole grid.
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Configuration TOML (default: the embedded SUV).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

fn quick_grid() -> Vec<Candidate> {
    let d = ControllerParams::default();
    let t4 = study::table4();
    let mut g = vec![Candidate {
        mode: Mode::Off,
        weights: t4,
    }];
    for mode in [Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled] {
        g.push(Candidate {
            mode,
            weights: Weights::of(mode, &d),
        });
        if Weights::of(mode, &d) != t4 {
            g.push(Candidate { mode, weights: t4 });
        }
    }
    g
}

fn spec_of(args: &Args) -> anyhow::Result<StudySpec> {
    let (lo, hi, step) = (args.speed_min_kph, args.speed_max_kph, args.speed_step_kph);
    if !(lo.is_finite() && hi.is_finite() && step > 0.0 && lo >= 10.0 && hi <= 250.0 && lo <= hi) {
        anyhow::bail!(
            "--speed-min-kph {lo}, --speed-max-kph {hi}, --speed-step-kph {step}: need \
             10 <= min <= max <= 250 and step > 0"
        );
    }
    let n = ((hi - lo) / step + 1e-9).floor() as usize;
    if n > 200 {
        anyhow::bail!("--speed-step-kph {step}: more than 200 speeds");
    }
    if args.mu.is_empty() || args.mu.iter().any(|m| !(0.05..=1.5).contains(m)) {
        anyhow::bail!("--mu {:?}: each must be in [0.05, 1.5]", args.mu);
    }
    let mut spec = StudySpec::documented();
    spec.speeds_kph = (0..=n).map(|k| lo + step * k as f64).collect();
    spec.mus = args.mu.clone();
    if args.preview_s.is_empty() || args.preview_s.iter().any(|p| !(0.1..=5.0).contains(p)) {
        anyhow::bail!(
            "--preview-s {:?}: each must be in [0.1, 5] s",
            args.preview_s
        );
    }
    spec.previews_s = args.preview_s.clone();
    if args.quick {
        spec.candidates = quick_grid();
    }
    Ok(spec)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(p) = &args.plot {
        FigureFormat::of(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    let spec = spec_of(&args)?;
    let config = Config::load(args.config.as_deref())?;
    let net = Network::embedded();
    let map = SignalMap::embedded(&net)?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = args.jobs {
        pool = pool.num_threads(j.max(1));
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let n_runs = spec.candidates.len()
        * (spec.speeds_kph.len() * spec.mus.len() + usize::from(spec.step_steer));
    eprintln!(
        "tvgw sweep: {} weight sets, {n_runs} maneuvers ({} driver attempts each) on {} threads",
        spec.candidates.len(),
        spec.previews_s.len(),
        pool.current_num_threads()
    );
    let t0 = std::time::Instant::now();
    let params = config.sim_loop();
    let rows = pool.install(|| study::run_study(&params, &net, &map, &spec))?;
    eprintln!("tvgw sweep: done in {:.1} s", t0.elapsed().as_secs_f64());
    let figs = study::figures(&spec, &rows);
    let table = study::markdown_table(&spec, &figs);
    println!("{table}");
    let best = study::best_per_mode(&spec, &figs);
    for &b in &best {
        println!("best {}", spec.candidates[b].label());
    }
    if let Some(p) = &args.table {
        std::fs::write(p, &table).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &args.out {
        let f =
            std::fs::File::create(p).with_context(|| format!("{}: cannot create", p.display()))?;
        study::write_runs_csv(std::io::BufWriter::new(f), &spec, &rows)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &args.plot {
        draw(p, &spec, &rows, &best)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("{}: cannot draw", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn color(mode: Mode) -> RGBColor {
    match mode {
        Mode::Off => RGBColor(200, 40, 40),
        Mode::Nonpredictive => RGBColor(30, 90, 200),
        Mode::Mpc => RGBColor(20, 140, 60),
        Mode::MpcCoupled => RGBColor(150, 60, 180),
    }
}

/// [deg] peak |beta| drawn at most this high (a spinning car reaches 180).
const BETA_CLIP_DEG: f64 = 20.0;

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(path: &Path, spec: &StudySpec, rows: &[RunRow], best: &[usize]) -> DrawResult {
    let size = (1200, 420 * spec.mus.len() as u32);
    if FigureFormat::of(path)? == FigureFormat::Png {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw_on(&root, spec, rows, best)?;
        root.present()?;
    } else {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw_on(&root, spec, rows, best)?;
        root.present()?;
    }
    Ok(())
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    spec: &StudySpec,
    rows: &[RunRow],
    best: &[usize],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let panels = root.split_evenly((spec.mus.len(), 2));
    let speeds = (
        spec.speeds_kph.first().copied().unwrap_or(50.0),
        spec.speeds_kph.last().copied().unwrap_or(130.0),
    );
    for (i, &mu) in spec.mus.iter().enumerate() {
        for col in 0..2 {
            let panel = Panel {
                mu,
                beta: col == 0,
                speeds,
            };
            panel.draw(&panels[2 * i + col], spec, rows, best)?;
        }
    }
    Ok(())
}

/// One panel of the figure: peak |beta| (`beta`) or the RMS yaw-rate error against the
/// entry speed on one road.
struct Panel {
    mu: f64,
    beta: bool,
    /// [km/h] the x axis.
    speeds: (f64, f64),
}

impl Panel {
    /// (entry speed, value, passed) of candidate `c`'s lane changes on this panel's road.
    fn series(&self, rows: &[RunRow], c: usize) -> Vec<(f64, f64, bool)> {
        let mut v: Vec<(f64, f64, bool)> = rows
            .iter()
            .filter(|r| r.candidate == c)
            .filter_map(|r| match r.maneuver {
                Maneuver::Dlc { speed_kph, mu } if mu == self.mu => {
                    let y = if self.beta {
                        r.summary.peak_abs_beta_rad.to_degrees().min(BETA_CLIP_DEG)
                    } else {
                        r.summary.rms_yaw_err_radps.to_degrees()
                    };
                    Some((speed_kph, y, r.passed()))
                }
                _ => None,
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    }

    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, plotters::coord::Shift>,
        spec: &StudySpec,
        rows: &[RunRow],
        best: &[usize],
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (v0, v1) = self.speeds;
        let mu = self.mu;
        let y_max = best
            .iter()
            .flat_map(|&c| self.series(rows, c))
            .map(|p| p.1)
            .fold(1.0, f64::max)
            * 1.05;
        let (caption, y_desc) = if self.beta {
            (
                format!("ISO 3888-2, mu {mu}: peak |beta| of the best attempt (filled: passed)"),
                "peak |beta| [deg]",
            )
        } else {
            (
                format!("mu {mu}: RMS yaw-rate error"),
                "RMS r - r_d [deg/s]",
            )
        };
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(50)
            .build_cartesian_2d(v0..v1, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("entry speed [km/h]")
            .y_desc(y_desc)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        if self.beta {
            let l = study::BETA_LIMIT_RAD.to_degrees();
            chart.draw_series(DashedLineSeries::new(
                [(v0, l), (v1, l)],
                6,
                4,
                BLACK.mix(0.5).stroke_width(1),
            ))?;
        }
        for &c in best {
            let cand = &spec.candidates[c];
            draw_candidate(
                &mut chart,
                &self.series(rows, c),
                color(cand.mode),
                cand.label(),
            )?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 11))
            .draw()?;
        Ok(())
    }
}

/// One candidate's line (in the legend as `label`) and its points, filled where it passed.
fn draw_candidate<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    pts: &[(f64, f64, bool)],
    col_c: RGBColor,
    label: String,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|p| (p.0, p.1)),
            col_c.stroke_width(2),
        ))?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col_c.stroke_width(2)));
    chart.draw_series(pts.iter().map(|p| {
        let style = if p.2 {
            col_c.filled()
        } else {
            col_c.stroke_width(1)
        };
        Circle::new((p.0, p.1), 3, style)
    }))?;
    Ok(())
}
