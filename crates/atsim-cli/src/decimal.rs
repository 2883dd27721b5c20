//! Numbers of `signals.csv` written without `core::fmt`: the same bytes as Rust's `{}` for an
//! `f64` (the shortest decimal that reads back to the same value, laid out without an exponent:
//! `1`, `0.25`, `0.0000001`, `-0`, `1000000000000000000000`) and for an `i64`.
//!
//! The digits come from Żmij (the `zmij` crate, already a dependency of `serde_json`), which
//! gives the shortest correctly rounded decimal as `core`'s Grisu/Dragon does; only its layout
//! differs (`1.0`, `1e-7`, `1e21`), so the digits and the decimal exponent are read back from its
//! text and laid out as `{}` does. `core::fmt` took about 21 000 instructions a 23-column row
//! (80 % of an `atsim run` of `compact` UDDS at 0.01 s samples).

/// Appends `x` as `format!("{x}")` writes it.
pub fn push_f64(out: &mut Vec<u8>, x: f64) {
    if !x.is_finite() {
        out.extend_from_slice(if x.is_nan() {
            b"NaN"
        } else if x > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    if may_tie(x) {
        // `write!` into a `Vec` cannot fail.
        let _ = std::io::Write::write_fmt(out, format_args!("{x}"));
        return;
    }
    let mut buf = zmij::Buffer::new();
    let text = buf.format_finite(x).as_bytes();
    // An exponent is at most `e-324`: its `e` is among the last five bytes.
    let tail = text.len().saturating_sub(5);
    match text[tail..]
        .iter()
        .position(|&c| c == b'e')
        .map(|i| tail + i)
    {
        // Żmij's fixed layout (`12.5`, `0.001`, `100.0`) is `{}`'s but for an integer's `.0`
        // (the shortest digits have no other trailing zero).
        None => out.extend_from_slice(text.strip_suffix(b".0").unwrap_or(text)),
        Some(e) => push_scientific(out, &text[..e], parse_exponent(&text[e + 1..])),
    }
}

/// Whether two shortest decimals of `x` may lie equally near it: `x`'s exact decimal then has
/// at most 18 significant digits, the last a 5 (`2^-25 = 2.98023223876953125e-8`). Żmij takes the
/// even last digit of such a tie (`...312`), `{}` rounds it up (`...313`), so those few `x` (few
/// bits of significand: exact decimals that short) are written by `core::fmt`. With `x = m 2^e`,
/// `m` odd: for `e < 0` the exact decimal's digits are those of `m 5^-e`; an integer below 2^53
/// is its own shortest decimal, a larger one is left to `core::fmt`.
fn may_tie(x: f64) -> bool {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (sig, exp) = if biased == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    if sig == 0 {
        return false;
    }
    let tz = sig.trailing_zeros() as i32;
    let (m, e) = (sig >> tz, exp + tz);
    if e >= 0 {
        return x.abs() >= 9_007_199_254_740_992.0;
    }
    let k = (-e) as u32;
    k <= 26 && u128::from(m) * 5u128.pow(k) < 1_000_000_000_000_000_000
}

/// Appends Żmij's `mantissa` `e` `exp` (`-1.5e-7`, `1e21`) in `{}`'s layout without an exponent.
fn push_scientific(out: &mut Vec<u8>, mantissa: &[u8], exp: i32) {
    let (negative, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    // The significant digits `d` and the point's place `point`: x = 0.d * 10^point.
    let mut digits = [0u8; 32];
    let mut n = 0usize;
    let mut point = exp;
    let mut before_point = true;
    for &c in mantissa {
        if c == b'.' {
            before_point = false;
        } else if n == 0 && c == b'0' {
            // A leading zero: after the point it moves the first digit one place down.
            if !before_point {
                point -= 1;
            }
        } else if n < digits.len() {
            digits[n] = c;
            n += 1;
            if before_point {
                point += 1;
            }
        }
    }
    while n > 0 && digits[n - 1] == b'0' {
        n -= 1;
    }
    if negative {
        out.push(b'-');
    }
    let d = &digits[..n];
    if n == 0 {
        out.push(b'0');
    } else if point <= 0 {
        out.extend_from_slice(b"0.");
        out.resize(out.len() + point.unsigned_abs() as usize, b'0');
        out.extend_from_slice(d);
    } else if (point as usize) < n {
        let p = point as usize;
        out.extend_from_slice(&d[..p]);
        out.push(b'.');
        out.extend_from_slice(&d[p..]);
    } else {
        out.extend_from_slice(d);
        out.resize(out.len() + (point as usize - n), b'0');
    }
}

/// The exponent of Żmij's `e-7`, `e21` or `e+21`.
fn parse_exponent(t: &[u8]) -> i32 {
    let (sign, t) = match t.split_first() {
        Some((b'-', rest)) => (-1, rest),
        Some((b'+', rest)) => (1, rest),
        _ => (1, t),
    };
    sign * t
        .iter()
        .fold(0i32, |a, &c| a * 10 + i32::from(c.wrapping_sub(b'0')))
}

/// Appends `v` as `format!("{v}")` writes it.
pub fn push_i64(out: &mut Vec<u8>, v: i64) {
    if v < 0 {
        out.push(b'-');
    }
    let mut u = v.unsigned_abs();
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (u % 10) as u8;
        u /= 10;
        if u == 0 {
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(x: f64) {
        let mut out = Vec::new();
        push_f64(&mut out, x);
        assert_eq!(
            std::str::from_utf8(&out).unwrap(),
            format!("{x}"),
            "bits {:#x}",
            x.to_bits()
        );
    }

    #[test]
    fn floats_are_written_as_display_writes_them() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.25,
            100.0,
            1e-7,
            1.5e-7,
            1e15,
            1e16,
            1e21,
            1e22,
            1.2345e300,
            -1e-300,
            5e-324,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            123456789.0,
            0.30000000000000004,
            9007199254740993.0,
            2.9802322387695312e-8,
            5.960464477539063e-8,
            0.5f64.powi(30),
            3.0 * 0.5f64.powi(40),
            2f64.powi(60),
            2f64.powi(80) * 3.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            same(x);
        }
        // Random bit patterns, and values of the columns' usual sizes.
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for _ in 0..300_000 {
            same(f64::from_bits(next()));
            let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let scale = 10f64.powi((next() % 24) as i32 - 12);
            same(u * scale);
            same(-u * scale * 7.0);
            same((next() % 200_000) as f64 * 0.01);
            // Few bits of significand: short exact decimals, the ties among them.
            let m = (next() % (1 << 20)) as f64;
            same(m * 2f64.powi((next() % 120) as i32 - 80));
        }
    }

    #[test]
    fn integers_are_written_as_display_writes_them() {
        for v in [0, 1, -1, 9, 10, -10, 12345, i64::MAX, i64::MIN] {
            let mut out = Vec::new();
            push_i64(&mut out, v);
            assert_eq!(std::str::from_utf8(&out).unwrap(), v.to_string());
        }
    }
}
