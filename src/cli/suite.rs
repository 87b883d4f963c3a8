//! `tvgw suite`: the catalogue of standard handling tests (`sim::standard`) for each
//! controller, on the nominal vehicle and the documented model mismatches; prints one table
//! with pass/fail per criterion and one row per mismatched vehicle, writes the per-run CSV
//! and a figure.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::control::Mode;
use tvgw::sim::mismatch::{self, Mismatch};
use tvgw::sim::plot::FigureFormat;
use tvgw::sim::standard::suite::{run_suite_of, Entrant};
use tvgw::sim::standard::{figure, report, Test};

/// Arguments of `tvgw suite`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The controllers, comma separated (the passive car always runs: it is the baseline).
    #[arg(
        long,
        visible_alias = "controller",
        value_enum,
        value_delimiter = ',',
        default_value = "off,nonpredictive,mpc,mpc-coupled"
    )]
    pub controllers: Vec<super::args::ModeArg>,
    /// Only these tests of the catalogue, comma separated, by name in any case with `-` for
    /// spaces (sine-with-dwell, fishhook, j-turn, iso-3888-2-limit, iso-3888-2-stability,
    /// steady-state-circle, step-steer, frequency-response, friction-drop,
    /// split-mu-acceleration, throttle-lift); the slowly increasing steer always runs, it
    /// finds A. Default: the whole catalogue.
    #[arg(long = "test", value_delimiter = ',', value_name = "NAME")]
    pub tests: Vec<String>,
    /// Only these vehicles, comma separated (nominal, seed-2, seed-3, loaded, other-tire,
    /// steering-ratio, imu-bias, imu-bias-opposite, yaw-rate-offset, mu-reads-0-9,
    /// mu-reads-0-3). Default: all of them.
    #[arg(
        long = "mismatch",
        value_delimiter = ',',
        value_name = "NAME",
        conflicts_with = "nominal_only"
    )]
    pub mismatches: Vec<String>,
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
    let mut entrants: Vec<Entrant> = vec![Entrant::of(Mode::Off, &config)];
    for m in args.controllers.iter().map(|&m| Mode::from(m)) {
        if m != Mode::Off {
            entrants.push(Entrant::of(m, &config));
        }
    }
    let tests = select_tests(&args.tests)?;
    let mut vehicles = select_mismatches(&args.mismatches)?;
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
    let results =
        pool.install(|| run_suite_of(&config, &net, &map, &entrants, &vehicles, &tests))?;
    eprintln!("tvgw suite: done in {:.1} s", t0.elapsed().as_secs_f64());
    let first = vehicle_title(&vehicles[0]);
    let mut text = format!(
        "## Standard tests, {first}\n\npass n/N (worst value) per controller\n\n{}",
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
        figure::draw(
            p,
            &format!("Standard tests, {first}"),
            &results[0],
            &entrants,
        )
        .with_context(|| format!("{}: cannot draw", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// "nominal vehicle", or the mismatched vehicle's name.
fn vehicle_title(m: &Mismatch) -> String {
    if m.name == "nominal" {
        "nominal vehicle".to_string()
    } else {
        format!("vehicle \"{}\"", m.name)
    }
}

/// The tests `names` asks for (every test when empty), or an error naming the unknown one
/// and listing the known names.
fn select_tests(names: &[String]) -> anyhow::Result<Vec<Test>> {
    if names.is_empty() {
        return Ok(Test::ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            Test::from_slug(n).ok_or_else(|| {
                let known: Vec<String> = Test::ALL.iter().map(|t| t.slug()).collect();
                anyhow::anyhow!(
                    "--test: unknown test `{n}`; the tests are: {}",
                    known.join(", ")
                )
            })
        })
        .collect()
}

/// The vehicles `names` asks for, in the documented set's order (every one when empty), or
/// an error naming the unknown one and listing the known names.
fn select_mismatches(names: &[String]) -> anyhow::Result<Vec<Mismatch>> {
    let all = mismatch::documented();
    if names.is_empty() {
        return Ok(all);
    }
    for n in names {
        let want = tvgw::sim::standard::slug(n);
        if !all.iter().any(|m| m.slug() == want) {
            let known: Vec<String> = all.iter().map(|m| m.slug()).collect();
            anyhow::bail!(
                "--mismatch: unknown vehicle `{n}`; the vehicles are: {}",
                known.join(", ")
            );
        }
    }
    let wanted: Vec<String> = names.iter().map(|n| tvgw::sim::standard::slug(n)).collect();
    Ok(all
        .into_iter()
        .filter(|m| wanted.contains(&m.slug()))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_by_name_in_catalogue_order_and_unknown_names_are_named() {
        let t = select_tests(&["Fishhook".into(), "sine with dwell".into()]).unwrap();
        assert_eq!(t, vec![Test::Fishhook, Test::SineWithDwell]);
        assert_eq!(select_tests(&[]).unwrap(), Test::ALL.to_vec());
        let e = select_tests(&["fish".into()]).unwrap_err().to_string();
        assert!(e.contains("unknown test `fish`"), "{e}");
        assert!(
            e.contains("j-turn") && e.contains("iso-3888-2-limit"),
            "{e}"
        );
        let m = select_mismatches(&["mu-reads-0-9".into(), "Loaded".into()]).unwrap();
        let names: Vec<_> = m.iter().map(|m| m.name).collect();
        assert_eq!(names, ["loaded", "mu reads 0.9"]);
        let e = select_mismatches(&["heavy".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown vehicle `heavy`") && e.contains("other-tire"),
            "{e}"
        );
    }
}
