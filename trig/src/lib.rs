//! sin and cos in single precision computed in single precision: the Cortex-M4F's FPU has no
//! double precision, and musl's `sincosf` (what `libm` gives) evaluates in f64, in software
//! there: 6,000 of a step's 7,600 instructions. Same bits on every target: only IEEE f32
//! additions and multiplications, no fused multiply-add, no tables on the hot path.
//!
//! - [`sincos`]: a radian argument (the joint angles). Cody–Waite reduction by π/2 in four parts
//!   for |x| ≤ [`REDUCED_UP_TO`]; beyond it (no arm's joint angle: a cold path) an exact
//!   reduction to a fixed-point turn with 192 bits of 1/2π (Payne–Hanek in integers).
//! - [`sincos_turn`]: an angle given as a fixed-point fraction of a turn (the
//!   phase of the controller's trajectory): the quadrant falls out of the integer exactly, so
//!   the phase can grow for years without losing a bit.
//!
//! - [`SinCos`]: the project's one choice of sin and cos per float type, which the controller
//!   and the plant both take: this crate's in `f32`, `libm`'s in `f64`.
//!
//! The kernels are Cephes' single-precision minimax polynomials on [−π/4, π/4].
//!
//! ```
//! // A joint angle in radians, and the same angle as a quarter of a turn (2^62 of 2^64).
//! let (s, c) = trig::sincos(core::f32::consts::FRAC_PI_2);
//! assert!((s - 1.0).abs() <= f32::EPSILON && c.abs() < 1e-7);
//! assert_eq!(trig::sincos_turn(1 << 62), (1.0, 0.0), "a quarter turn is exact");
//! // Within 2 ulp of the exact value, in f32 additions and multiplications only: the same
//! // bits on a Cortex-M4F.
//! let (s, _) = trig::sincos(0.5);
//! assert!((f64::from(s) - 0.5f64.sin()).abs() <= 2.0 * f64::from(f32::EPSILON) * 0.5);
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// The constants are written as published (Cephes) or as the exact values of their f32 (the
// split π/2): more digits than an f32 holds, rounding to the same f32.
#![allow(clippy::excessive_precision)]

/// Largest |x| reduced by Cody–Waite: the quadrant count q ≤ 2^12 keeps q·P1 and q·P2 exact.
pub const REDUCED_UP_TO: f32 = 6000.0;

/// π/2 in four parts: P1, P2 and P3 have at most 12 significant bits, so q·P1, q·P2 and q·P3
/// are exact for q ≤ 2^12, and the one rounded product, q·P4, is 2^-36 of the result.
const P1: f32 = 1.570_312_5;
const P2: f32 = 4.837_512_969_970_703_125e-4;
const P3: f32 = 7.549_533_620_476_723e-8;
const P4: f32 = 2.563_344_068_257_09e-12;
const TWO_OVER_PI: f32 = core::f32::consts::FRAC_2_PI;

/// sin on [−π/4, π/4].
#[inline]
fn sin_kernel(x: f32) -> f32 {
    let z = x * x;
    ((-1.951_529_589_1e-4 * z + 8.332_160_873_6e-3) * z - 1.666_665_461_1e-1) * z * x + x
}

/// cos on [−π/4, π/4].
#[inline]
fn cos_kernel(x: f32) -> f32 {
    let z = x * x;
    ((2.443_315_711_809_948e-5 * z - 1.388_731_625_493_765e-3) * z + 4.166_664_568_298_827e-2)
        * z
        * z
        - 0.5 * z
        + 1.0
}

/// (sin, cos) of r + q·π/2 from the kernels at r ∈ [−π/4, π/4].
#[inline]
fn by_quadrant(r: f32, q: u32) -> (f32, f32) {
    let (s, c) = (sin_kernel(r), cos_kernel(r));
    match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// (sin x, cos x) as the project computes them in each float type: [`sincos`] in `f32` (the same
/// bits on the host and a Cortex-M4F), `libm`'s in `f64`. The controller's and the plant's float
/// traits both take it, so the two never round differently.
pub trait SinCos: Sized {
    /// (sin x, cos x).
    fn sincos(self) -> (Self, Self);
}

impl SinCos for f32 {
    #[inline]
    fn sincos(self) -> (f32, f32) {
        sincos(self)
    }
}

impl SinCos for f64 {
    #[inline]
    fn sincos(self) -> (f64, f64) {
        libm::sincos(self)
    }
}

/// (sin x, cos x) in f32 arithmetic; within 2 ulp of the exact value for |x| ≤ 1000 (tested).
#[inline]
pub fn sincos(x: f32) -> (f32, f32) {
    if x.abs() <= core::f32::consts::FRAC_PI_4 {
        return (sin_kernel(x), cos_kernel(x));
    }
    // One comparison that NaN fails too: it goes the far way.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(x.abs() <= REDUCED_UP_TO) {
        return far(x);
    }
    // The nearest quadrant, |q| ≤ 3,820: the float-to-integer conversion truncates, so add
    // ±0.5 first (one instruction each way on an FPU, where `roundf` is a library call).
    let q = (x * TWO_OVER_PI + 0.5f32.copysign(x)) as i32;
    let qf = q as f32;
    let r = (((x - qf * P1) - qf * P2) - qf * P3) - qf * P4;
    by_quadrant(r, q as u32)
}

/// 2^192 / 2π, truncated, in 32-bit words, least significant first.
const INV_TAU: [u32; 6] = [
    0x4f10_e410,
    0x36d8_a566,
    0x7d4d_3770,
    0x7f09_d5f4,
    0x9391_054a,
    0x28be_60db,
];

/// sin and cos of an |x| beyond [`REDUCED_UP_TO`], NaN or infinity: x = m·2^e exactly, so
/// x/2π in turns is m·(2^192/2π)·2^(e−192), of which the 64 bits below the point are kept.
/// 32-bit words throughout: small code for a path no joint angle takes.
#[cold]
#[inline(never)]
fn far(x: f32) -> (f32, f32) {
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let bits = x.to_bits();
    // |x| > 6000 is normal: the implicit bit is there.
    let m = u64::from((bits & 0x007f_ffff) | 0x0080_0000);
    let e = ((bits >> 23) & 0xff) as i32 - 150;
    // m · INV_TAU, 7 words, least significant first.
    let mut p = [0u32; 7];
    let mut carry = 0u64;
    for (w, out) in INV_TAU.iter().zip(&mut p) {
        let v = m * u64::from(*w) + carry;
        *out = v as u32;
        carry = v >> 32;
    }
    p[6] = carry as u32;
    // The turn's 64 fractional bits start at bit 128 − e of the product (e ≥ −11 here: at most
    // bit 139, so the window and the word above it lie inside the product).
    let shift = (128 - e) as usize;
    let (word, off) = (shift / 32, (shift % 32) as u32);
    let at = |i: usize| u128::from(p.get(i).copied().unwrap_or(0));
    let window = at(word) | at(word + 1) << 32 | at(word + 2) << 64 | at(word + 3) << 96;
    let turn = (window >> off) as u64;
    // sin is odd, cos even: the turn of −x is the negated turn.
    sincos_turn(if x < 0.0 { turn.wrapping_neg() } else { turn })
}

/// (sin, cos) of the angle `turn` · 2π / 2^64 (a fixed-point fraction of a turn, wrapping),
/// within 2.5 ulp of the exact angle's (tested).
#[inline]
pub fn sincos_turn(turn: u64) -> (f32, f32) {
    // The nearest quadrant (the top two bits, rounded) and the signed remainder, all 64 bits
    // of it: near a zero of sin or cos the result is as small as the remainder.
    let q = turn.wrapping_add(1 << 61) >> 62;
    let r = turn.wrapping_sub(q << 62) as i64;
    by_quadrant(remainder_rad(r), q as u32)
}

/// `r` counts of 2^-64 turn in radians, |r| ≤ 2^61. As exact as `r as f32` (one rounding) but
/// without its library call on a 32-bit core: the top 32 significant bits, normalized by a
/// shift, convert in one instruction and the shift comes back as a power of two.
#[inline]
fn remainder_rad(r: i64) -> f32 {
    let shift = r.unsigned_abs().leading_zeros().saturating_sub(1).min(32);
    let top = ((r << shift) >> 32) as i32;
    // 2^(32 − shift) counts of (π/2)/2^62 rad: the scale is exact up to the f32 π/2.
    let scale = f32::from_bits((127 + 32 - 62 - shift) << 23) * core::f32::consts::FRAC_PI_2;
    top as f32 * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place of the f32 nearest the exact value `exact`.
    fn ulps(got: f32, exact: f64) -> f64 {
        let nearest = exact as f32;
        let ulp = if nearest == 0.0 {
            f32::MIN_POSITIVE as f64
        } else {
            let b = nearest.abs().to_bits();
            (f32::from_bits(b + 1) as f64) - (f32::from_bits(b) as f64)
        };
        (got as f64 - exact).abs() / ulp
    }

    /// The worst ulp error of `sincos` over `n` evenly spaced points of [−`range`, `range`] and
    /// the f32 neighbours of every multiple of π/4 there (where reduction is hardest).
    fn worst_ulps(range: f64, n: u32) -> f64 {
        let mut worst = 0.0f64;
        let mut check = |x: f32| {
            let (s, c) = sincos(x);
            let xd = x as f64;
            worst = worst
                .max(ulps(s, libm::sin(xd)))
                .max(ulps(c, libm::cos(xd)));
        };
        for i in 0..=n {
            check((-range + 2.0 * range * i as f64 / n as f64) as f32);
        }
        let quarters = (range / core::f64::consts::FRAC_PI_4) as i64;
        for k in -quarters..=quarters {
            let x = (k as f64 * core::f64::consts::FRAC_PI_4) as f32;
            for d in -3i32..=3 {
                check(f32::from_bits((x.to_bits() as i32 + d) as u32));
            }
        }
        worst
    }

    #[test]
    fn sincos_is_within_two_ulp_where_joint_angles_live() {
        // Measured: 1.47 ulp on [−π, π], 1.55 on [−1000, 1000].
        let worst = worst_ulps(1000.0, 4_000_000);
        assert!(worst <= 2.0, "worst error {worst} ulp");
    }

    #[test]
    fn sincos_stays_accurate_in_absolute_terms_up_to_the_reduction_limit() {
        // Near the limit an f32 argument itself is only good to 2.4e-4 rad; the result is still
        // the sin and cos of exactly that argument, to within 1e-7.
        let mut worst = 0.0f64;
        for i in 0..=1_000_000u32 {
            let x = -REDUCED_UP_TO + 2.0 * REDUCED_UP_TO * (i as f32 / 1e6);
            let (s, c) = sincos(x);
            let xd = x as f64;
            worst = worst
                .max((s as f64 - libm::sin(xd)).abs())
                .max((c as f64 - libm::cos(xd)).abs());
        }
        assert!(worst < 1e-7, "worst absolute error {worst}");
    }

    #[test]
    fn beyond_the_limit_the_reduction_is_exact() {
        // A spread of arguments from the limit to f32::MAX, both signs, against libm's exact
        // reduction in f64.
        let mut worst = 0.0f64;
        let mut x = REDUCED_UP_TO * 1.0001;
        while x.is_finite() {
            for k in 0..64u32 {
                let y = f32::from_bits(x.to_bits() + k * 131_071);
                for y in [y, -y] {
                    let (s, c) = sincos(y);
                    let yd = y as f64;
                    worst = worst
                        .max(ulps(s, libm::sin(yd)))
                        .max(ulps(c, libm::cos(yd)));
                }
            }
            x *= 1.37;
        }
        assert!(worst <= 2.5, "worst error {worst} ulp");
    }

    #[test]
    fn non_finite_arguments_give_nan() {
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let (s, c) = sincos(x);
            assert!(s.is_nan() && c.is_nan());
        }
    }

    #[test]
    fn sincos_turn_is_the_angle_of_its_fraction_of_a_turn() {
        let mut worst = 0.0f64;
        // Every 2^-20 of a turn, offset so no point falls on a quadrant boundary only.
        for i in 0..(1u64 << 20) {
            let turn = (i << 44).wrapping_add(0x9E37_79B9_7F4A_7C15 >> 20);
            let angle = turn as f64 * (core::f64::consts::TAU / 18_446_744_073_709_551_616.0);
            let (s, c) = sincos_turn(turn);
            worst = worst
                .max(ulps(s, libm::sin(angle)))
                .max(ulps(c, libm::cos(angle)));
        }
        // The f32 remainder itself carries up to 1 ulp of the result (measured 2.46).
        assert!(worst <= 2.5, "worst error {worst} ulp");
        assert_eq!(sincos_turn(0), (0.0, 1.0));
        assert_eq!(sincos_turn(1 << 62), (1.0, -0.0));
    }
}
