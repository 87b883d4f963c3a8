//! Fixed-point decimal text for the trace CSV, byte for byte what `format!("{:.N}", x)`
//! writes, at a small fraction of its cost (the trace writes 40 numbers per 5 ms row; std's
//! exact float formatting was 29 % of a `tvgw simulate --trace` run).
//!
//! x 10^N is rounded to an integer and written with the decimal point N digits from the
//! right. That integer is std's (which rounds the exact binary value, ties to even) unless
//! the product lies within a few ulps of a half: there, and for values too large for the
//! integer path or not finite, std formats it.

use std::io::Write as _;

/// 10^n for n = 0..=9.
const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// Append `x` with `decimals` (at most 9) digits after the point to `out`.
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: usize) {
    let d = decimals.min(9);
    let p = x.abs() * POW10[d];
    // Beyond 2^52 the fraction is gone; near a half the product's rounding could decide.
    if !p.is_finite() || p >= 4.0e15 || (p.fract() - 0.5).abs() < 8.0 * f64::EPSILON * p.max(1.0) {
        let _ = write!(out, "{x:.d$}");
        return;
    }
    let mut n = p.round() as u64;
    // Written from the right: fraction digits, the point, at least one integer digit, sign.
    let mut buf = [0u8; 24];
    let mut at = buf.len();
    for _ in 0..d {
        at -= 1;
        buf[at] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    if d > 0 {
        at -= 1;
        buf[at] = b'.';
    }
    loop {
        at -= 1;
        buf[at] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    if x.is_sign_negative() {
        at -= 1;
        buf[at] = b'-';
    }
    out.extend_from_slice(&buf[at..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::noise::Noise;

    fn std_of(x: f64, d: usize) -> String {
        format!("{x:.d$}")
    }

    fn ours(x: f64, d: usize) -> String {
        let mut s = Vec::new();
        push_fixed(&mut s, x, d);
        String::from_utf8(s).unwrap()
    }

    #[test]
    fn matches_std_formatting_byte_for_byte() {
        let mut rng = Noise::new(7);
        for d in [0, 1, 2, 3, 4, 5, 6] {
            for k in 0..200_000 {
                let scale = 10f64.powi((k % 13) - 6);
                let x = (rng.uniform() - 0.5) * scale;
                assert_eq!(ours(x, d), std_of(x, d), "{x:e} at {d}");
            }
            // Halves, negative zero, integers, the large and the odd.
            for x in [
                0.0,
                -0.0,
                0.5,
                -0.5,
                1.5,
                2.5,
                0.125,
                -0.125,
                1e-9,
                -1e-9,
                123456.0,
                1e15,
                -2.5e15,
                1e300,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                0.00005,
                0.00015,
                5867.35,
                26.388_888_888_888_89,
            ] {
                assert_eq!(ours(x, d), std_of(x, d), "{x:e} at {d}");
            }
        }
    }
}
