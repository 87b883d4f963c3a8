//! The per-frame codec path does not allocate: identifier lookup, E2E verify, decode into a
//! preallocated slice, encode, E2E protect, and the error paths (short frames, bad CRC).
//! Checked with a counting global allocator.

mod alloc_support;

use alloc_support::{allocations, Counting};
use tvgw::can::{e2e, Network};

#[global_allocator]
static GLOBAL: Counting = Counting::all_threads();

#[test]
fn decode_encode_and_e2e_do_not_allocate() {
    let net = Network::embedded();
    let mux = Network::parse(include_str!("fixtures/multiplexed.dbc"), "multiplexed.dbc").unwrap();
    let mut out = vec![0.0f64; 32];
    let mut frames: Vec<(u32, bool, [u8; 8])> = Vec::new();
    for (k, m) in net.messages.iter().enumerate() {
        let mut d = [(k as u8).wrapping_mul(37); 8];
        e2e::protect(m, k as u8, &mut d).unwrap();
        frames.push((m.id, m.extended, d));
    }
    for m in &mux.messages {
        frames.push((m.id, m.extended, [0x41; 8]));
    }
    let values = vec![1.0f64; 32];

    let before = allocations();
    let mut decoded = 0usize;
    for round in 0..100u8 {
        for (id, ext, data) in &frames {
            for n in [&net, &mux] {
                let Some(i) = n.message_index(*id, *ext) else {
                    continue;
                };
                let m = &n.messages[i];
                if m.counter.is_some() {
                    let _ = e2e::verify(m, data);
                    let mut bad = *data;
                    bad[0] ^= 1;
                    assert!(e2e::verify(m, &bad).is_err());
                }
                m.decode(data, &mut out).unwrap();
                assert!(m.decode(&data[..3], &mut out).is_err());
                let mut buf = [0u8; 8];
                let _ = m.encode(&values[..m.signals.len()], &mut buf);
                let _ = e2e::protect(m, round, &mut buf);
                decoded += 1;
            }
        }
    }
    let after = allocations();
    assert!(decoded > 1000);
    assert_eq!(
        after - before,
        0,
        "{} allocations in {decoded} frames",
        after - before
    );
}
