//! The random draws every part of qipp shares: independent streams derived from one
//! seed, uniforms, indices and standard normals, all from Xoshiro256++.
//!
//! One copy, so that the planner, the simulator and the firmware draw the same numbers
//! from the same seed, bit for bit.

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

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

    /// `stream(0, 1)` finalises the golden-ratio increment, which is SplitMix64's first
    /// output from state 0: 0xE220A8397B1DCDAF in Vigna's reference `splitmix64.c`.
    #[test]
    fn stream_derivation_is_splitmix64() {
        let want = Xoshiro256PlusPlus::seed_from_u64(0xE220_A839_7B1D_CDAF);
        assert_eq!(stream(0, 1), want);
    }
}
