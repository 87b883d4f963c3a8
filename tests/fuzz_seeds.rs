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

use tvgw::can::map::SignalMap;
use tvgw::can::{DbcError, Network};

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
    replay("dbc_parse", 13, props::dbc_parse);
    replay("dbc_parse", 13, both_loads_as_two);
    // The seed of the whole network within the campaign's input limit (8 kB) compiles, and
    // the map loads on it: the fuzzer starts from an input that reaches every check.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/dbc_parse");
    let text = fs::read_to_string(dir.join("whole_network_short_comments.dbc")).expect("seed");
    assert!(text.len() <= 8192, "{} bytes", text.len());
    let net = Network::parse(&text, "seed.dbc").expect("compiles");
    assert_eq!(net.messages.len(), Network::embedded().messages.len());
    SignalMap::embedded(&net).expect("the map loads");
}

/// `Network::parse_both` (the property's one parse) gives what the two loads give.
fn both_loads_as_two(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let show = |r: Result<&Network, &DbcError>| match r {
        Ok(n) => format!(
            "{:?}",
            n.messages.iter().map(|m| (m.id, m.len)).collect::<Vec<_>>()
        ),
        Err(e) => e.to_string(),
    };
    let lenient = Network::parse_lenient(&text, "f.dbc");
    let strict = Network::parse(&text, "f.dbc");
    match Network::parse_both(&text, "f.dbc") {
        Err(e) => {
            assert_eq!(lenient.err().map(|l| l.to_string()), Some(e.to_string()));
            assert_eq!(strict.err().map(|l| l.to_string()), Some(e.to_string()));
        }
        Ok((lax, strict_too)) => {
            let warnings = |r: &Result<(Network, Vec<_>), DbcError>| match r {
                Ok((n, w)) => format!("{} {w:?}", show(Ok(n))),
                Err(e) => show(Err(e)),
            };
            assert_eq!(warnings(&lax), warnings(&lenient));
            assert_eq!(show(strict_too.as_ref()), show(strict.as_ref()));
        }
    }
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
