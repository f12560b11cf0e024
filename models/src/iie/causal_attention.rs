//! Causal self-attention for the GPT's training and prefill passes on CPU: a libtorch autograd
//! op (`models/csrc/causal_attention.cpp`) whose per-head forward and backward are the loops
//! below.
//!
//! Why: the imagination model has 8 heads of 8 dims. For that head size libtorch's CPU flash
//! kernel (`scaled_dot_product_attention`, causal) spends its time in GEMM calls with an inner
//! dimension of 8, a shape MKL serves through its slow small-matrix path (`sgemm_pst`, 41% of
//! `iie bench iie`'s profile). Measured with the pinned torch, one thread, one layer of a
//! 531-token batch of 16: 83 ms forward, 353 ms forward + backward, 4.8x the 74 ms of the
//! layer's four linear maps, so attention was ~80% of a GPT training step (the unfused
//! `softmax(q k^T) v` graph is 4x slower still). Here a head keeps k and v transposed
//! (`[hd, L]`, zero-padded to whole blocks of 8 keys), so each query's scores, their softmax
//! and the weighted sums run along the keys one AVX2 vector at a time; the backward recomputes
//! the probabilities from the saved log-sum-exp as flash attention does. Same shape: 33-35 ms
//! forward and 121-127 ms forward + backward on one thread, 61-83 ms on two. `iie bench iie` times both ops side by
//! side (`attention_fwd_bwd`, `_libtorch`); its GPT training step fell from 2157 to 941 ms.
//! Results match `scaled_dot_product_attention` to float rounding, outputs and gradients
//! (tests below); the op is deterministic, heads run in parallel under libtorch's intra-op
//! thread count.
//!
//! Only what the GPT needs: float32 on CPU, queries and keys of one length with the causal
//! mask, no attention dropout. [`supported`] says when; [`causal_attention`] falls back to
//! libtorch otherwise.

// The FFI to the C++ shim and the kernels' raw buffers.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_void, CStr};

use tch::{Device, Kind, Tensor};

use crate::iie::host_math::exp_nonpositive;

#[cfg(target_arch = "x86_64")]
mod avx2;

extern "C" {
    fn iie_causal_attention(
        q: *const c_void,
        k: *const c_void,
        v: *const c_void,
        scale: f64,
        forward_head: ForwardHead,
        backward_head: BackwardHead,
        error: *mut *mut c_char,
    ) -> *mut c_void;
    fn iie_causal_attention_free_error(error: *mut c_char);
}

type ForwardHead =
    unsafe extern "C" fn(*const f32, *const f32, *const f32, *mut f32, *mut f32, i64, i64, f32);
type BackwardHead = unsafe extern "C" fn(
    *const f32,
    *const f32,
    *const f32,
    *const f32,
    *const f32,
    *const f32,
    *mut f32,
    *mut f32,
    *mut f32,
    i64,
    i64,
    f32,
);

/// Whether [`causal_attention`] runs the op here for `q` (else it calls libtorch).
pub fn supported(q: &Tensor) -> bool {
    q.device() == Device::Cpu
        && q.kind() == Kind::Float
        && q.dim() == 4
        && q.size().last().is_some_and(|d| HEAD_DIMS.contains(d))
}

/// `softmax(q k^T / sqrt(hd) + causal mask) v` for `q`, `k`, `v` of shape `[B, H, L, hd]`,
/// differentiable in all three; the same as libtorch's
/// `scaled_dot_product_attention(q, k, v, None, 0.0, is_causal = true)`.
pub fn causal_attention(q: &Tensor, k: &Tensor, v: &Tensor) -> Tensor {
    let hd = q.size().last().copied().unwrap_or(1).max(1);
    if !(supported(q) && q.size() == k.size() && k.size() == v.size() && k.kind() == Kind::Float) {
        return Tensor::scaled_dot_product_attention::<Tensor>(
            q, k, v, None, 0.0, true, None, false,
        );
    }
    let scale = 1.0 / (hd as f64).sqrt();
    let mut error: *mut c_char = std::ptr::null_mut();
    // SAFETY: the three pointers are live tensors for the duration of the call; the shim
    // returns a new, owned tensor (what `from_ptr` takes over) or null with `error` set.
    let out = unsafe {
        iie_causal_attention(
            q.as_ptr().cast(),
            k.as_ptr().cast(),
            v.as_ptr().cast(),
            scale,
            forward_head,
            backward_head,
            &mut error,
        )
    };
    if out.is_null() {
        let message = if error.is_null() {
            "no message".to_owned()
        } else {
            // SAFETY: a NUL-terminated string the shim malloc'ed for us; freed right after.
            let m = unsafe { CStr::from_ptr(error) }
                .to_string_lossy()
                .into_owned();
            unsafe { iie_causal_attention_free_error(error) };
            m
        };
        // Shapes and kinds were checked above, so this is a libtorch fault (e.g. out of memory).
        panic!("causal attention (libtorch): {message}");
    }
    // SAFETY: a non-null owned `at::Tensor*` from the shim.
    unsafe { Tensor::from_ptr(out.cast()) }
}

/// The head sizes the op runs (each its own monomorphised kernel); others go to libtorch.
const HEAD_DIMS: [i64; 7] = [1, 2, 4, 8, 16, 32, 64];

/// Keys per block: one AVX2 vector of f32.
const W: usize = 8;

/// Per head: `q`, `k`, `v`, `o` are `[len, hd]` row-major, `lse` is `[len]`.
unsafe extern "C" fn forward_head(
    q: *const f32,
    k: *const f32,
    v: *const f32,
    o: *mut f32,
    lse: *mut f32,
    len: i64,
    hd: i64,
    scale: f32,
) {
    let (l, hd) = (len as usize, hd as usize);
    // SAFETY: the shim passes contiguous per-head slices of these lengths.
    let (head, o, lse) = unsafe {
        (
            Head::new(
                std::slice::from_raw_parts(q, l * hd),
                std::slice::from_raw_parts(k, l * hd),
                std::slice::from_raw_parts(v, l * hd),
                l,
                hd,
                scale,
            ),
            std::slice::from_raw_parts_mut(o, l * hd),
            std::slice::from_raw_parts_mut(lse, l),
        )
    };
    macro_rules! run {
        ($($d:literal)*) => {
            match hd {
                $($d => head.forward_dispatch::<$d>(o, lse),)*
                _ => {}
            }
        };
    }
    run!(1 2 4 8 16 32 64);
}

/// Per head, as [`forward_head`] plus the output's gradient `grad_o` and the three gradients.
unsafe extern "C" fn backward_head(
    q: *const f32,
    k: *const f32,
    v: *const f32,
    o: *const f32,
    lse: *const f32,
    grad_o: *const f32,
    grad_q: *mut f32,
    grad_k: *mut f32,
    grad_v: *mut f32,
    len: i64,
    hd: i64,
    scale: f32,
) {
    let (l, hd) = (len as usize, hd as usize);
    let n = l * hd;
    // SAFETY: the shim passes contiguous per-head slices of these lengths; the three outputs
    // are distinct fresh tensors.
    let (head, o, lse, grad_o, grads) = unsafe {
        (
            Head::new(
                std::slice::from_raw_parts(q, n),
                std::slice::from_raw_parts(k, n),
                std::slice::from_raw_parts(v, n),
                l,
                hd,
                scale,
            ),
            std::slice::from_raw_parts(o, n),
            std::slice::from_raw_parts(lse, l),
            std::slice::from_raw_parts(grad_o, n),
            Grads {
                q: std::slice::from_raw_parts_mut(grad_q, n),
                k: std::slice::from_raw_parts_mut(grad_k, n),
                v: std::slice::from_raw_parts_mut(grad_v, n),
            },
        )
    };
    macro_rules! run {
        ($($d:literal)*) => {
            match hd {
                $($d => head.backward_dispatch::<$d>(o, lse, grad_o, grads),)*
                _ => {}
            }
        };
    }
    run!(1 2 4 8 16 32 64);
}

/// One head: `q` `[l, hd]` row-major, k and v transposed to `[hd, stride]` (`stride` is `l`
/// rounded up to whole blocks of [`W`] keys, zero-padded), so every loop runs along the keys
/// in whole vectors.
struct Head<'a> {
    q: &'a [f32],
    kt: Vec<f32>,
    vt: Vec<f32>,
    l: usize,
    stride: usize,
    scale: f32,
}

struct Grads<'a> {
    q: &'a mut [f32],
    k: &'a mut [f32],
    v: &'a mut [f32],
}

type Block = [f32; W];

/// `[l, hd]` -> `[hd, stride]`, zero-padded.
fn transposed(x: &[f32], l: usize, hd: usize, stride: usize) -> Vec<f32> {
    let mut t = vec![0f32; hd * stride];
    for (j, row) in x.chunks_exact(hd).enumerate().take(l) {
        for (d, &value) in row.iter().enumerate() {
            t[d * stride + j] = value;
        }
    }
    t
}

/// `[hd, stride]` -> `[l, hd]`, into `out`.
fn transpose_into(t: &[f32], out: &mut [f32], hd: usize, stride: usize) {
    for (j, row) in out.chunks_exact_mut(hd).enumerate() {
        for (d, slot) in row.iter_mut().enumerate() {
            *slot = t[d * stride + j];
        }
    }
}

/// Query `i`'s output gradient and `rowsum(do * o)`, the softmax backward's shift.
#[inline(always)]
fn grad_row<'g, const D: usize>(grad_o: &'g [f32], o: &[f32], i: usize) -> (&'g [f32], f32) {
    let go = &grad_o[i * D..(i + 1) * D];
    let delta = go
        .iter()
        .zip(&o[i * D..(i + 1) * D])
        .map(|(a, b)| a * b)
        .sum();
    (go, delta)
}

#[inline(always)]
fn block(x: &[f32], at: usize) -> &Block {
    let s = &x[at..at + W];
    s.try_into().unwrap_or_else(|_| unreachable!())
}

#[inline(always)]
fn block_mut(x: &mut [f32], at: usize) -> &mut Block {
    let s = &mut x[at..at + W];
    s.try_into().unwrap_or_else(|_| unreachable!())
}

impl<'a> Head<'a> {
    fn new(q: &'a [f32], k: &[f32], v: &[f32], l: usize, hd: usize, scale: f32) -> Self {
        let stride = l.div_ceil(W) * W;
        Self {
            q,
            kt: transposed(k, l, hd, stride),
            vt: transposed(v, l, hd, stride),
            l,
            stride,
            scale,
        }
    }

    /// Query `i`'s scaled scores against the keys of block `c` (keys past `i` included).
    #[inline(always)]
    fn scores<const D: usize>(&self, i: usize, c: usize) -> Block {
        let mut acc = [0f32; W];
        for d in 0..D {
            let qd = self.q[i * D + d] * self.scale;
            let k = block(&self.kt, d * self.stride + c * W);
            for t in 0..W {
                acc[t] += qd * k[t];
            }
        }
        acc
    }

    fn forward_dispatch<const D: usize>(&self, o: &mut [f32], lse: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked on the line above.
            unsafe { self.forward_avx2::<D>(o, lse) };
            return;
        }
        self.forward::<D>(o, lse);
    }

    #[inline(always)]
    fn forward<const D: usize>(&self, o: &mut [f32], lse: &mut [f32]) {
        let mut row = vec![0f32; self.stride];
        for i in 0..self.l {
            let blocks = i / W + 1;
            let mut max = [f32::NEG_INFINITY; W];
            for c in 0..blocks {
                let s = self.scores::<D>(i, c);
                for t in 0..W {
                    // keys past i do not count (the causal mask)
                    let s = if c * W + t <= i {
                        s[t]
                    } else {
                        f32::NEG_INFINITY
                    };
                    max[t] = max[t].max(s);
                    row[c * W + t] = s;
                }
            }
            let max = max.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut total = [0f32; W];
            let mut acc = [[0f32; W]; D];
            for c in 0..blocks {
                let mut p = [0f32; W];
                let s = block(&row, c * W);
                for t in 0..W {
                    p[t] = if s[t] == f32::NEG_INFINITY {
                        0.0
                    } else {
                        exp_nonpositive(s[t] - max)
                    };
                    total[t] += p[t];
                }
                for (d, acc) in acc.iter_mut().enumerate() {
                    let v = block(&self.vt, d * self.stride + c * W);
                    for t in 0..W {
                        acc[t] += p[t] * v[t];
                    }
                }
            }
            let total: f32 = total.iter().sum();
            let inv = 1.0 / total;
            for (d, acc) in acc.iter().enumerate() {
                o[i * D + d] = acc.iter().sum::<f32>() * inv;
            }
            lse[i] = max + total.ln();
        }
    }

    fn backward_dispatch<const D: usize>(
        &self,
        o: &[f32],
        lse: &[f32],
        grad_o: &[f32],
        grads: Grads<'_>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked on the line above.
            unsafe { self.backward_avx2::<D>(o, lse, grad_o, grads) };
            return;
        }
        self.backward::<D>(o, lse, grad_o, grads);
    }

    /// With `p` the probabilities recomputed from the saved log-sum-exp, in one pass over a
    /// query's key blocks: `dv += p^T do`, `ds = p * (do v^T - rowsum(do * o))`,
    /// `dq = scale ds k`, `dk += scale ds^T q`.
    #[inline(always)]
    fn backward<const D: usize>(&self, o: &[f32], lse: &[f32], grad_o: &[f32], grads: Grads<'_>) {
        let stride = self.stride;
        let mut dkt = vec![0f32; D * stride];
        let mut dvt = vec![0f32; D * stride];
        for i in 0..self.l {
            let (go, delta) = grad_row::<D>(grad_o, o, i);
            let mut dq = [[0f32; W]; D];
            for c in 0..i / W + 1 {
                let s = self.scores::<D>(i, c);
                let mut p = [0f32; W];
                for t in 0..W {
                    p[t] = if c * W + t <= i {
                        exp_nonpositive(s[t] - lse[i])
                    } else {
                        0.0
                    };
                }
                let mut dp = [0f32; W];
                for d in 0..D {
                    let v = block(&self.vt, d * stride + c * W);
                    for t in 0..W {
                        dp[t] += go[d] * v[t];
                    }
                }
                let mut ds = [0f32; W];
                for t in 0..W {
                    ds[t] = p[t] * (dp[t] - delta);
                }
                for d in 0..D {
                    let at = d * stride + c * W;
                    let k = block(&self.kt, at);
                    let a = self.q[i * D + d] * self.scale;
                    let dk = block_mut(&mut dkt, at);
                    for t in 0..W {
                        dq[d][t] += ds[t] * k[t];
                        dk[t] += a * ds[t];
                    }
                    let dv = block_mut(&mut dvt, at);
                    for t in 0..W {
                        dv[t] += go[d] * p[t];
                    }
                }
            }
            for (d, acc) in dq.iter().enumerate() {
                grads.q[i * D + d] = acc.iter().sum::<f32>() * self.scale;
            }
        }
        transpose_into(&dkt, grads.k, D, stride);
        transpose_into(&dvt, grads.v, D, stride);
    }
}

#[cfg(test)]
mod tests;
