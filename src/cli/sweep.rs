//! `tvgw sweep`: the tuning study (`sim::standard::sweep`) from one command. Runs every
//! controller and weight set of the grid through the whole catalogue of standard tests on
//! every vehicle of the model-mismatch set, in parallel; ranks them by their worst case
//! (docs/tuning.md), prints the ranking, writes a CSV per weight set and vehicle and the
//! figure of the best set against the passive car and the paper's controllers.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::control::Mode;
use tvgw::sim::mismatch;
use tvgw::sim::plot::FigureFormat;
use tvgw::sim::standard::figure;
use tvgw::sim::standard::suite::{Entrant, VehicleRuns};
use tvgw::sim::standard::sweep::{self, documented_grid, quick_grid};
use tvgw::sim::study::table4;

/// Arguments of `tvgw sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Each controller at the configuration's values and the paper's at Table 4 only (a
    /// quick check), not the whole grid.
    #[arg(long)]
    pub quick: bool,
    /// Only the nominal vehicle, not the model-mismatch set.
    #[arg(long)]
    pub nominal_only: bool,
    /// Write one CSV line per weight set and vehicle here.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Write the ranking (Markdown) here; it is printed too.
    #[arg(long, value_name = "FILE")]
    pub table: Option<PathBuf>,
    /// Draw the catalogue's figure of the best weight set against the passive car and the
    /// paper's controllers here (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Configuration TOML (default: the embedded SUV).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller tuning the quick grid starts from: `paper` or `tuned`.
    #[arg(long, value_enum)]
    pub preset: Option<super::args::PresetArg>,
    /// Sensor noise seed of the nominal vehicle (default: the configuration's
    /// `plant.sensors.seed`, 1); the `seed 2` and `seed 3` vehicles take the next two, so a
    /// run with another seed puts the whole set on other noise: a result that moves with the
    /// seed is the noise's, not the controller's.
    #[arg(long)]
    pub seed: Option<u64>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(p) = &args.plot {
        FigureFormat::of(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    let config = super::args::load_config(args.config.as_deref(), args.preset, args.seed)?;
    let net = Network::embedded();
    let map = SignalMap::embedded(&net)?;
    let grid = if args.quick {
        quick_grid(&config)
    } else {
        documented_grid()
    };
    let mut vehicles = mismatch::documented();
    if args.nominal_only {
        vehicles.truncate(1);
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = args.jobs {
        pool = pool.num_threads(j.max(1));
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    eprintln!(
        "tvgw sweep: {} weight sets on {} vehicles, the whole catalogue each, {} threads",
        grid.len(),
        vehicles.len(),
        pool.current_num_threads()
    );
    let t0 = std::time::Instant::now();
    let (results, scores) =
        pool.install(|| sweep::run_sweep(&config, &net, &map, &grid, &vehicles))?;
    eprintln!("tvgw sweep: done in {:.1} s", t0.elapsed().as_secs_f64());
    let table = sweep::ranking_table(&scores, &grid);
    println!("{table}");
    let best = scores
        .iter()
        .find(|s| grid[s.entrant].mode != Mode::Off)
        .map(|s| s.entrant);
    if let Some(b) = best {
        println!("best {}", grid[b].label());
    }
    if let Some(p) = &args.table {
        std::fs::write(p, &table).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &args.out {
        let f =
            std::fs::File::create(p).with_context(|| format!("{}: cannot create", p.display()))?;
        sweep::write_csv(std::io::BufWriter::new(f), &results, &grid)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let (Some(p), Some(b)) = (&args.plot, best) {
        draw_best(p, &results, &grid, b)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The catalogue's figure of the best weight set `b` against the passive car and the paper's
/// controllers at Table 4, on the nominal vehicle.
fn draw_best(
    p: &std::path::Path,
    results: &[VehicleRuns],
    grid: &[Entrant],
    b: usize,
) -> anyhow::Result<()> {
    let nominal = &results[0];
    let paper = |mode: Mode| {
        grid.iter()
            .position(|e| e.mode == mode && e.weights == table4() && e.envelope.is_none())
    };
    let picks: Vec<usize> = [
        Some(0),
        paper(Mode::Nonpredictive),
        paper(Mode::Mpc),
        Some(b),
    ]
    .into_iter()
    .flatten()
    .collect();
    let shown: Vec<Entrant> = picks.iter().map(|&i| grid[i]).collect();
    let sub = VehicleRuns {
        mismatch: nominal.mismatch,
        passive: nominal.passive.clone(),
        entrants: picks.iter().map(|&i| nominal.entrants[i].clone()).collect(),
    };
    figure::draw(
        p,
        &format!("Best weight set: {}", grid[b].label()),
        &sub,
        &shown,
    )
    .with_context(|| format!("{}: cannot draw", p.display()))?;
    Ok(())
}
