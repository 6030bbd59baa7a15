//! The random draws every part of qipp shares: independent streams derived from one
//! seed, uniforms, indices and standard normals, all from Xoshiro256++.
//!
//! One copy, so that the planner, the simulator and the firmware draw the same numbers
//! from the same seed, bit for bit.

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::real::Real;

/// An independent stream for `purpose`, derived from a mission `seed` by a SplitMix64
/// finaliser of `seed ^ purpose * golden`. The simulator numbers its purposes (camera
/// noise per image, planner seeds, the channel, ...); see `host-sim`'s `mission`.
pub fn stream(seed: u64, purpose: u64) -> Xoshiro256PlusPlus {
    let mut z = seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Xoshiro256PlusPlus::seed_from_u64(z ^ (z >> 31))
}

/// A uniform `f64` in `[0, 1)` from the top 53 bits of one draw.
pub fn uniform_f64(rng: &mut Xoshiro256PlusPlus) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    (rng.next_u64() >> 11) as f64 * SCALE
}

/// A uniform index in `0..n` (0 when `n` is 0), by Lemire's multiply-shift: one draw,
/// bias below `n / 2^64`.
pub fn uniform_index(rng: &mut Xoshiro256PlusPlus, n: usize) -> usize {
    let wide = (rng.next_u64() as u128) * (n as u128);
    // wide >> 64 < n, so it fits in usize whenever n does.
    (wide >> 64) as usize
}

/// A standard normal draw (Box-Muller on two 53-bit uniforms, the first in `(0, 1)` so
/// that its logarithm is finite).
pub fn standard_normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u1 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = uniform_f64(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
}

/// A standard normal draw in single precision: Marsaglia's polar method on pairs of
/// 24-bit uniforms in `(-1, 1)` (about 1.27 pairs a draw), with libm's `logf` and the
/// FPU's square root. No trigonometry: libm's `cosf` works in `f64`, software on a
/// single-precision FPU. Its tails end near 8 sigma (the smallest `s` is 2^-46). After
/// [`POLAR_TRIES`] rejected
/// pairs in a row (probability 0.215^64, never in practice) it returns 0 rather than
/// loop without bound.
pub fn standard_normal_f32(rng: &mut Xoshiro256PlusPlus) -> f32 {
    const SCALE: f32 = 1.0 / (1u32 << 23) as f32;
    let mut half = || ((rng.next_u64() >> 40) as u32) as f32 * SCALE - 1.0;
    for _ in 0..POLAR_TRIES {
        let (u, v) = (half(), half());
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            return u * crate::real::sqrt_f32(-2.0 * libm::logf(s) / s);
        }
    }
    0.0
}

/// Most pairs [`standard_normal_f32`] draws for one normal.
pub const POLAR_TRIES: usize = 64;

/// A standard normal draw in a profile's precision: [`standard_normal`] for `f64`,
/// [`standard_normal_f32`] for `f32`.
pub fn standard_normal_in<R: Real>(rng: &mut Xoshiro256PlusPlus) -> R {
    if R::BITS > 32 {
        R::from_f64(standard_normal(rng))
    } else {
        R::from_f32(standard_normal_f32(rng))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_in_range_and_streams_differ() {
        let mut a = stream(7, 1);
        let mut b = stream(7, 2);
        assert_ne!(a.clone().next_u64(), b.next_u64());
        for _ in 0..1000 {
            let u = uniform_f64(&mut a);
            assert!((0.0..1.0).contains(&u));
            assert!(uniform_index(&mut a, 5) < 5);
            assert!(standard_normal(&mut a).is_finite());
        }
        assert_eq!(uniform_index(&mut a, 0), 0);
    }

    /// The single-precision normals are standard normal: over 200,000 draws the mean,
    /// the variance and the share below 1 and below -2 (Phi(1) = 0.841345,
    /// Phi(-2) = 0.022750, textbook values) are within 5 standard errors.
    #[test]
    fn single_precision_normals_are_standard() {
        let mut r = stream(11, 3);
        let n = 200_000;
        let (mut s1, mut s2, mut below_1, mut below_m2) = (0.0f64, 0.0f64, 0usize, 0usize);
        for _ in 0..n {
            let z = standard_normal_f32(&mut r) as f64;
            assert!(z.is_finite() && z.abs() < 8.5);
            s1 += z;
            s2 += z * z;
            below_1 += usize::from(z < 1.0);
            below_m2 += usize::from(z < -2.0);
        }
        let nf = n as f64;
        let (mean, var) = (s1 / nf, s2 / nf - (s1 / nf).powi(2));
        assert!(mean.abs() < 5.0 / nf.sqrt(), "mean {mean}");
        assert!(
            (var - 1.0).abs() < 5.0 * (2.0 / nf).sqrt(),
            "variance {var}"
        );
        for (count, p) in [(below_1, 0.841345), (below_m2, 0.022750)] {
            let share = count as f64 / nf;
            assert!(
                (share - p).abs() < 5.0 * (p * (1.0 - p) / nf).sqrt(),
                "{share} vs {p}"
            );
        }
    }

    /// `stream(0, 1)` finalises the golden-ratio increment, which is SplitMix64's first
    /// output from state 0: 0xE220A8397B1DCDAF in Vigna's reference `splitmix64.c`.
    #[test]
    fn stream_derivation_is_splitmix64() {
        let want = Xoshiro256PlusPlus::seed_from_u64(0xE220_A839_7B1D_CDAF);
        assert_eq!(stream(0, 1), want);
    }
}
