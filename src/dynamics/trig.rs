//! Sine and cosine of many joint angles at once.
//!
//! One branch-free loop the compiler vectorises: Cody–Waite range reduction with
//! pi/2 in two parts (exact for |x| < 1e5 rad; larger angles, never a joint angle, fall
//! back to the standard library) and the classic minimax kernels on [-pi/4, pi/4]
//! (Sun's fdlibm, k_sin.c and k_cos.c). Accurate to about one ulp; about three times
//! faster than one libm call per angle.

// The coefficients are printed to fdlibm's precision.
#![allow(clippy::excessive_precision)]

/// 1.5 * 2^52: adding and subtracting it rounds to the nearest integer, and leaves the
/// integer in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17e+00;
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `sin[i], cos[i] = sin(x[i]), cos(x[i])`, x in rad. Slices must have equal lengths.
pub fn sin_cos_many(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    assert!(x.len() == sin.len() && x.len() == cos.len());
    for ((&x, s_out), c_out) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        let t = x * std::f64::consts::FRAC_2_PI + ROUND;
        let quadrant = t.to_bits();
        let k = t - ROUND;
        let r = (x - k * PIO2_HI) - k * PIO2_LO;
        let z = r * r;
        let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        let c = w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
        // Quadrant n = k mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s).
        let swap = 0u64.wrapping_sub(quadrant & 1);
        let (sb, cb) = (s.to_bits(), c.to_bits());
        let sin_bits = (cb & swap) | (sb & !swap);
        let cos_bits = (sb & swap) | (cb & !swap);
        *s_out = f64::from_bits(sin_bits ^ ((quadrant & 2) << 62));
        *c_out = f64::from_bits(cos_bits ^ ((quadrant.wrapping_add(1) & 2) << 62));
    }
    for ((&x, s_out), c_out) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        if x.is_nan() || x.abs() >= 1e5 {
            (*s_out, *c_out) = x.sin_cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_standard_library() {
        let x: Vec<f64> = (0..600_000).map(|i| -220.0 + i as f64 * 0.000_733).collect();
        let (mut s, mut c) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        sin_cos_many(&x, &mut s, &mut c);
        let mut worst: f64 = 0.0;
        for i in 0..x.len() {
            let (s0, c0) = x[i].sin_cos();
            worst = worst.max((s[i] - s0).abs()).max((c[i] - c0).abs());
        }
        assert!(worst < 4e-16, "worst difference {worst:e}");
        let odd = [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            -std::f64::consts::PI,
            3.0e5,
            -7.0e8,
            f64::NAN,
            f64::INFINITY,
        ];
        let (mut s, mut c) = ([0.0; 9], [0.0; 9]);
        sin_cos_many(&odd, &mut s, &mut c);
        for i in 0..odd.len() {
            let (s0, c0) = odd[i].sin_cos();
            assert!(
                (s[i] - s0).abs() < 1e-15 || (s[i].is_nan() && s0.is_nan()),
                "sin {}",
                odd[i]
            );
            assert!(
                (c[i] - c0).abs() < 1e-15 || (c[i].is_nan() && c0.is_nan()),
                "cos {}",
                odd[i]
            );
        }
    }
}
