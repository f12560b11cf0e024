//! Scalar kernels of the host inference path (`iie::host`), written so LLVM vectorises the hot
//! loops on baseline x86-64 (SSE2): independent accumulators in `dot`, a branch-free `exp`.

// The polynomial coefficients are kept as published; they round to the same f32.
#![allow(clippy::excessive_precision)]

/// `a . b` with 16 independent partial sums (the adds vectorise; a single running sum would
/// be one long dependency chain).
#[inline(always)]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    const LANES: usize = 16;
    debug_assert_eq!(a.len(), b.len());
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0f32; LANES];
    for (x, y) in ca.zip(cb) {
        for i in 0..LANES {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// e^x for the shifted softmax scores (x <= 0, clamped below at -87 where e^x underflows):
/// Cephes' `expf` range reduction and polynomial, within 2 ulp of `f32::exp`, and without a
/// libm call so that a row of scores vectorises.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    // 1.5 * 2^23: adding and subtracting it rounds to the nearest integer
    const ROUND: f32 = 12_582_912.0;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 0.0);
    let shifted = x * LOG2_E + ROUND;
    let n = shifted - ROUND;
    // the low mantissa bits of `shifted` hold n: 2^n's exponent field without a float -> int
    // conversion (which would keep the loop scalar)
    let exponent = shifted
        .to_bits()
        .wrapping_sub(ROUND.to_bits())
        .wrapping_add(127);
    let r = x - n * C1 - n * C2;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 5.000_000_1e-1;
    let e = p * r * r + r + 1.0;
    e * f32::from_bits(exponent << 23)
}

/// Sum with 16 independent partial sums (see [`dot`]).
#[inline(always)]
pub(crate) fn sum(a: &[f32]) -> f32 {
    const LANES: usize = 16;
    let chunks = a.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().sum();
    let mut acc = [0f32; LANES];
    for x in chunks {
        for i in 0..LANES {
            acc[i] += x[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// The largest element (-inf when empty), with 16 independent running maxima so it vectorises.
#[inline(always)]
pub(crate) fn max(row: &[f32]) -> f32 {
    const LANES: usize = 16;
    let chunks = row.chunks_exact(LANES);
    let tail = chunks
        .remainder()
        .iter()
        .copied()
        .fold(f32::NEG_INFINITY, f32::max);
    let mut acc = [f32::NEG_INFINITY; LANES];
    for x in chunks {
        for i in 0..LANES {
            acc[i] = acc[i].max(x[i]);
        }
    }
    acc.iter().copied().fold(tail, f32::max)
}

/// In place: `row <- softmax(row)`. Separate passes, so the max and the exps vectorise.
#[inline(always)]
pub(crate) fn softmax(row: &mut [f32]) {
    let max = max(row);
    for v in row.iter_mut() {
        *v = exp_nonpositive(*v - max);
    }
    let inv = 1.0 / sum(row);
    for v in row.iter_mut() {
        *v *= inv;
    }
}

/// LayerNorm over `x` (biased variance, as torch), then `* weight + bias`.
#[inline(always)]
pub(crate) fn layer_norm(x: &[f32], weight: &[f32], bias: &[f32], eps: f32, y: &mut [f32]) {
    let inv_n = 1.0 / x.len() as f32;
    let mean = x.iter().sum::<f32>() * inv_n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() * inv_n;
    let inv_std = 1.0 / (var + eps).sqrt();
    for (((out, v), w), b) in y.iter_mut().zip(x).zip(weight).zip(bias) {
        *out = (v - mean) * inv_std * w + b;
    }
}

/// Exact (erf) GELU, torch's `gelu(approximate = "none")`.
#[inline(always)]
pub(crate) fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

// erf: FreeBSD's s_erff.c (float version by Ian Lance Taylor, Cygnus Support), as ported in the
// `libm` crate. Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved. Developed at
// SunPro, a Sun Microsystems, Inc. business. Permission to use, copy, modify, and distribute
// this software is freely granted, provided that this notice is preserved.
// (`f32::erf` is not stable yet.)
const ERX: f32 = 8.450_629_2e-1;
const EFX8: f32 = 1.027_033_3;
const PP: [f32; 5] = [
    1.283_791_7e-1,
    -3.250_421e-1,
    -2.848_175e-2,
    -5.770_270_2e-3,
    -2.376_301_7e-5,
];
const QQ: [f32; 5] = [
    3.979_172_2e-1,
    6.502_225e-2,
    5.081_306_2e-3,
    1.324_947_4e-4,
    -3.960_228_2e-6,
];
const PA: [f32; 7] = [
    -2.362_118_6e-3,
    4.148_561e-1,
    -3.722_078_8e-1,
    3.183_466_2e-1,
    -1.108_947e-1,
    3.547_830_5e-2,
    -2.166_375_5e-3,
];
const QA: [f32; 6] = [
    1.064_208_8e-1,
    5.403_979_4e-1,
    7.182_865_6e-2,
    1.261_712_2e-1,
    1.363_708_4e-2,
    1.198_45e-2,
];
const RA: [f32; 8] = [
    -9.864_944e-3,
    -6.938_585_6e-1,
    -1.055_862_6e1,
    -6.237_533e1,
    -1.623_966_7e2,
    -1.846_050_9e2,
    -8.128_744e1,
    -9.814_329,
];
const SA: [f32; 8] = [
    1.965_127_2e1,
    1.376_577_6e2,
    4.345_658_9e2,
    6.453_872_7e2,
    4.290_081_5e2,
    1.086_350_0e2,
    6.570_249_6,
    -6.042_441_4e-2,
];
const RB: [f32; 7] = [
    -9.864_943e-3,
    -7.992_832_7e-1,
    -1.775_795_6e1,
    -1.606_363_8e2,
    -6.375_664_7e2,
    -1.025_095_1e3,
    -4.835_192e2,
];
const SB: [f32; 7] = [
    3.033_806e1,
    3.257_925_1e2,
    1.536_729_6e3,
    3.199_858_2e3,
    2.553_050_3e3,
    4.745_285_4e2,
    -2.244_095_2e1,
];

/// `c[0] + s (c[1] + s (...))`
#[inline(always)]
fn horner(c: &[f32], s: f32) -> f32 {
    c.iter().rev().fold(0.0, |acc, &k| acc * s + k)
}

/// `1 + s (c[0] + s (c[1] + ...))`
#[inline(always)]
fn horner1(c: &[f32], s: f32) -> f32 {
    1.0 + s * horner(c, s)
}

/// erfc(|x|) for 0.84375 <= |x| < 6.
#[inline(always)]
fn erfc_tail(ix: u32, x: f32) -> f32 {
    if ix < 0x3fa0_0000 {
        // |x| < 1.25
        let s = x.abs() - 1.0;
        return 1.0 - ERX - horner(&PA, s) / horner1(&QA, s);
    }
    let x = x.abs();
    let s = 1.0 / (x * x);
    let (r, big_s) = if ix < 0x4036_db6d {
        // |x| < 1 / 0.35
        (horner(&RA, s), horner1(&SA, s))
    } else {
        (horner(&RB, s), horner1(&SB, s))
    };
    let z = f32::from_bits(x.to_bits() & 0xffff_e000);
    (-z * z - 0.5625).exp() * ((z - x) * (z + x) + r / big_s).exp() / x
}

/// The error function, within 1 ulp (FreeBSD's `erff`).
#[inline(always)]
pub(crate) fn erf(x: f32) -> f32 {
    let bits = x.to_bits();
    let negative = bits >> 31 != 0;
    let ix = bits & 0x7fff_ffff;
    if ix >= 0x7f80_0000 {
        // NaN stays NaN, +-inf -> +-1
        return if x.is_nan() { x } else { x.signum() };
    }
    if ix < 0x3f58_0000 {
        // |x| < 0.84375
        if ix < 0x3180_0000 {
            return 0.125 * (8.0 * x + EFX8 * x);
        }
        let z = x * x;
        return x + x * (horner(&PP, z) / horner1(&QQ, z));
    }
    let y = if ix < 0x40c0_0000 {
        1.0 - erfc_tail(ix, x)
    } else {
        1.0 - f32::from_bits(0x0380_0000)
    };
    if negative {
        -y
    } else {
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    #[test]
    fn exp_matches_std_within_a_few_ulp() {
        for i in 0..=20_000 {
            let x = -87.0 * i as f32 / 20_000.0;
            let (got, want) = (exp_nonpositive(x), x.exp());
            assert!(
                (got - want).abs() <= 3.0 * f32::EPSILON * want,
                "{x}: {got} vs {want}"
            );
        }
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1e4) < 1e-37);
    }

    #[test]
    fn erf_and_gelu_match_torch() {
        let xs: Vec<f32> = (0..=4000).map(|i| -10.0 + i as f32 * 0.005).collect();
        let t = Tensor::from_slice(&xs);
        let want_erf = Vec::<f32>::try_from(&t.erf()).unwrap();
        let want_gelu = Vec::<f32>::try_from(&t.gelu("none")).unwrap();
        // torch's vectorised erf is a polynomial of its own (about 1e-7 absolute error);
        // near erf = -1 GELU's 1 + erf cancels, so compare absolutely
        for ((x, e), g) in xs.iter().zip(&want_erf).zip(&want_gelu) {
            assert!((erf(*x) - e).abs() <= 3e-7, "erf({x}): {} vs {e}", erf(*x));
            assert!(
                (gelu(*x) - g).abs() <= 1e-6,
                "gelu({x}): {} vs {g}",
                gelu(*x)
            );
        }
        assert_eq!(erf(f32::INFINITY), 1.0);
        assert!(erf(f32::NAN).is_nan());
    }

    #[test]
    fn kernels_match_torch() {
        tch::manual_seed(0);
        let a = Tensor::randn([37], (Kind::Float, tch::Device::Cpu));
        let b = Tensor::randn([37], (Kind::Float, tch::Device::Cpu));
        let (va, vb) = (
            Vec::<f32>::try_from(&a).unwrap(),
            Vec::<f32>::try_from(&b).unwrap(),
        );
        let want = f32::try_from((&a * &b).sum(Kind::Float)).unwrap();
        assert!((dot(&va, &vb) - want).abs() < 1e-5);

        let mut row = va.clone();
        softmax(&mut row);
        let want = Vec::<f32>::try_from(&a.softmax(0, Kind::Float)).unwrap();
        for (g, w) in row.iter().zip(&want) {
            assert!((g - w).abs() < 1e-7, "{g} vs {w}");
        }

        let (w, bias) = (&vb[..], &va[..]);
        let mut y = vec![0f32; 37];
        layer_norm(&va, w, bias, 1e-5, &mut y);
        let want = a.layer_norm([37], Some(&b), Some(&a), 1e-5, false);
        let want = Vec::<f32>::try_from(&want).unwrap();
        for (g, w) in y.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5, "{g} vs {w}");
        }
    }
}
