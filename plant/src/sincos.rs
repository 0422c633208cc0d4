//! `libm::sincos` lane by lane for [`crate::Lanes`]: the same operations as libm's (FreeBSD's
//! `__sin`, `__cos` and `__rem_pio2`), so the same bits, on all lanes at once where libm
//! reduces the argument in a few operations (π/4 ≤ |x| ≤ 5π/4 but near π/2 and π) or not at all
//! (2^-27·√2 ≤ |x| ≤ π/4): a two-link arm's angles stay there. Any other lane (tiny, near π/2
//! or π, past 5π/4, not finite) is handed to `libm::sincos` itself.

// libm's constants, by their bits (as its sources give them).
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);

const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6);
const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5);
const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d);
const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb);
const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c);

const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c);
const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177);
const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590);
const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad);
const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4);
const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4);

/// The high word of |x|'s bits, as libm compares it.
#[inline(always)]
fn high(x: f64) -> u32 {
    (x.to_bits() >> 32) as u32 & 0x7fff_ffff
}

/// How many π/2 libm takes off |x| in the few-operation cases (0, 1 or 2), `None` where it
/// does something else.
#[inline(always)]
fn quarter_turns(x: f64) -> Option<u32> {
    match high(x) {
        0x3e46_a09e..=0x3fe9_21fb => Some(0),
        // |x| near π/2 or π: libm's medium reduction.
        ix if ix & 0xfffff == 0x921fb => None,
        0x3fe9_21fc..=0x4002_d97c => Some(1),
        0x4002_d97d..=0x400f_6a7a => Some(2),
        _ => None,
    }
}

/// (sin x, cos x) of every lane, bit for bit `libm::sincos`.
#[inline(always)]
pub(crate) fn sincos<const N: usize>(x: [f64; N]) -> ([f64; N], [f64; N]) {
    let turns = x.map(quarter_turns);
    // n = ±k quarter turns off x (libm's rem_pio2 for |x| ≤ 5π/4: z = x ∓ k·pio2_1,
    // y0 = z ∓ k·pio2_1t, y1 = (z − y0) ∓ k·pio2_1t; k·c and its negation are exact, so
    // x − (−c) is libm's x + c). A lane libm does not reduce gets k = 0: y0 = x, y1 = 0.
    let n: [f64; N] = core::array::from_fn(|l| {
        let k = f64::from(turns[l].unwrap_or(0));
        if x[l].is_sign_negative() {
            -k
        } else {
            k
        }
    });
    let z: [f64; N] = core::array::from_fn(|l| x[l] - n[l] * PIO2_1);
    let y0: [f64; N] = core::array::from_fn(|l| z[l] - n[l] * PIO2_1T);
    let y1: [f64; N] = core::array::from_fn(|l| (z[l] - y0[l]) - n[l] * PIO2_1T);
    let mut sin = [0.0; N];
    let mut cos = [0.0; N];
    for l in 0..N {
        let (x, y) = (y0[l], y1[l]);
        // __sin(x, y, iy): iy = 0 where libm did not reduce.
        let z = x * x;
        let w = z * z;
        let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
        let v = z * x;
        let s = if n[l] == 0.0 {
            x + v * (S1 + z * r)
        } else {
            x - ((z * (0.5 * y - v * r) - y) - v * S1)
        };
        // __cos(x, y).
        let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        let c = w + (((1.0 - w) - hz) + (z * r - x * y));
        // The quadrant n mod 4: 0 (s, c), 1 (c, −s), 2 (−s, −c), 3 (−c, s).
        let q = (n[l] as i32) & 3;
        let (a, b) = if q & 1 == 1 { (c, s) } else { (s, c) };
        sin[l] = if q >= 2 { -a } else { a };
        cos[l] = if q == 1 || q == 2 { -b } else { b };
    }
    // Such lanes are rare: one branch for the group (without it the 1,024-agent bare tick took
    // 411–456 against 377–410 µs in five alternating runs).
    if turns.iter().any(Option::is_none) {
        for l in 0..N {
            if turns[l].is_none() {
                (sin[l], cos[l]) = libm::sincos(x[l]);
            }
        }
    }
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lane in the bits of `libm::sincos`: both sides of each of libm's boundaries (a few
    /// ulps each, both signs), zeros, tiny, huge and non-finite arguments, and a million
    /// uniform ones over ±3π, eight lanes at a time in mixed groups.
    #[test]
    fn lanes_are_libm_bit_for_bit() {
        let (mut lanes, mut filled, mut checked) = ([0.0f64; 8], 0, 0u32);
        // Fills a group of lanes; checks it when full; how many lanes wait in the next group.
        let mut check = |x: f64| -> usize {
            lanes[filled] = x;
            filled += 1;
            if filled == lanes.len() {
                let (s, c) = sincos(lanes);
                for (l, &x) in lanes.iter().enumerate() {
                    let (ls, lc) = libm::sincos(x);
                    assert_eq!(
                        (s[l].to_bits(), c[l].to_bits()),
                        (ls.to_bits(), lc.to_bits()),
                        "x = {x:e} ({:#x})",
                        x.to_bits()
                    );
                }
                filled = 0;
                checked += 8;
            }
            filled
        };
        let boundaries = [
            0x3e46_a09e_u32, // 2^-27 √2
            0x3fe9_21fb,     // π/4
            0x3ff9_21fb,     // π/2
            0x4002_d97c,     // 3π/4
            0x4009_21fb,     // π
            0x400f_6a7a,     // 5π/4
        ];
        for h in boundaries {
            for high in h - 1..=h + 1 {
                for low in [0u32, 1, 0x5440_0000, 0x7fff_ffff, 0xffff_fffe, 0xffff_ffff] {
                    let x = f64::from_bits(u64::from(high) << 32 | u64::from(low));
                    check(x);
                    check(-x);
                }
            }
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            check(x);
        }
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..1_000_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let unit = (seed >> 11) as f64 / (1u64 << 53) as f64;
            check(3.0 * core::f64::consts::PI * (2.0 * unit - 1.0));
        }
        // The last group's empty lanes.
        while check(0.5) != 0 {}
        assert!(checked >= 1_000_000 + 6 * 3 * 6 * 2 + 7);
    }
}
