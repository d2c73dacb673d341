//! Scalar functions the per-sample paths call millions of times per view, where the
//! portable build target (x86-64 without SSE4.1) would otherwise call libm: `floor` and
//! `round` are library calls there.

/// ⌊x⌋ for |x| < 2^51 without a libm call or a saturating cast: adding 1.5·2^52 leaves the
/// nearest integer to x in the low mantissa bits (the sum lies in [2^52, 2^53), where the
/// spacing of doubles is 1), then one compare corrects rounding up to flooring.
#[inline(always)]
pub fn floor_fast(x: f64) -> i64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5·2^52
    let nearest = (x + SHIFT).to_bits() as i64 - SHIFT.to_bits() as i64;
    nearest - ((nearest as f64) > x) as i64
}

/// The integer nearest to x (halves rounded up) for |x| < 2^51, as [`floor_fast`].
#[inline(always)]
pub fn round_fast(x: f64) -> i64 {
    // x − ⌊x⌋ ≥ ½ rounds up; computed without forming x + ½, which can round.
    let f = floor_fast(x);
    f + (x - f as f64 >= 0.5) as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_and_round_match_std() {
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            -2.0,
            1.0,
            1e-9,
            0.49999999999999994,
            -0.49999999999999994,
            1e15 + 0.25,
            -1e15 - 0.75,
            1e6 + 0.5,
            -1e6 - 0.5,
            3.999,
            -1e-9,
            f64::EPSILON,
            -f64::EPSILON,
            123456.789,
        ] {
            assert_eq!(floor_fast(x), x.floor() as i64, "floor {x}");
            // Halves round up here, away from zero in std.
            let want = if x - x.floor() == 0.5 {
                x.floor() + 1.0
            } else {
                x.round()
            };
            assert_eq!(round_fast(x), want as i64, "round {x}");
        }
    }
}
