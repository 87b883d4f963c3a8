//! Tests of the qualifiers on their own: which raw values pass, how physical values of a
//! scaled signal map to raw ones, and the values a sender writes for a healthy or failed
//! sensor. The map's tests (`map_tests.rs`) cover how `valid_if` is read and refused.

use std::collections::BTreeMap;

use super::*;
use crate::can::dbc::Network;

/// A 2-bit status valid at 1 or 2, a scaled 8-bit mode (raw * 0.5 - 10) valid at raw 70
/// (25.0) and raw 200 (90.0), and a 1-bit diagnosis valid at 0.
fn network() -> Network {
    let text = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 100 M: 8 A\n \
        SG_ STAT : 0|2@1+ (1,0) [0|3] \"\" A\n \
        SG_ MODE : 8|8@1+ (0.5,-10) [-10|117.5] \"\" A\n \
        SG_ DIAG : 16|1@1+ (1,0) [0|1] \"\" A\n \
        SG_ VALUE : 24|16@1+ (0.01,0) [0|655.35] \"\" A\n";
    Network::parse(text, "qualifier-test.dbc").unwrap()
}

fn qualifier(m: &Message) -> Qualifier {
    let table = BTreeMap::from([
        ("STAT".to_string(), RawValues::Many(vec![2, 1])),
        ("MODE".to_string(), RawValues::Many(vec![200, 70])),
        ("DIAG".to_string(), RawValues::One(0)),
    ]);
    Qualifier::new(&table, m).unwrap()
}

/// Physical values of M (STAT, MODE, DIAG, VALUE) with the sensor valid.
const VALID: [f64; 4] = [1.0, 25.0, 0.0, 12.5];

fn with(i: usize, v: f64) -> [f64; 4] {
    let mut values = VALID;
    values[i] = v;
    values
}

#[test]
fn the_listed_raw_values_pass_and_no_other() {
    let net = network();
    let m = &net.messages[0];
    let q = qualifier(m);
    let [stat, mode, diag] = ["STAT", "MODE", "DIAG"].map(|n| m.signal_index(n).unwrap());
    // In name order, as the map lists them.
    assert_eq!(q.signals().collect::<Vec<_>>(), [diag, mode, stat]);
    assert!(q.is_valid(m, &VALID));
    // STAT: raw 1 and 2 pass, 0 and 3 do not.
    for (raw, ok) in [(0.0, false), (1.0, true), (2.0, true), (3.0, false)] {
        assert_eq!(q.is_valid(m, &with(stat, raw)), ok, "STAT = {raw}");
    }
    // MODE is scaled: physical 25.0 and 90.0 are raw 70 and 200; the raws either side of
    // them, and 70 and 200 read as physical values, do not pass.
    for (phys, ok) in [
        (25.0, true),
        (90.0, true),
        (24.5, false),
        (25.5, false),
        (89.5, false),
        (90.5, false),
        (70.0, false),
        (-10.0, false),
    ] {
        assert_eq!(q.is_valid(m, &with(mode, phys)), ok, "MODE = {phys}");
    }
    // A decoded value rounds to its raw: 25.2 is raw 70.4, so 70.
    assert!(q.is_valid(m, &with(mode, 25.2)));
    // DIAG: 0 passes, 1 does not.
    assert!(!q.is_valid(m, &with(diag, 1.0)));
}

#[test]
fn values_no_raw_of_the_signal_can_hold_do_not_pass() {
    let net = network();
    let m = &net.messages[0];
    let q = qualifier(m);
    let diag = m.signal_index("DIAG").unwrap();
    // Negative (-1 would saturate to raw 0, which is valid), past 8 bits, not a number: the
    // frame's decoder never gives these for an 8-bit field, a caller's values may.
    for v in [
        -1.0,
        -0.6,
        256.0,
        1e12,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
    ] {
        assert!(!q.is_valid(m, &with(diag, v)), "DIAG = {v}");
    }
    // -0.4 rounds to raw 0 (-0.0), which is valid.
    assert!(q.is_valid(m, &with(diag, -0.4)));
}

#[test]
fn a_sender_writes_the_smallest_valid_and_invalid_raw_of_each_signal() {
    let net = network();
    let m = &net.messages[0];
    let q = qualifier(m);
    let [stat, mode, diag] = ["STAT", "MODE", "DIAG"].map(|n| m.signal_index(n).unwrap());
    // Valid: DIAG raw 0, MODE raw 70 (25.0), STAT raw 1; as physical values.
    assert_eq!(
        q.valid_values(m).collect::<Vec<_>>(),
        [(diag, 0.0), (mode, 25.0), (stat, 1.0)]
    );
    // Invalid: DIAG raw 1, MODE raw 0 (-10.0), STAT raw 0.
    assert_eq!(
        q.invalid_values(m).collect::<Vec<_>>(),
        [(diag, 1.0), (mode, -10.0), (stat, 0.0)]
    );
    // And they are what they say.
    let mut values = [0.0; 4];
    for (i, v) in q.valid_values(m) {
        values[i] = v;
    }
    assert!(q.is_valid(m, &values));
    for (i, v) in q.invalid_values(m) {
        assert!(!q.is_valid(m, &with(i, v)), "signal {i} = {v}");
    }
}

#[test]
fn a_qualifier_whose_every_raw_is_valid_has_no_invalid_value_to_send() {
    let net = network();
    let m = &net.messages[0];
    let table = BTreeMap::from([("DIAG".to_string(), RawValues::Many(vec![0, 1]))]);
    let q = Qualifier::new(&table, m).unwrap();
    let diag = m.signal_index("DIAG").unwrap();
    // Nothing invalid fits 1 bit: raw 0 is sent (and is valid); the first valid one is 0.
    assert_eq!(q.invalid_values(m).collect::<Vec<_>>(), [(diag, 0.0)]);
    assert_eq!(q.valid_values(m).collect::<Vec<_>>(), [(diag, 0.0)]);
    assert!(q.is_valid(m, &with(diag, 1.0)));
}
