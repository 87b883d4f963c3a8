//! The suite's tables as Markdown: one row per criterion of the catalogue (pass count and
//! worst value per controller), the targets that compare controllers, and one row per
//! vehicle of the model-mismatch set.

use std::fmt::Write;

use super::suite::{lane_limit_kph, table4_runs, verdict, Entrant, VehicleRuns, BETA_EXCESS_RAD};
use super::{lane_change, Bound, Run, Test};
use crate::control::Mode;

/// One row of the criteria table: a criterion of a test in a group of conditions.
#[derive(Clone, Debug, PartialEq)]
struct Row {
    test: Test,
    group: String,
    criterion: &'static str,
    unit: &'static str,
}

fn rows_of(sets: &[&[Run]]) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    for set in sets {
        for r in *set {
            for c in &r.criteria {
                let row = Row {
                    test: r.test,
                    group: r.group.clone(),
                    criterion: c.name,
                    unit: c.unit,
                };
                if !rows.contains(&row) {
                    rows.push(row);
                }
            }
        }
    }
    rows.sort_by_key(|a| a.test);
    rows
}

/// (passed, total, worst value, the bound if every run has the same one).
fn cell(runs: &[Run], row: &Row) -> (usize, usize, f64, Option<Bound>) {
    let (mut pass, mut n, mut worst) = (0, 0, f64::NAN);
    let mut bound: Option<Option<Bound>> = None;
    for r in runs
        .iter()
        .filter(|r| r.test == row.test && r.group == row.group)
    {
        for c in r.criteria.iter().filter(|c| c.name == row.criterion) {
            n += 1;
            pass += usize::from(c.passed());
            let worse = match c.bound {
                Bound::AtMost(_) => c.value > worst,
                Bound::AtLeast(_) => c.value < worst,
            };
            if worse || worst.is_nan() || c.value.is_nan() {
                worst = c.value;
            }
            bound = match bound {
                None => Some(Some(c.bound)),
                Some(Some(b)) if b == c.bound => Some(Some(b)),
                _ => Some(None),
            };
        }
    }
    (pass, n, worst, bound.flatten())
}

fn bound_text(b: Option<Bound>, unit: &str, row: &Row) -> String {
    match b {
        Some(Bound::AtMost(x)) => format!("<= {} {unit}", num(x)),
        Some(Bound::AtLeast(x)) => format!(">= {} {unit}", num(x)),
        None if row.criterion.contains("passive") || matches!(row.test, Test::StepSteer) => {
            "the passive car's".into()
        }
        None => "per run".into(),
    }
}

/// Text for a Markdown table cell: a `|` (as in |beta|) would end the cell.
fn cell_text(s: &str) -> String {
    s.replace('|', "\\|")
}

fn num(x: f64) -> String {
    if !x.is_finite() {
        "-".into()
    } else if x.abs() >= 100.0 {
        format!("{x:.0}")
    } else if x.abs() >= 10.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

/// The criteria table of one vehicle: a row per criterion, a column per entrant.
pub fn criteria_table(v: &VehicleRuns, entrants: &[Entrant]) -> String {
    let sets: Vec<&[Run]> = v.entrants.iter().map(|r| r.as_slice()).collect();
    let mut s = String::new();
    let _ = write!(s, "| test | conditions | criterion | bound |");
    for e in entrants {
        let _ = write!(s, " {} |", e.name());
    }
    let _ = write!(s, "\n|---|---|---|---|");
    for _ in entrants {
        s.push_str("---|");
    }
    s.push('\n');
    for row in rows_of(&sets) {
        let (_, _, _, b) = cell(&v.entrants[0], &row);
        let _ = write!(
            s,
            "| {} | {} | {} | {} |",
            row.test.name(),
            row.group,
            cell_text(row.criterion),
            bound_text(b, row.unit, &row)
        );
        for runs in &v.entrants {
            let (pass, n, worst, _) = cell(runs, &row);
            let mark = mark(pass == n);
            let _ = write!(s, " {mark} {pass}/{n} ({}) |", num(worst));
        }
        s.push('\n');
    }
    s.push_str(&targets_rows(v, entrants));
    s
}

/// The rows that read the targets across the catalogue and across controllers.
/// Why this is long: one row per target of docs/standard-tests.md, in the table's order.
fn targets_rows(v: &VehicleRuns, entrants: &[Entrant]) -> String {
    let table4 = table4_runs(entrants, &v.entrants);
    let mut s = String::new();
    let mut line = |label: &str, bound: &str, cells: Vec<String>| {
        let _ = write!(s, "| all | every run | {} | {bound} |", cell_text(label));
        for c in cells {
            let _ = write!(s, " {c} |");
        }
        s.push('\n');
    };
    let verdicts: Vec<_> = v
        .entrants
        .iter()
        .map(|r| verdict(r, &v.passive, &table4))
        .collect();
    line(
        "laterally stable",
        "every run",
        verdicts
            .iter()
            .map(|x| format!("{}/{}", x.runs - x.unstable, x.runs))
            .collect(),
    );
    line(
        "peak |beta| over the passive car's",
        &format!("<= {:.1} deg", BETA_EXCESS_RAD.to_degrees()),
        verdicts
            .iter()
            .map(|x| {
                let mark = mark(x.beta_above_passive == 0);
                format!(
                    "{mark} {} over (worst {:+.2} deg)",
                    x.beta_above_passive,
                    x.worst_beta_excess_rad.to_degrees()
                )
            })
            .collect(),
    );
    line(
        "unstable where a Table 4 controller is stable",
        "none",
        verdicts
            .iter()
            .map(|x| {
                let mark = mark(x.unstable_where_table4_stable == 0);
                format!("{mark} {}", x.unstable_where_table4_stable)
            })
            .collect(),
    );
    // A subset of the catalogue without the ISO 3888-2 limit (`tvgw suite --test`) has no
    // limit to compare: no row rather than a failed one.
    let ran_limits = v
        .entrants
        .iter()
        .flatten()
        .any(|r| r.test == Test::LaneChange);
    for mu in lane_change::MUS.into_iter().filter(|_| ran_limits) {
        let limits: Vec<f64> = v.entrants.iter().map(|r| lane_limit_kph(r, mu)).collect();
        let best_ref = entrants
            .iter()
            .zip(&limits)
            .filter(|(e, _)| matches!(e.mode, Mode::Off | Mode::Nonpredictive | Mode::Mpc))
            .map(|(_, l)| *l)
            .fold(f64::NAN, f64::max);
        line(
            &format!("ISO 3888-2 limit, mu {mu:.2} [km/h] / best of off, nonpredictive, mpc"),
            ">= 1.10",
            limits
                .iter()
                .map(|l| {
                    let ratio = l / best_ref;
                    let mark = mark(ratio >= 1.10);
                    format!("{mark} {} ({ratio:.3})", num(*l))
                })
                .collect(),
        );
    }
    s
}

/// The model-mismatch table: a row per vehicle, a column per entrant.
pub fn mismatch_table(vehicles: &[VehicleRuns], entrants: &[Entrant]) -> String {
    let mut s = String::from("| vehicle | what differs |");
    for e in entrants {
        let _ = write!(s, " {} |", e.name());
    }
    s.push_str("\n|---|---|");
    for _ in entrants {
        s.push_str("---|");
    }
    s.push('\n');
    for v in vehicles {
        let table4 = table4_runs(entrants, &v.entrants);
        let _ = write!(s, "| {} | {} |", v.mismatch.name, v.mismatch.what);
        for runs in &v.entrants {
            let x = verdict(runs, &v.passive, &table4);
            let limits: Vec<String> = lane_change::MUS
                .iter()
                .map(|&mu| num(lane_limit_kph(runs, mu)))
                .collect();
            let _ = write!(
                s,
                " unstable {}/{} ({} where off, {} where Table 4 stable); beta > off + 0.5: {} \
                 ({:+.1} deg); lane limits {} km/h |",
                x.unstable,
                x.runs,
                x.unstable_where_passive_stable,
                x.unstable_where_table4_stable,
                x.beta_above_passive,
                x.worst_beta_excess_rad.to_degrees(),
                limits.join(" / ")
            );
        }
        s.push('\n');
    }
    s
}

/// One CSV line per run: vehicle, controller, test, group, key, stability, peak sideslip,
/// the criteria (`name=value` against the bound, `;`-separated) and the figures.
pub fn write_runs_csv<W: std::io::Write>(
    mut w: W,
    vehicles: &[VehicleRuns],
    entrants: &[Entrant],
) -> std::io::Result<()> {
    writeln!(
        w,
        "vehicle,controller,test,group,key,stable,passed,peak_beta_deg,criteria,figures"
    )?;
    for v in vehicles {
        for (e, runs) in entrants.iter().zip(&v.entrants) {
            for r in runs {
                let crit: Vec<String> = r
                    .criteria
                    .iter()
                    .map(|c| {
                        let b = match c.bound {
                            Bound::AtMost(x) => format!("<={x:.4}"),
                            Bound::AtLeast(x) => format!(">={x:.4}"),
                        };
                        format!("{}={:.4}{b}", c.name, c.value)
                    })
                    .collect();
                let figs: Vec<String> = r
                    .metrics
                    .iter()
                    .map(|(n, x)| format!("{n}={x:.4}"))
                    .collect();
                writeln!(
                    w,
                    "{},{},{},\"{}\",\"{}\",{},{},{:.3},\"{}\",\"{}\"",
                    v.mismatch.name,
                    e.name(),
                    r.test.name(),
                    r.group,
                    r.key,
                    r.stable,
                    r.passed(),
                    r.peak_beta_rad.to_degrees(),
                    crit.join("; "),
                    figs.join("; ")
                )?;
            }
        }
    }
    w.flush()
}

/// A table cell's verdict: a failed criterion stands out in bold.
fn mark(pass: bool) -> &'static str {
    if pass {
        "pass"
    } else {
        "**FAIL**"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::mismatch;
    use crate::sim::standard::Criterion;
    use crate::sim::study::table4;

    #[test]
    fn a_row_per_criterion_and_group_with_pass_counts() {
        let run = |k: &str, v: f64| {
            let mut r = Run::new(Test::SineWithDwell, "mu 1.00".into(), k.into());
            r.criteria.push(Criterion::at_most("ratio", v, 35.0, "%"));
            r
        };
        let v = VehicleRuns {
            mismatch: mismatch::documented()[0],
            passive: vec![run("a", 80.0), run("b", 10.0)],
            entrants: vec![
                vec![run("a", 80.0), run("b", 10.0)],
                vec![run("a", 20.0), run("b", 12.0)],
            ],
        };
        let entrants = [
            Entrant {
                mode: Mode::Off,
                weights: table4(),
                envelope: None,
            },
            Entrant {
                mode: Mode::MpcCoupled,
                weights: table4(),
                envelope: None,
            },
        ];
        let t = criteria_table(&v, &entrants);
        assert!(t.contains("| sine with dwell | mu 1.00 | ratio | <= 35.0 % | **FAIL** 1/2 (80.0) | pass 2/2 (20.0) |"), "{t}");
        // No ISO 3888-2 limit among the runs (a `--test` subset): no limit row to fail.
        assert!(!t.contains("ISO 3888-2 limit"), "{t}");
        assert!(mismatch_table(&[v], &entrants).contains("| nominal |"));
    }
}
