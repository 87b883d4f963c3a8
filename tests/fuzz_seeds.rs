//! The checked-in corpus of bad input (`fuzz/seeds/TARGET/`, the fuzz targets' seeds too),
//! replayed through each target's property on the stable toolchain: candump logs that are
//! binary, truncated, not UTF-8, with NUL bytes, CRLF or unknown frame syntax; DBCs with
//! malformed lines, wrong lengths, a zero factor, a duplicate identifier; controller inputs of
//! NaN and infinities in every mode; gateway runs with every injected fault, and the cases the
//! oracle's proptest runs shrank to. A new crash of a fuzz campaign goes into the same folder.

#[path = "../fuzz/props.rs"]
mod props;

use std::fs;
use std::path::Path;

/// Every file of `fuzz/seeds/<target>/` through `property`; at least `min` of them.
fn replay(target: &str, min: usize, property: impl Fn(&[u8])) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut files: Vec<_> = fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    files.sort();
    assert!(files.len() >= min, "{target}: {} seeds", files.len());
    for f in files {
        let data = fs::read(&f).expect("a seed file");
        eprintln!("{target}: {}", f.display());
        property(&data);
    }
}

#[test]
fn candump_logs() {
    replay("candump_line", 8, props::candump_lines);
    // Lines of a megabyte (built here rather than checked in), with and without a newline.
    let good = "(1.000000) vcan0 0B1#0000000000000000\n";
    let huge = format!(
        "{good}(1.001000) vcan0 0B1#{}\n{good}",
        "00".repeat(1 << 19)
    );
    props::candump_lines(huge.as_bytes());
    props::candump_lines(format!("{good}{}", "A".repeat(1 << 20)).as_bytes());
}

#[test]
fn dbcs() {
    replay("dbc_parse", 11, props::dbc_parse);
}

#[test]
fn frames() {
    replay("frame_decode", 3, props::frame_decode);
}

#[test]
fn controller_inputs() {
    replay("controller_step", 9, props::controller_step);
}

#[test]
fn gateway_runs() {
    replay("gateway_step", 6, |d| {
        props::gateway_active(d);
    });
}
