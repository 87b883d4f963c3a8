//! Decode throughput of the DBC codec: frames per second for WHEEL_SPEEDS (Intel, four 13-bit
//! signals across byte boundaries), IMU (Motorola), a multiplexed message (extended
//! multiplexing, two levels), a 64-byte CAN FD message, the full receive path (identifier
//! lookup + E2E verify + decode), the transmit path (encode + E2E protect), and the E2E check
//! of one frame under each scheme of the production-style fixture network.
//!
//! Each iteration works on a batch of 1024 different payloads, so criterion's "elem/s" is
//! frames per second. Compare the groups of one run with each other, not across machines.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use tvgw::can::map::SignalMap;
use tvgw::can::{e2e, CanFrame, Network};

const BATCH: usize = 1024;

fn payloads(seed: u64) -> Vec<[u8; 8]> {
    let mut s = seed;
    (0..BATCH)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s.to_le_bytes()
        })
        .collect()
}

/// Decode every payload of `data` with `m` (one criterion element per frame).
fn bench_decode<const N: usize>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    label: &str,
    m: &tvgw::can::Message,
    data: &[[u8; N]],
) {
    let mut out = vec![0.0; m.signals.len()];
    g.bench_function(BenchmarkId::new("message", label), |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for d in data {
                m.decode(black_box(d), &mut out).ok();
                acc += out[0];
            }
            black_box(acc)
        })
    });
}

fn decode(c: &mut Criterion) {
    let net = Network::embedded();
    let mux = Network::parse(
        include_str!("../tests/fixtures/multiplexed.dbc"),
        "multiplexed.dbc",
    )
    .expect("fixture compiles");
    let mut g = c.benchmark_group("decode");
    g.throughput(Throughput::Elements(BATCH as u64));
    let cases = [
        ("WHEEL_SPEEDS", &net, "WHEEL_SPEEDS"),
        ("IMU", &net, "IMU"),
        ("SIMPLE_MUX", &mux, "SIMPLE_MUX"),
        ("EXT_MUX", &mux, "EXT_MUX"),
    ];
    for (label, n, name) in cases {
        let m = &n.messages[n.message_by_name(name).expect("message exists")];
        bench_decode(&mut g, label, m, &payloads(7));
    }
    // A 64-byte CAN FD message: nine signals anywhere in the payload, up to 64 bits wide.
    let fd = Network::parse(
        include_str!("../tests/fixtures/fd_long_names.dbc"),
        "fd_long_names.dbc",
    )
    .expect("fixture compiles");
    let m = &fd.messages[fd.message_by_name("FD_WIDE").expect("message exists")];
    let data: Vec<[u8; 64]> = payloads(3)
        .chunks(8)
        .map(|c| {
            let mut d = [0u8; 64];
            for (k, p) in c.iter().enumerate() {
                d[8 * k..8 * k + 8].copy_from_slice(p);
            }
            d
        })
        .collect();
    g.throughput(Throughput::Elements(data.len() as u64));
    bench_decode(&mut g, "FD_WIDE_64", m, &data);
    g.finish();

    // The frame value that crosses the edge: built from a payload and read back.
    let mut g = c.benchmark_group("frame");
    g.throughput(Throughput::Elements(BATCH as u64));
    let classic = payloads(5);
    g.bench_function("CanFrame::new+data (classic 8 bytes)", |b| {
        b.iter(|| {
            let mut acc = 0u32;
            for d in &classic {
                if let Some(f) = CanFrame::new(0x123, false, black_box(d)) {
                    acc += u32::from(f.data()[7]);
                }
            }
            black_box(acc)
        })
    });
    g.finish();

    // Receive path: identifier lookup, E2E verify, decode; valid frames of every message.
    let mut frames = Vec::with_capacity(BATCH);
    for (k, d) in payloads(11).into_iter().enumerate() {
        let idx = k % net.messages.len();
        let m = &net.messages[idx];
        let mut data = d;
        e2e::protect(m, k as u8, &mut data).expect("protected");
        frames.push((m.id, data));
    }
    let mut g = c.benchmark_group("rx_path");
    g.throughput(Throughput::Elements(BATCH as u64));
    let mut out = [0.0; 16];
    g.bench_function("lookup+verify+decode", |b| {
        b.iter(|| {
            let mut ok = 0usize;
            for (id, data) in &frames {
                if let Some(i) = net.message_index(black_box(*id), false) {
                    let m = &net.messages[i];
                    if e2e::verify(m, data).is_ok() && m.decode(data, &mut out).is_ok() {
                        ok += 1;
                    }
                }
            }
            black_box(ok)
        })
    });
    g.finish();

    // Transmit path: encode four torque requests and the status, protect each.
    let tx: Vec<_> = [
        "MOTOR_TORQUE_REQ_FL",
        "MOTOR_TORQUE_REQ_FR",
        "MOTOR_TORQUE_REQ_RL",
        "MOTOR_TORQUE_REQ_RR",
        "TVGW_STATUS",
    ]
    .iter()
    .map(|n| &net.messages[net.message_by_name(n).expect("message exists")])
    .collect();
    let mut g = c.benchmark_group("tx_path");
    g.throughput(Throughput::Elements(tx.len() as u64));
    let torque = [0.0, f64::NAN, f64::NAN];
    let status = [1.0, 0.0, 120.0, 12.5, 2500.0, 0.8, f64::NAN, f64::NAN];
    let mut counter = 0u8;
    g.bench_function("encode+protect (one 5 ms cycle)", |b| {
        b.iter(|| {
            counter = e2e::counter_next(counter);
            let mut buf = [[0u8; 8]; 5];
            for (k, m) in tx.iter().enumerate() {
                let values: &[f64] = if k < 4 { &torque } else { &status };
                m.encode(black_box(values), &mut buf[k]).ok();
                e2e::protect(m, counter, &mut buf[k]).ok();
            }
            black_box(buf)
        })
    });
    g.finish();
}

/// One frame's E2E check under each scheme of the production-style fixture network, and
/// tvgw's own.
fn schemes(c: &mut Criterion) {
    let net = Network::parse(
        include_str!("../tests/fixtures/oem_style.dbc"),
        "oem_style.dbc",
    )
    .expect("fixture compiles");
    let map = SignalMap::parse_for_vehicle(
        include_str!("../tests/fixtures/oem_style.map.toml"),
        "oem_style.map.toml",
        &net,
        0.35,
    )
    .expect("fixture map");
    let mut g = c.benchmark_group("e2e_verify");
    g.throughput(Throughput::Elements(BATCH as u64));
    for (label, name) in [
        ("tvgw (MOTOR_STATUS_FL)", "MOTOR_STATUS_FL"),
        ("profile1 nibble (EMS_DEMAND)", "EMS_DEMAND"),
        ("xor 4 bits (SAS11)", "SAS11"),
        ("nibble sum (ESP12)", "ESP12"),
        ("bit count, split fields (WHL_SPD11)", "WHL_SPD11"),
    ] {
        let i = net.message_by_name(name).expect("message exists");
        let m = &net.messages[i];
        let scheme = *map.e2e(i).expect("scheme");
        let frames: Vec<[u8; 8]> = payloads(13)
            .into_iter()
            .enumerate()
            .map(|(k, mut d)| {
                scheme.protect(m, k as u8, &mut d).expect("protect");
                d
            })
            .collect();
        g.bench_function(label, |b| {
            b.iter(|| {
                let mut ok = 0usize;
                for d in &frames {
                    ok += usize::from(scheme.verify(m, black_box(d)).is_ok());
                }
                black_box(ok)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, decode, schemes);
criterion_main!(benches);
