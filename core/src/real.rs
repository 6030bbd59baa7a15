//! The scalar a profile computes its hot loops in: `f64` or `f32`.
//!
//! The belief's factor, the axis tables, the objective raster and the cell cache are
//! stored and multiplied in a profile's [`Capacity::Real`](crate::capacity::Capacity::Real).
//! The host profile keeps `f64`. The paper profile uses `f32`. That halves the drone's
//! largest parts, and it keeps the hot path on the single-precision FPU of a Cortex-M4F:
//! there every `f64` operation is a software call of tens of instructions. Set-up work
//! (kernel factors, Maritz-Jarrett weights, incomplete betas) stays `f64` in every
//! profile.
//!
//! For `f64`, every conversion here is the identity. So code generic over `Real`
//! computes, for the host profile, exactly what it computed before it was generic.

use crate::capacity::Zeroed;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point scalar: `f32` or `f64`.
pub trait Real:
    Copy
    + Clone
    + core::fmt::Debug
    + PartialEq
    + PartialOrd
    + Default
    + Zeroed
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + core::iter::Sum
    + 'static
{
    /// The unsigned integer of the same width, in which values sort as keys.
    type Key: Copy + Ord + Zeroed + core::fmt::Debug + 'static;
    /// Bits of [`Real::Key`].
    const BITS: u32;
    /// 1.
    const ONE: Self;
    /// Not a number.
    const NAN: Self;
    /// Rounds an `f64` to this type (round to nearest; the identity for `f64`).
    fn from_f64(x: f64) -> Self;
    /// Widens to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Widens an `f32` (exact).
    fn from_f32(x: f32) -> Self;
    /// Rounds to `f32` (the identity for `f32`).
    fn to_f32(self) -> f32;
    /// Square root (libm; the FPU's on hard-float ARM for `f32`).
    fn sqrt(self) -> Self;
    /// Absolute value (libm's `fabs`: clears the sign bit).
    fn abs(self) -> Self;
    /// True unless infinite or NaN.
    fn is_finite(self) -> bool;
    /// True for NaN.
    fn is_nan(self) -> bool;
    /// The larger of two values (the other if one is NaN).
    fn max(self, other: Self) -> Self;
    /// The IEEE-754 total order as an unsigned integer: flip all bits of negatives, the
    /// sign bit of positives.
    fn order_key(self) -> Self::Key;
    /// Inverse of [`Real::order_key`].
    fn from_order_key(k: Self::Key) -> Self;
    /// The 8-bit digit at bit `shift` of `k - lo` (`k >= lo`; the radix sort's digit,
    /// taken relative to the smallest key so that only the bits the keys differ in
    /// count).
    fn digit(k: Self::Key, lo: Self::Key, shift: u32) -> usize;
    /// Bits needed to write `hi - lo` (`hi >= lo`): 0 when the keys are equal.
    fn key_span_bits(lo: Self::Key, hi: Self::Key) -> u32;
}

/// `impl Real` for a float `$t` with key `$key` of `$bits` bits, square root `$sqrt` and
/// absolute value `$abs`. The
/// casts are the identity where the types agree.
macro_rules! impl_real {
    ($t:ty, $key:ty, $bits:expr, $sqrt:path, $abs:path) => {
        impl Real for $t {
            type Key = $key;
            const BITS: u32 = $bits;
            const ONE: Self = 1.0;
            const NAN: Self = <$t>::NAN;
            #[inline]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn from_f32(x: f32) -> Self {
                x as $t
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn sqrt(self) -> Self {
                $sqrt(self)
            }
            #[inline]
            fn abs(self) -> Self {
                $abs(self)
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline]
            fn is_nan(self) -> bool {
                <$t>::is_nan(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline]
            fn order_key(self) -> $key {
                let b = self.to_bits();
                if b >> ($bits - 1) == 1 {
                    !b
                } else {
                    b | (1 << ($bits - 1))
                }
            }
            #[inline]
            fn from_order_key(k: $key) -> Self {
                <$t>::from_bits(if k >> ($bits - 1) == 1 {
                    k & !(1 << ($bits - 1))
                } else {
                    !k
                })
            }
            #[inline]
            fn digit(k: $key, lo: $key, shift: u32) -> usize {
                ((k.wrapping_sub(lo) >> shift) & 0xff) as usize
            }
            #[inline]
            fn key_span_bits(lo: $key, hi: $key) -> u32 {
                $bits - hi.wrapping_sub(lo).leading_zeros()
            }
        }
    };
}

impl_real!(f64, u64, 64, libm::sqrt, libm::fabs);
impl_real!(f32, u32, 32, sqrt_f32, libm::fabsf);

/// `f32` square root: the FPU's `vsqrt.f32` on bare-metal hard-float ARM (a Cortex-M
/// with an FPU), libm's `sqrtf` elsewhere. Both are the IEEE-754 square root, correctly
/// rounded (in the FPU's default round-to-nearest mode, which nothing in qipp changes),
/// so they agree bit for bit. libm has no ARM routine: its `sqrtf` is integer code
/// (0.34 M instructions of an M4F planning step, measured by an instruction profile
/// before this), where the FPU takes one instruction (the belief's rank-1 updates take
/// one root per feature: 3,850 per absorbed image).
#[inline]
pub fn sqrt_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
    {
        // SAFETY: `qipp_core_vsqrt_f32` (below) is a leaf function that follows the
        // AAPCS-VFP calling convention of the `eabihf` targets (the argument and the
        // result in s0); it touches no memory and no stack, and no other register but
        // FPSCR's sticky exception flags, which nothing reads. Every bare-metal `eabihf`
        // ARM target is an ARMv7E-M or later with the single-precision VFP unit that
        // executes it.
        #[allow(unsafe_code)]
        unsafe {
            vsqrt::qipp_core_vsqrt_f32(x)
        }
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf", target_os = "none")))]
    {
        libm::sqrtf(x)
    }
}

// A function, not inline `asm!`: Rust's `sreg` operands need the double-precision
// `vfp2` feature, which a Cortex-M4F (single precision only) does not have.
#[cfg(all(target_arch = "arm", target_abi = "eabihf", target_os = "none"))]
#[allow(unsafe_code)]
mod vsqrt {
    core::arch::global_asm!(
        ".pushsection .text.qipp_core_vsqrt_f32,\"ax\",%progbits",
        // The assembler's FPU for this routine: the smallest one of an eabihf Cortex-M.
        ".fpu fpv4-sp-d16",
        ".p2align 1",
        ".global qipp_core_vsqrt_f32",
        ".type qipp_core_vsqrt_f32,%function",
        ".thumb_func",
        "qipp_core_vsqrt_f32:",
        "vsqrt.f32 s0, s0",
        "bx lr",
        ".size qipp_core_vsqrt_f32, . - qipp_core_vsqrt_f32",
        ".popsection",
    );

    extern "C" {
        pub fn qipp_core_vsqrt_f32(x: f32) -> f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<R: Real>(xs: &[f64]) {
        for &x in xs {
            let r = R::from_f64(x);
            let back = R::from_order_key(r.order_key());
            assert!(back == r || (back.is_nan() && r.is_nan()), "{x}");
        }
        // Keys order as the values do.
        for w in xs.windows(2) {
            let (a, b) = (R::from_f64(w[0]), R::from_f64(w[1]));
            if a < b {
                assert!(a.order_key() < b.order_key(), "{a:?} {b:?}");
            }
        }
    }

    #[test]
    fn order_keys_round_trip_and_order() {
        let xs = [
            f64::NEG_INFINITY,
            -1e30,
            -3.5,
            -1e-30,
            -0.0,
            0.0,
            1e-30,
            2.0,
            1e30,
            f64::INFINITY,
        ];
        round_trip::<f64>(&xs);
        round_trip::<f32>(&xs);
        assert!((-0.0f32).order_key() < 0.0f32.order_key());
        assert!((-0.0f64).order_key() < 0.0f64.order_key());
    }
}
