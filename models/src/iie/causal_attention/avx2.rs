//! The AVX2 kernels of [`super::Head`]: the same loops as its portable `forward` and
//! `backward`, one key block per 256-bit vector, written with intrinsics because LLVM leaves
//! the portable block loops scalar (measured: 3.5x slower than these).
//!
//! The dot products and accumulations use fused multiply-adds (the exponential's polynomial
//! does not, to stay within its error bound), so results differ from the portable path's
//! in the last bits; each path is deterministic.

// Cephes' constants as published, as in host_math.
#![allow(clippy::excessive_precision)]

use std::arch::x86_64::*;

use super::{Grads, Head, W};

/// `e^x` lane-wise for `x <= 0`: `host_math::exp_nonpositive`'s Cephes reduction and
/// polynomial, lane for lane.
#[inline(always)]
unsafe fn exp_nonpositive(x: __m256) -> __m256 {
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.0)), _mm256_setzero_ps());
    let round = _mm256_set1_ps(12_582_912.0);
    let shifted = _mm256_add_ps(
        _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E)),
        round,
    );
    let n = _mm256_sub_ps(shifted, round);
    let exponent = _mm256_slli_epi32::<23>(_mm256_add_epi32(
        _mm256_sub_epi32(_mm256_castps_si256(shifted), _mm256_castps_si256(round)),
        _mm256_set1_epi32(127),
    ));
    let r = _mm256_sub_ps(
        _mm256_sub_ps(x, _mm256_mul_ps(n, _mm256_set1_ps(0.693_359_4))),
        _mm256_mul_ps(n, _mm256_set1_ps(-2.121_944_4e-4)),
    );
    let mut p = _mm256_set1_ps(1.987_569_1e-4);
    for c in [
        1.398_199_9e-3,
        8.333_452e-3,
        4.166_579_6e-2,
        1.666_666_5e-1,
        5.000_000_1e-1,
    ] {
        p = _mm256_add_ps(_mm256_mul_ps(p, r), _mm256_set1_ps(c));
    }
    let e = _mm256_add_ps(
        _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(p, r), r), r),
        _mm256_set1_ps(1.0),
    );
    _mm256_mul_ps(e, _mm256_castsi256_ps(exponent))
}

#[inline(always)]
unsafe fn lanes(v: __m256) -> [f32; W] {
    let mut out = [0f32; W];
    _mm256_storeu_ps(out.as_mut_ptr(), v);
    out
}

#[inline(always)]
unsafe fn hsum(v: __m256) -> f32 {
    lanes(v).iter().sum()
}

/// All ones in the lanes of block `c` whose key is at most `i` (the causal mask).
#[inline(always)]
unsafe fn causal(c: usize, i: usize) -> __m256 {
    let base = _mm256_set1_ps((c * W) as f32);
    let keys = _mm256_add_ps(base, _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0));
    _mm256_cmp_ps::<_CMP_LE_OQ>(keys, _mm256_set1_ps(i as f32))
}

impl Head<'_> {
    /// Query `i`'s scaled scores against block `c`.
    #[inline(always)]
    unsafe fn scores_avx2<const D: usize>(&self, i: usize, c: usize) -> __m256 {
        let mut acc = _mm256_setzero_ps();
        let kt = self.kt.as_ptr().add(c * W);
        for d in 0..D {
            let q = _mm256_set1_ps(self.q[i * D + d] * self.scale);
            acc = _mm256_fmadd_ps(q, _mm256_loadu_ps(kt.add(d * self.stride)), acc);
        }
        acc
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn forward_avx2<const D: usize>(&self, o: &mut [f32], lse: &mut [f32]) {
        let mut row = vec![0f32; self.stride];
        let (vt, stride) = (self.vt.as_ptr(), self.stride);
        for i in 0..self.l {
            let blocks = i / W + 1;
            let mut max = _mm256_set1_ps(f32::NEG_INFINITY);
            for c in 0..blocks {
                let mut s = self.scores_avx2::<D>(i, c);
                if c + 1 == blocks {
                    s = _mm256_blendv_ps(_mm256_set1_ps(f32::NEG_INFINITY), s, causal(c, i));
                }
                max = _mm256_max_ps(max, s);
                _mm256_storeu_ps(row.as_mut_ptr().add(c * W), s);
            }
            let m = lanes(max).iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mv = _mm256_set1_ps(m);
            let mut total = _mm256_setzero_ps();
            let mut acc = [_mm256_setzero_ps(); D];
            for c in 0..blocks {
                let mut p =
                    exp_nonpositive(_mm256_sub_ps(_mm256_loadu_ps(row.as_ptr().add(c * W)), mv));
                if c + 1 == blocks {
                    p = _mm256_and_ps(p, causal(c, i));
                }
                total = _mm256_add_ps(total, p);
                for (d, acc) in acc.iter_mut().enumerate() {
                    let v = _mm256_loadu_ps(vt.add(d * stride + c * W));
                    *acc = _mm256_fmadd_ps(p, v, *acc);
                }
            }
            let total = hsum(total);
            let inv = 1.0 / total;
            for (d, acc) in acc.iter().enumerate() {
                o[i * D + d] = hsum(*acc) * inv;
            }
            lse[i] = m + total.ln();
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn backward_avx2<const D: usize>(
        &self,
        o: &[f32],
        lse: &[f32],
        grad_o: &[f32],
        grads: Grads<'_>,
    ) {
        let stride = self.stride;
        let mut dkt = vec![0f32; D * stride];
        let mut dvt = vec![0f32; D * stride];
        let (kt, vt) = (self.kt.as_ptr(), self.vt.as_ptr());
        for i in 0..self.l {
            let (go, delta) = super::grad_row::<D>(grad_o, o, i);
            let (delta, lse_i) = (_mm256_set1_ps(delta), _mm256_set1_ps(lse[i]));
            let mut dq = [_mm256_setzero_ps(); D];
            let blocks = i / W + 1;
            for c in 0..blocks {
                let s = self.scores_avx2::<D>(i, c);
                let mut p = exp_nonpositive(_mm256_sub_ps(s, lse_i));
                if c + 1 == blocks {
                    p = _mm256_and_ps(p, causal(c, i));
                }
                let mut dp = _mm256_setzero_ps();
                for d in 0..D {
                    let v = _mm256_loadu_ps(vt.add(d * stride + c * W));
                    dp = _mm256_fmadd_ps(_mm256_set1_ps(go[d]), v, dp);
                }
                let ds = _mm256_mul_ps(p, _mm256_sub_ps(dp, delta));
                for d in 0..D {
                    let at = d * stride + c * W;
                    let k = _mm256_loadu_ps(kt.add(at));
                    dq[d] = _mm256_fmadd_ps(ds, k, dq[d]);
                    let a = _mm256_set1_ps(self.q[i * D + d] * self.scale);
                    let dk = dkt.as_mut_ptr().add(at);
                    _mm256_storeu_ps(dk, _mm256_fmadd_ps(a, ds, _mm256_loadu_ps(dk)));
                    let dv = dvt.as_mut_ptr().add(at);
                    let g = _mm256_set1_ps(go[d]);
                    _mm256_storeu_ps(dv, _mm256_fmadd_ps(g, p, _mm256_loadu_ps(dv)));
                }
            }
            for (d, acc) in dq.iter().enumerate() {
                grads.q[i * D + d] = hsum(*acc) * self.scale;
            }
        }
        super::transpose_into(&dkt, grads.k, D, stride);
        super::transpose_into(&dvt, grads.v, D, stride);
    }
}
