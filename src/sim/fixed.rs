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

/// "00" to "99": two digits per division.
const PAIRS: &[u8; 200] = b"\
0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// Append `x` with `decimals` (at most 9) digits after the point to `out`.
pub fn push_fixed(out: &mut Vec<u8>, x: f64, decimals: usize) {
    let d = decimals.min(9);
    let p = x.abs() * POW10[d];
    if !p.is_finite() || p >= 4.0e15 {
        // Beyond 2^52 the fraction is gone (and NaN or infinite): std formats it.
        let _ = write!(out, "{x:.d$}");
        return;
    }
    // Below 2^52 the integer part is exact as an integer (i64: one instruction each way) and
    // p - trunc(p) is exact: f is p.fract().
    let whole = p as i64;
    let f = p - whole as f64;
    // Near a half the product's rounding could decide: std formats it.
    if (f - 0.5).abs() < 8.0 * f64::EPSILON * p.max(1.0) {
        let _ = write!(out, "{x:.d$}");
        return;
    }
    // p.round(): half away from zero, here only away from a half.
    let n = whole as u64 + u64::from(f >= 0.5);
    let mut buf = [0u8; 24];
    let at = write_fixed(&mut buf, n, d, x.is_sign_negative());
    out.extend_from_slice(&buf[at..]);
}

/// `n` / 10^`d` in decimal with `d` digits after the point, signed when `negative`, written
/// at the end of `buf`; returns where it begins.
fn write_fixed(buf: &mut [u8; 24], mut n: u64, d: usize, negative: bool) -> usize {
    let mut at = buf.len();
    let pair = |buf: &mut [u8; 24], at: &mut usize, r: u64| {
        *at -= 2;
        let r = r as usize * 2;
        buf[*at..*at + 2].copy_from_slice(&PAIRS[r..r + 2]);
    };
    // Fraction digits, two at a time, from the right.
    for _ in 0..d / 2 {
        pair(buf, &mut at, n % 100);
        n /= 100;
    }
    if d % 2 == 1 {
        at -= 1;
        buf[at] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    if d > 0 {
        at -= 1;
        buf[at] = b'.';
    }
    // At least one integer digit.
    while n >= 100 {
        pair(buf, &mut at, n % 100);
        n /= 100;
    }
    if n >= 10 {
        pair(buf, &mut at, n);
    } else {
        at -= 1;
        buf[at] = b'0' + n as u8;
    }
    if negative {
        at -= 1;
        buf[at] = b'-';
    }
    at
}

/// Append the decimal digits of `n` to `out`.
pub fn push_uint(out: &mut Vec<u8>, n: u64) {
    let mut buf = [0u8; 24];
    let at = write_fixed(&mut buf, n, 0, false);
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
        // Every digit pair, the point and the sign in place, at every width.
        for d in 0..=9 {
            for k in 0..2_000 {
                let x = (k as f64 - 1000.0) * 0.731 * 10f64.powi(d as i32 - 4);
                assert_eq!(ours(x, d), std_of(x, d), "{x:e} at {d}");
            }
        }
    }

    #[test]
    fn integers_are_written_as_std_writes_them() {
        for n in [0, 1, 9, 10, 99, 100, 101, 4_294_967_295, u64::MAX] {
            let mut s = Vec::new();
            push_uint(&mut s, n);
            assert_eq!(String::from_utf8(s).unwrap(), n.to_string());
        }
    }
}
