//! `exp` and `ln` without a division, for the simulator's fast path.
//!
//! `libm`'s `exp` and `log` (FreeBSD's) each end in a division and cost 30-40 ns of latency; a
//! moving board's pixels call them several million times a sweep. These are table-driven
//! (64-entry tables of correctly rounded constants, in the source) and use only IEEE-754
//! additions, multiplications and bit operations, so they too give the same bits on every
//! platform (Rust contracts no multiply-add). They are not `libm`'s bits: [`exp`] lies within
//! [`EXP_TOL_REL`] of `libm::exp` (relative), [`ln`] within [`LN_TOL_ABS`] of `libm::log`
//! plus [`EXP_TOL_REL`] of its magnitude; the tests check both bounds. Outside their fast
//! ranges (`exp` below −708 or above 709, `ln` of a subnormal, zero, negative, infinite or NaN
//! argument) both are `libm`'s own.
//!
//! The plain versions they are tested against are `libm::exp` and `libm::log`; the pixel model
//! uses those in its exact solver ([`super::pixel::Libm`]).

/// The bound on [`exp`]'s relative difference from `libm::exp` (`2⁻⁵⁰`, 4 ulp).
pub const EXP_TOL_REL: f64 = 1.0 / (1u64 << 50) as f64;
/// The bound on [`ln`]'s absolute difference from `libm::log` near 1 (`2⁻⁵¹`, about 4.4e-16),
/// to which [`EXP_TOL_REL`] of the logarithm's magnitude adds.
pub const LN_TOL_ABS: f64 = 1.0 / (1u64 << 51) as f64;

/// `64/ln 2`.
const INV_LN2_64: f64 = 92.332_482_616_893_66;
/// `ln 2 / 64` in two parts, the first with 33 significant bits (so `k · HI` is exact).
const LN2_64_HI: f64 = f64::from_bits(0x3f862e42fef00000);
const LN2_64_LO: f64 = f64::from_bits(0x3d7473de6af278ed);
/// `ln 2` in two parts (`libm`'s), the first with 32 significant bits.
const LN2_HI: f64 = f64::from_bits(0x3fe62e42fee00000);
const LN2_LO: f64 = f64::from_bits(0x3dea39ef35793c76);
/// `1.5 · 2⁵²`: adding it rounds a double below 2⁵¹ to a whole number (to nearest, even).
const SHIFT: f64 = 6_755_399_441_055_744.0;

/// `2^(j/64)`, correctly rounded (bits).
const EXP2_64: [u64; 64] = [
    0x3ff0000000000000,
    0x3ff02c9a3e778061,
    0x3ff059b0d3158574,
    0x3ff0874518759bc8,
    0x3ff0b5586cf9890f,
    0x3ff0e3ec32d3d1a2,
    0x3ff11301d0125b51,
    0x3ff1429aaea92de0,
    0x3ff172b83c7d517b,
    0x3ff1a35beb6fcb75,
    0x3ff1d4873168b9aa,
    0x3ff2063b88628cd6,
    0x3ff2387a6e756238,
    0x3ff26b4565e27cdd,
    0x3ff29e9df51fdee1,
    0x3ff2d285a6e4030b,
    0x3ff306fe0a31b715,
    0x3ff33c08b26416ff,
    0x3ff371a7373aa9cb,
    0x3ff3a7db34e59ff7,
    0x3ff3dea64c123422,
    0x3ff4160a21f72e2a,
    0x3ff44e086061892d,
    0x3ff486a2b5c13cd0,
    0x3ff4bfdad5362a27,
    0x3ff4f9b2769d2ca7,
    0x3ff5342b569d4f82,
    0x3ff56f4736b527da,
    0x3ff5ab07dd485429,
    0x3ff5e76f15ad2148,
    0x3ff6247eb03a5585,
    0x3ff6623882552225,
    0x3ff6a09e667f3bcd,
    0x3ff6dfb23c651a2f,
    0x3ff71f75e8ec5f74,
    0x3ff75feb564267c9,
    0x3ff7a11473eb0187,
    0x3ff7e2f336cf4e62,
    0x3ff82589994cce13,
    0x3ff868d99b4492ed,
    0x3ff8ace5422aa0db,
    0x3ff8f1ae99157736,
    0x3ff93737b0cdc5e5,
    0x3ff97d829fde4e50,
    0x3ff9c49182a3f090,
    0x3ffa0c667b5de565,
    0x3ffa5503b23e255d,
    0x3ffa9e6b5579fdbf,
    0x3ffae89f995ad3ad,
    0x3ffb33a2b84f15fb,
    0x3ffb7f76f2fb5e47,
    0x3ffbcc1e904bc1d2,
    0x3ffc199bdd85529c,
    0x3ffc67f12e57d14b,
    0x3ffcb720dcef9069,
    0x3ffd072d4a07897c,
    0x3ffd5818dcfba487,
    0x3ffda9e603db3285,
    0x3ffdfc97337b9b5f,
    0x3ffe502ee78b3ff6,
    0x3ffea4afa2a490da,
    0x3ffefa1bee615a27,
    0x3fff50765b6e4540,
    0x3fffa7c1819e90d8,
];

/// `1/c_j`, `c_j = 1 + (j + 1/2)/64`, correctly rounded (bits).
const INV_C: [u64; 64] = [
    0x3fefc07f01fc07f0,
    0x3fef44659e4a4271,
    0x3feecc07b301ecc0,
    0x3fee573ac901e574,
    0x3fede5d6e3f8868a,
    0x3fed77b654b82c34,
    0x3fed0cb58f6ec074,
    0x3feca4b3055ee191,
    0x3fec3f8f01c3f8f0,
    0x3febdd2b899406f7,
    0x3feb7d6c3dda338b,
    0x3feb2036406c80d9,
    0x3feac5701ac5701b,
    0x3fea6d01a6d01a6d,
    0x3fea16d3f97a4b02,
    0x3fe9c2d14ee4a102,
    0x3fe970e4f80cb872,
    0x3fe920fb49d0e229,
    0x3fe8d3018d3018d3,
    0x3fe886e5f0abb04a,
    0x3fe83c977ab2bedd,
    0x3fe7f405fd017f40,
    0x3fe7ad2208e0ecc3,
    0x3fe767dce434a9b1,
    0x3fe724287f46debc,
    0x3fe6e1f76b4337c7,
    0x3fe6a13cd1537290,
    0x3fe661ec6a5122f9,
    0x3fe623fa77016240,
    0x3fe5e75bb8d015e7,
    0x3fe5ac056b015ac0,
    0x3fe571ed3c506b3a,
    0x3fe5390948f40feb,
    0x3fe5015015015015,
    0x3fe4cab88725af6e,
    0x3fe49539e3b2d067,
    0x3fe460cbc7f5cf9a,
    0x3fe42d6625d51f87,
    0x3fe3fb013fb013fb,
    0x3fe3c995a47babe7,
    0x3fe3991c2c187f63,
    0x3fe3698df3de0748,
    0x3fe33ae45b57bcb2,
    0x3fe30d190130d190,
    0x3fe2e025c04b8097,
    0x3fe2b404ad012b40,
    0x3fe288b01288b013,
    0x3fe25e22708092f1,
    0x3fe23456789abcdf,
    0x3fe20b470c67c0d9,
    0x3fe1e2ef3b3fb874,
    0x3fe1bb4a4046ed29,
    0x3fe19453808ca29c,
    0x3fe16e0689427379,
    0x3fe1485f0e0acd3b,
    0x3fe12358e75d3033,
    0x3fe0fef010fef011,
    0x3fe0db20a88f4696,
    0x3fe0b7e6ec259dc8,
    0x3fe0953f39010954,
    0x3fe073260a47f7c6,
    0x3fe05197f7d73404,
    0x3fe03091b51f5e1a,
    0x3fe0101010101010,
];

/// `ln c_j`, correctly rounded (bits).
const LN_C: [u64; 64] = [
    0x3f7fe02a6b106789,
    0x3f97b91b07d5b11b,
    0x3fa39e87b9febd60,
    0x3fab42dd711971bf,
    0x3fb16536eea37ae1,
    0x3fb51b073f06183f,
    0x3fb8c345d6319b21,
    0x3fbc5e548f5bc743,
    0x3fbfec9131dbeabb,
    0x3fc1b72ad52f67a0,
    0x3fc371fc201e8f74,
    0x3fc526e5e3a1b438,
    0x3fc6d60fe719d21d,
    0x3fc87fa06520c911,
    0x3fca23bc1fe2b563,
    0x3fcbc286742d8cd6,
    0x3fcd5c216b4fbb91,
    0x3fcef0adcbdc5936,
    0x3fd0402594b4d041,
    0x3fd1058bf9ae4ad5,
    0x3fd1c898c16999fb,
    0x3fd2895a13de86a3,
    0x3fd347dd9a987d55,
    0x3fd404308686a7e4,
    0x3fd4be5f957778a1,
    0x3fd5767717455a6c,
    0x3fd62c82f2b9c795,
    0x3fd6e08eaa2ba1e4,
    0x3fd792a55fdd47a2,
    0x3fd842d1da1e8b17,
    0x3fd8f11e873662c7,
    0x3fd99d958117e08b,
    0x3fda484090e5bb0a,
    0x3fdaf1293247786b,
    0x3fdb9858969310fb,
    0x3fdc3dd7a7cdad4d,
    0x3fdce1af0b85f3eb,
    0x3fdd83e7258a2f3e,
    0x3fde24881a7c6c26,
    0x3fdec399d2468cc0,
    0x3fdf6123fa7028ac,
    0x3fdffd2e0857f498,
    0x3fe04bdf9da926d2,
    0x3fe0986f4f573521,
    0x3fe0e44985d1cc8c,
    0x3fe12f719593efbc,
    0x3fe179eabbd899a1,
    0x3fe1c3b81f713c25,
    0x3fe20cdcd192ab6e,
    0x3fe2555bce98f7cb,
    0x3fe29d37fec2b08b,
    0x3fe2e47436e40268,
    0x3fe32b1339121d71,
    0x3fe37117b54747b6,
    0x3fe3b68449fffc23,
    0x3fe3fb5b84d16f42,
    0x3fe43f9fe2f9ce67,
    0x3fe48353d1ea88df,
    0x3fe4c679afccee3a,
    0x3fe50913cc01686b,
    0x3fe54b2467999498,
    0x3fe58cadb5cd7989,
    0x3fe5cdb1dc6c1765,
    0x3fe60e32f44788d9,
];

/// `e^x`: `2^(k/64) · e^r` with `k` the nearest whole number to `64 x / ln 2`, `|r| ≤ ln 2/128`
/// and `e^r` by its Taylor polynomial of degree 6 (truncation below `4e-19`).
#[inline]
pub fn exp(x: f64) -> f64 {
    if !(-708.0..=709.0).contains(&x) {
        return libm::exp(x);
    }
    let kd = (x * INV_LN2_64 + SHIFT) - SHIFT;
    let k = kd as i64;
    // Exact: k·HI has at most 50 bits, and x − k·HI is a difference within a factor of two.
    let r = (x - kd * LN2_64_HI) - kd * LN2_64_LO;
    let p = r + r
        * r
        * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0)))));
    // 2^(k/64) = 2^(k div 64) · 2^((k mod 64)/64): the first goes into the exponent bits
    // (a normal result for x in the fast range).
    let j = (k & 63) as usize;
    let e = k >> 6;
    let scale = f64::from_bits(EXP2_64[j].wrapping_add((e as u64) << 52));
    scale + scale * p
}

/// `ln x`: with `x = 2^e · m`, `m ∈ [1, 2)`, and `c` the centre of `m`'s 64th of `[1, 2)`,
/// `ln x = e ln 2 + ln c + ln(1 + (m − c)/c)`, the last by its Taylor polynomial of degree 8
/// (`|(m − c)/c| ≤ 1/129`, truncation below `2e-19`).
#[inline]
pub fn ln(x: f64) -> f64 {
    let bits = x.to_bits();
    // Positive, normal and finite: the exponent field in 1..=2046 and the sign clear.
    let field = bits >> 52;
    if !(1..=2046).contains(&field) {
        return libm::log(x);
    }
    let e = field as i64 - 1023;
    let j = ((bits >> 46) & 63) as usize;
    let m = f64::from_bits((bits & ((1u64 << 52) - 1)) | (1023u64 << 52));
    let c = 1.0 + (j as f64 + 0.5) / 64.0;
    // m − c is exact (both in [1, 2)); its product with the rounded 1/c errs by 2 ulp of r.
    let r = (m - c) * f64::from_bits(INV_C[j]);
    let q = r
        * r
        * (-0.5
            + r * (1.0 / 3.0
                + r * (-0.25 + r * (0.2 + r * (-1.0 / 6.0 + r * (1.0 / 7.0 + r * (-0.125)))))));
    let ed = e as f64;
    ed * LN2_HI + (f64::from_bits(LN_C[j]) + (ed * LN2_LO + (r + q)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn exp_ok(x: f64) -> Result<(), String> {
        let (f, l) = (exp(x), libm::exp(x));
        if f == l || (f - l).abs() <= EXP_TOL_REL * l.abs() {
            Ok(())
        } else {
            Err(format!("exp({x:e}) = {f:e}, libm {l:e}"))
        }
    }

    fn ln_ok(x: f64) -> Result<(), String> {
        let (f, l) = (ln(x), libm::log(x));
        if f == l || (f - l).abs() <= LN_TOL_ABS + EXP_TOL_REL * l.abs() {
            Ok(())
        } else {
            Err(format!("ln({x:e}) = {f:e}, libm {l:e}"))
        }
    }

    /// The tables are the constants they claim, to an ulp of `libm`'s own.
    #[test]
    fn the_tables_are_their_constants() {
        for j in 0..64 {
            let t = f64::from_bits(EXP2_64[j]);
            assert!(
                (t - libm::exp2(j as f64 / 64.0)).abs() <= 2.3e-16 * t,
                "{j}"
            );
            let c = 1.0 + (j as f64 + 0.5) / 64.0;
            assert!((f64::from_bits(INV_C[j]) * c - 1.0).abs() <= 2.3e-16, "{j}");
            assert!(
                (f64::from_bits(LN_C[j]) - libm::log(c)).abs() <= 1.2e-16,
                "{j}"
            );
        }
    }

    /// Dense sweeps over the pixels' ranges (decay factors, log intensities) and the table
    /// boundaries, and the special values.
    #[test]
    fn exp_and_ln_agree_with_libm_on_dense_sweeps() {
        for i in 0..200_000 {
            let x = -(i as f64) * 3.7e-4;
            exp_ok(x).unwrap_or_else(|m| panic!("{m}"));
            exp_ok(-x).unwrap_or_else(|m| panic!("{m}"));
            let y = 0.001 + i as f64 * 5.1e-4;
            ln_ok(y).unwrap_or_else(|m| panic!("{m}"));
        }
        for k in -70_000i64..70_000 {
            // Around the exp reduction's switch points and ln's interval boundaries.
            let x = k as f64 * LN2_64_HI / 2.0;
            for d in [-1e-15, 0.0, 1e-15] {
                exp_ok(x + d).unwrap_or_else(|m| panic!("{m}"));
            }
            let y = 1.0 + (k.rem_euclid(64) as f64) / 64.0;
            let y = y * libm::exp2((k / 64 % 40) as f64);
            for v in [
                y,
                f64::from_bits(y.to_bits() - 1),
                f64::from_bits(y.to_bits() + 1),
            ] {
                ln_ok(v).unwrap_or_else(|m| panic!("{m}"));
            }
        }
        for x in [0.0, -0.0, 1.0, -1.0, 1e-310, f64::MIN_POSITIVE, f64::MAX] {
            assert_eq!(ln(x).to_bits(), libm::log(x).to_bits(), "ln({x})");
        }
        assert!(ln(f64::NAN).is_nan() && ln(-2.0).is_nan());
        assert_eq!(ln(f64::INFINITY), f64::INFINITY);
        for x in [
            -800.0,
            -708.5,
            709.5,
            800.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(exp(x).to_bits(), libm::exp(x).to_bits(), "exp({x})");
        }
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(ln(1.0), 0.0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        #[test]
        fn exp_agrees_with_libm(x in -708.0f64..709.0) {
            let r = exp_ok(x);
            prop_assert!(r.is_ok(), "{:?}", r);
        }

        #[test]
        fn ln_agrees_with_libm(x in prop_oneof![1e-300f64..1e300, 0.0f64..4.0, 0.99f64..1.01]) {
            let r = ln_ok(x);
            prop_assert!(r.is_ok(), "{:?}", r);
        }

        #[test]
        fn ln_agrees_with_libm_on_any_positive_normal(bits in 0x0010_0000_0000_0000u64..0x7fef_ffff_ffff_ffff) {
            let x = f64::from_bits(bits);
            let r = ln_ok(x);
            prop_assert!(r.is_ok(), "{:?}", r);
        }
    }
}
