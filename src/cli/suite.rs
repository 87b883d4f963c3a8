//! `tvgw suite`: the catalogue of standard handling tests (`sim::standard`) for each
//! controller, on the nominal vehicle and the documented model mismatches; prints one table
//! with pass/fail per criterion and one row per mismatched vehicle, writes the per-run CSV
//! and a figure.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::{Mode, Preset};
use tvgw::sim::mismatch::{self, Mismatch};
use tvgw::sim::plot::FigureFormat;
use tvgw::sim::standard::suite::{run_suite, Entrant};
use tvgw::sim::standard::{figure, report};

/// Arguments of `tvgw suite`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The controllers, comma separated (the passive car always runs: it is the baseline).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "off,nonpredictive,mpc,mpc-coupled"
    )]
    pub controllers: Vec<super::args::ModeArg>,
    /// Only the nominal vehicle, not the model-mismatch set.
    #[arg(long)]
    pub nominal_only: bool,
    /// Write the tables (Markdown) here; they are printed too.
    #[arg(long, value_name = "FILE")]
    pub table: Option<PathBuf>,
    /// Write one CSV line per run here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw the nominal vehicle's figure here (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Configuration TOML (default: the embedded SUV).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller tuning: `paper` or `tuned` over the configuration's values.
    #[arg(long, value_enum)]
    pub preset: Option<super::args::PresetArg>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(p) = &args.plot {
        FigureFormat::of(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    let mut config = Config::load(args.config.as_deref())?;
    if let Some(p) = args.preset {
        Preset::from(p).apply(&mut config.controller);
    }
    let net = Network::embedded();
    let map = SignalMap::embedded(&net)?;
    let mut entrants: Vec<Entrant> = vec![Entrant::of(Mode::Off, &config)];
    for m in args.controllers.iter().map(|&m| Mode::from(m)) {
        if m != Mode::Off {
            entrants.push(Entrant::of(m, &config));
        }
    }
    let mut vehicles: Vec<Mismatch> = mismatch::documented();
    if args.nominal_only {
        vehicles.truncate(1);
    }
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = args.jobs {
        pool = pool.num_threads(j.max(1));
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    eprintln!(
        "tvgw suite: {} controllers on {} vehicles, {} threads",
        entrants.len(),
        vehicles.len(),
        pool.current_num_threads()
    );
    let t0 = std::time::Instant::now();
    let results = pool.install(|| run_suite(&config, &net, &map, &entrants, &vehicles))?;
    eprintln!("tvgw suite: done in {:.1} s", t0.elapsed().as_secs_f64());
    let mut text = format!(
        "## Standard tests, nominal vehicle\n\npass n/N (worst value) per controller\n\n{}",
        report::criteria_table(&results[0], &entrants)
    );
    if results.len() > 1 {
        text.push_str("\n## Model mismatch\n\n");
        text.push_str(&report::mismatch_table(&results, &entrants));
    }
    println!("{text}");
    if let Some(p) = &args.table {
        std::fs::write(p, &text).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &args.csv {
        let f =
            std::fs::File::create(p).with_context(|| format!("{}: cannot create", p.display()))?;
        report::write_runs_csv(std::io::BufWriter::new(f), &results, &entrants)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &args.plot {
        figure::draw(p, "Standard tests, nominal vehicle", &results[0], &entrants)
            .with_context(|| format!("{}: cannot draw", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
