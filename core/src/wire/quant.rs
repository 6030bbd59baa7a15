//! Pixel values on the wire: 16-bit fixed point with a no-data code.
//!
//! A pixel value `v` (normalised, about `[0, 1]`, noise can push it a little outside) is
//! sent as `q = round((v - VALUE_MIN) / VALUE_STEP)`, a `u16`. Codes `0..=0xFFFE` are
//! values `VALUE_MIN + q VALUE_STEP`, from [`VALUE_MIN`] (-1) to [`VALUE_MAX`]
//! (3 - 2^-13); [`NO_DATA`] (`0xFFFF`) marks a pixel without a value (land, masked,
//! NaN). Out-of-range values saturate to the nearest end code. A sender ingests
//! `dequantize(quantize(v))` so that it and its receivers hold the same number.

/// Smallest value on the wire (code 0).
pub const VALUE_MIN: f64 = -1.0;

/// Distance between two codes: 2^-14 (about 6.1e-5), exact in binary.
pub const VALUE_STEP: f64 = 1.0 / 16384.0;

/// Code that marks a no-data pixel (also what NaN quantizes to).
pub const NO_DATA: u16 = 0xFFFF;

/// Largest data code (`0xFFFE`, just below [`NO_DATA`]).
pub const MAX_CODE: u16 = NO_DATA - 1;

/// Largest value on the wire: `VALUE_MIN + MAX_CODE VALUE_STEP` = 2.9998779296875.
pub const VALUE_MAX: f64 = VALUE_MIN + MAX_CODE as f64 * VALUE_STEP;

/// Codes per unit value (`1 / VALUE_STEP`).
const SCALE: f64 = 16384.0;

/// The wire code of a pixel value: the nearest code (error at most `VALUE_STEP / 2`
/// for `v` in `[VALUE_MIN, VALUE_MAX]`, exactly, ties away from `VALUE_MIN`);
/// values outside saturate to `0` or [`MAX_CODE`], NaN gives [`NO_DATA`].
pub fn quantize(v: f64) -> u16 {
    if v.is_nan() {
        return NO_DATA;
    }
    let x = (v - VALUE_MIN) * SCALE;
    if x <= 0.0 {
        return 0;
    }
    if x >= MAX_CODE as f64 {
        return MAX_CODE;
    }
    // `x` carries the rounding of `v - VALUE_MIN`; deciding between the two codes
    // around it by their dequantized error keeps the half-step bound exact.
    let lo = libm::floor(x) as u16; // 0 <= x < MAX_CODE, so lo < MAX_CODE
    let hi = lo.saturating_add(1);
    let err_lo = v - code_value(lo);
    let err_hi = code_value(hi) - v;
    if err_lo < err_hi {
        lo
    } else {
        hi
    }
}

/// The value of a wire code, `None` for [`NO_DATA`]. Exact: every code's value is a
/// multiple of 2^-14 below 4.
pub fn dequantize(q: u16) -> Option<f64> {
    if q == NO_DATA {
        None
    } else {
        Some(code_value(q))
    }
}

/// `VALUE_MIN + q VALUE_STEP`, exact in `f64`.
fn code_value(q: u16) -> f64 {
    q as f64 * VALUE_STEP + VALUE_MIN
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_specials() {
        assert_eq!(quantize(VALUE_MIN), 0);
        assert_eq!(quantize(0.0), 16384);
        assert_eq!(quantize(1.0), 32768);
        assert_eq!(quantize(VALUE_MAX), MAX_CODE);
        assert_eq!(quantize(3.0), MAX_CODE);
        assert_eq!(quantize(-5.0), 0);
        assert_eq!(quantize(f64::INFINITY), MAX_CODE);
        assert_eq!(quantize(f64::NEG_INFINITY), 0);
        assert_eq!(quantize(f64::NAN), NO_DATA);
        assert_eq!(dequantize(NO_DATA), None);
        assert_eq!(dequantize(MAX_CODE), Some(VALUE_MAX));
        assert_eq!(dequantize(0), Some(VALUE_MIN));
    }

    #[test]
    fn ties_round_up() {
        assert_eq!(quantize(VALUE_STEP / 2.0), 16385);
        assert_eq!(quantize(-VALUE_STEP / 2.0), 16384);
    }
}
