//! `exp(-x)` for the exponential decays of the per-event path (tracker activities, eq. 3, and
//! the seeding cells), without a libm call: `2^-n` from the exponent bits times a degree-7
//! polynomial on the reduced argument (`|t| <= ln 2 / 2`), and for the short gaps between
//! close events (`x < 1/16`, nearly every call) a fifth-order series evaluated in parallel
//! halves. Relative error below 1e-8.

const LOG2_E: f64 = std::f64::consts::LOG2_E;
const LN_2: f64 = std::f64::consts::LN_2;

/// `exp(-x)` for `x >= 0` (and `1` for negative or NaN `x`, a decay never grows); `0` beyond
/// `x = 700`.
#[inline]
pub fn exp_neg(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 1.0;
    }
    if x < 0.0625 {
        // 1 - x + x^2/2 - x^3/6 + x^4/24 - x^5/120 (the next term is below 3e-10 here).
        let x2 = x * x;
        return (1.0 - x)
            + x2 * (0.5 - x * (1.0 / 6.0))
            + x2 * x2 * (1.0 / 24.0 - x * (1.0 / 120.0));
    }
    if x > 700.0 {
        return 0.0;
    }
    // exp(-x) = 2^-n * exp(-t), with n = round(x log2 e) and t = x - n ln 2.
    let n = (x * LOG2_E + 0.5) as i64;
    let t = x - n as f64 * LN_2;
    // exp(-t) by Horner on the Taylor series (|t| <= 0.347: the 8th term is below 6e-9).
    let p = 1.0
        - t * (1.0
            - t * (0.5
                - t * (1.0 / 6.0
                    - t * (1.0 / 24.0
                        - t * (1.0 / 120.0 - t * (1.0 / 720.0 - t * (1.0 / 5040.0)))))));
    f64::from_bits(((1023 - n) as u64) << 52) * p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_exp_to_1e_8() {
        for k in 0..800_000 {
            let x = if k < 100_000 {
                k as f64 * 1e-6
            } else {
                (k - 100_000) as f64 * 0.001
            };
            let (a, b) = (exp_neg(x), (-x).exp());
            assert!((a - b).abs() <= 1e-8 * b, "{x}: {a} vs {b}");
        }
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(-3.0), 1.0);
        assert_eq!(exp_neg(f64::NAN), 1.0);
        assert_eq!(exp_neg(701.0), 0.0);
        assert_eq!(exp_neg(f64::INFINITY), 0.0);
    }
}
