//! The GPT's one-token-at-a-time inference in plain Rust, on host copies of its weights.
//!
//! Why: a rollout feeds the 6-layer, 64-dim GPT one token at a time. At that size a libtorch
//! cached forward is almost all per-op overhead (about 20 ops per layer: dispatch, allocation,
//! the KV cache's `cat`), not arithmetic. These loops do the same maths without it: pre-LN
//! blocks, one-query attention `softmax(q k^T / sqrt(hd)) v` over a key/value cache that grows
//! by appending, exact-erf GELU, LayerNorm with the eps of `layers::layer_norm`. Outputs agree
//! with `Gpt::forward` up to float rounding (tests below and in `imagination_tests`).

use tch::{nn, Tensor};

use crate::iie::host_math::{dot, gelu, layer_norm, softmax};
use crate::iie::layers::LAYER_NORM_EPS;

use crate::tensors::host_values;

/// `y = W x + b`, `W` row-major `[out, in]` (torch's layout).
#[derive(Debug, Clone)]
pub(crate) struct HostLinear {
    weight: Vec<f32>,
    bias: Vec<f32>,
    input: usize,
}

impl HostLinear {
    pub fn new(weight: &Tensor, bias: Option<&Tensor>) -> Option<Self> {
        let size = weight.size();
        let [output, input] = size[..] else {
            return None;
        };
        let (output, input) = (output as usize, input as usize);
        let bias = match bias {
            Some(b) => host_values(b)?,
            None => vec![0.0; output],
        };
        let weight = host_values(weight)?;
        (bias.len() == output && weight.len() == output * input).then_some(Self {
            weight,
            bias,
            input,
        })
    }

    pub fn output(&self) -> usize {
        self.bias.len()
    }

    #[inline(always)]
    pub fn apply(&self, x: &[f32], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.input);
        for ((row, b), out) in self.weight.chunks_exact(self.input).zip(&self.bias).zip(y) {
            *out = b + dot(row, x);
        }
    }

    /// The map of a one-hot input: column `i` of `W` plus `b` (exactly what the matmul gives).
    pub fn one_hot(&self, i: usize, y: &mut [f32]) {
        for ((row, b), out) in self.weight.chunks_exact(self.input).zip(&self.bias).zip(y) {
            *out = row[i] + b;
        }
    }

    /// The map of a one-element input `[v]`.
    pub fn scalar(&self, v: f32, y: &mut [f32]) {
        debug_assert_eq!(self.input, 1);
        for ((w, b), out) in self.weight.iter().zip(&self.bias).zip(y) {
            *out = w * v + b;
        }
    }
}

/// LayerNorm with affine weights.
#[derive(Debug, Clone)]
pub(crate) struct HostNorm {
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl HostNorm {
    pub fn new(norm: &nn::LayerNorm) -> Option<Self> {
        Some(Self {
            weight: host_values(norm.ws.as_ref()?)?,
            bias: host_values(norm.bs.as_ref()?)?,
        })
    }

    pub fn from_tensors(weight: &Tensor, bias: &Tensor) -> Option<Self> {
        Some(Self {
            weight: host_values(weight)?,
            bias: host_values(bias)?,
        })
    }

    #[inline(always)]
    pub fn apply(&self, x: &[f32], y: &mut [f32]) {
        layer_norm(x, &self.weight, &self.bias, LAYER_NORM_EPS as f32, y);
    }
}

/// One pre-LN block's weights.
#[derive(Debug, Clone)]
pub(crate) struct HostBlock {
    pub ln1: HostNorm,
    pub qkv: HostLinear,
    pub proj: HostLinear,
    pub ln2: HostNorm,
    pub fc: HostLinear,
    pub out: HostLinear,
}

/// Keys and values of every layer, feature-major: row `f` (head `f / hd`, dimension
/// `f % hd`) holds that feature of every cached token, `cap` slots apart, so one query's
/// attention runs along contiguous rows (vectorised) and a token is appended by writing one
/// column. Capacity doubles when full.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HostCache {
    /// Per layer, `[D, cap]`.
    keys: Vec<Vec<f32>>,
    values: Vec<Vec<f32>>,
    len: usize,
    cap: usize,
}

impl HostCache {
    /// From per-layer `(keys, values)`, each `[D, len]` feature-major.
    pub(crate) fn from_rows(layers: Vec<(Vec<f32>, Vec<f32>)>, len: usize) -> Self {
        let (keys, values) = layers.into_iter().unzip();
        Self {
            keys,
            values,
            len,
            cap: len,
        }
    }

    /// Tokens cached so far.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Room for one more token in `layers` layers of `embed` features.
    fn make_room(&mut self, layers: usize, embed: usize) {
        if self.keys.len() != layers {
            *self = Self {
                keys: vec![Vec::new(); layers],
                values: vec![Vec::new(); layers],
                len: 0,
                cap: 0,
            };
        }
        if self.len < self.cap {
            return;
        }
        let cap = (2 * self.cap).max(64);
        let (old, len) = (self.cap, self.len);
        for rows in self.keys.iter_mut().chain(self.values.iter_mut()) {
            let mut grown = vec![0.0; embed * cap];
            if old > 0 {
                for (dst, src) in grown.chunks_exact_mut(cap).zip(rows.chunks_exact(old)) {
                    dst[..len].copy_from_slice(&src[..len]);
                }
            }
            *rows = grown;
        }
        self.cap = cap;
    }
}

/// Reused buffers of one token's pass (no allocation per token once warm).
#[derive(Debug, Default)]
struct Scratch {
    normed: Vec<f32>,
    qkv: Vec<f32>,
    att: Vec<f32>,
    scores: Vec<f32>,
    proj: Vec<f32>,
    hidden: Vec<f32>,
}

/// The GPT trunk on the host; see the module docs.
#[derive(Debug)]
pub struct HostGpt {
    pub(crate) blocks: Vec<HostBlock>,
    pub(crate) ln_f: HostNorm,
    pub(crate) heads: usize,
    pub(crate) embed: usize,
    scratch: Scratch,
}

impl HostGpt {
    pub(crate) fn new(blocks: Vec<HostBlock>, ln_f: HostNorm, heads: usize, embed: usize) -> Self {
        Self {
            blocks,
            ln_f,
            heads,
            embed,
            scratch: Scratch::default(),
        }
    }

    /// Appends the token `x` (`[D]`) to `cache` and writes its output (after the final
    /// LayerNorm) into `out`.
    ///
    /// On x86-64 CPUs with AVX2 the same code runs compiled for 256-bit vectors (every kernel
    /// is inlined into `step_avx2`); without FMA contraction the sums are formed in
    /// the same order, so both paths give the same bits (tested below).
    pub fn step(&mut self, x: &[f32], cache: &mut HostCache, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked on the line above.
            #[allow(unsafe_code)]
            unsafe {
                self.step_avx2(x, cache, out)
            };
            return;
        }
        self.step_portable(x, cache, out);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn step_avx2(&mut self, x: &[f32], cache: &mut HostCache, out: &mut [f32]) {
        self.step_portable(x, cache, out);
    }

    /// [`Self::step`] for the baseline target (SSE2 on x86-64).
    #[inline(always)]
    pub(crate) fn step_portable(&mut self, x: &[f32], cache: &mut HostCache, out: &mut [f32]) {
        let d = self.embed;
        cache.make_room(self.blocks.len(), d);
        let (pos, cap) = (cache.len, cache.cap);
        let s = &mut self.scratch;
        let mut h = x.to_vec();
        for ((block, keys), values) in self
            .blocks
            .iter()
            .zip(cache.keys.iter_mut())
            .zip(cache.values.iter_mut())
        {
            s.normed.resize(d, 0.0);
            block.ln1.apply(&h, &mut s.normed);
            s.qkv.resize(3 * d, 0.0);
            block.qkv.apply(&s.normed, &mut s.qkv);
            for f in 0..d {
                keys[f * cap + pos] = s.qkv[d + f];
                values[f * cap + pos] = s.qkv[2 * d + f];
            }
            s.att.resize(d, 0.0);
            let kv = KvRows {
                keys,
                values,
                cap,
                len: pos + 1,
            };
            attend(&s.qkv[..d], &kv, self.heads, &mut s.scores, &mut s.att);
            s.proj.resize(d, 0.0);
            block.proj.apply(&s.att, &mut s.proj);
            for (v, p) in h.iter_mut().zip(&s.proj) {
                *v += p;
            }
            block.ln2.apply(&h, &mut s.normed);
            s.hidden.resize(block.fc.output(), 0.0);
            block.fc.apply(&s.normed, &mut s.hidden);
            for v in s.hidden.iter_mut() {
                *v = gelu(*v);
            }
            block.out.apply(&s.hidden, &mut s.proj);
            for (v, p) in h.iter_mut().zip(&s.proj) {
                *v += p;
            }
        }
        cache.len += 1;
        self.ln_f.apply(&h, out);
    }
}

/// One layer's cached keys and values (`[D, cap]` feature-major, `len` tokens in use).
struct KvRows<'a> {
    keys: &'a [f32],
    values: &'a [f32],
    cap: usize,
    len: usize,
}

impl KvRows<'_> {
    #[inline(always)]
    fn key(&self, f: usize) -> &[f32] {
        &self.keys[f * self.cap..f * self.cap + self.len]
    }

    #[inline(always)]
    fn value(&self, f: usize) -> &[f32] {
        &self.values[f * self.cap..f * self.cap + self.len]
    }
}

/// One query against every cached key: per head `softmax(q k^T / sqrt(hd)) v`, along the
/// feature rows. `scores` is scratch (`[heads, len]`).
#[inline(always)]
fn attend(q: &[f32], kv: &KvRows<'_>, heads: usize, scores: &mut Vec<f32>, out: &mut [f32]) {
    let hd = q.len() / heads;
    let scale = 1.0 / (hd as f32).sqrt();
    scores.clear();
    scores.resize(heads * kv.len, 0.0);
    for (h, row) in scores.chunks_exact_mut(kv.len).enumerate() {
        let features = h * hd..(h + 1) * hd;
        // four key rows per pass over the scores: fewer loads and stores of `row`
        let mut f = features.start;
        while f + 4 <= features.end {
            let [q0, q1, q2, q3] = [0, 1, 2, 3].map(|i| q[f + i] * scale);
            let [k0, k1, k2, k3] = [0, 1, 2, 3].map(|i| kv.key(f + i));
            for ((((s, a), b), c), d) in row.iter_mut().zip(k0).zip(k1).zip(k2).zip(k3) {
                *s += q0 * a + q1 * b + q2 * c + q3 * d;
            }
            f += 4;
        }
        for f in f..features.end {
            let qf = q[f] * scale;
            for (s, k) in row.iter_mut().zip(kv.key(f)) {
                *s += qf * k;
            }
        }
        softmax(row);
        for f in features {
            out[f] = dot(row, kv.value(f));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn random_gpt(layers: usize, embed: usize, heads: usize) -> HostGpt {
        let lin = |o: i64, i: i64| {
            let w = Tensor::randn([o, i], (Kind::Float, Device::Cpu)) * 0.2;
            let b = Tensor::randn([o], (Kind::Float, Device::Cpu)) * 0.1;
            HostLinear::new(&w, Some(&b)).unwrap()
        };
        let norm = || {
            let w = Tensor::rand([embed as i64], (Kind::Float, Device::Cpu)) + 0.5;
            let b = Tensor::randn([embed as i64], (Kind::Float, Device::Cpu)) * 0.1;
            HostNorm::from_tensors(&w, &b).unwrap()
        };
        let d = embed as i64;
        let blocks = (0..layers)
            .map(|_| HostBlock {
                ln1: norm(),
                qkv: lin(3 * d, d),
                proj: lin(d, d),
                ln2: norm(),
                fc: lin(4 * d, d),
                out: lin(d, 4 * d),
            })
            .collect();
        HostGpt::new(blocks, norm(), heads, embed)
    }

    #[test]
    fn the_dispatched_step_gives_the_portable_steps_bits() {
        tch::manual_seed(3);
        let (embed, tokens) = (64, 150);
        let mut gpt = random_gpt(2, embed, 8);
        let (mut fast, mut portable) = (HostCache::default(), HostCache::default());
        let (mut a, mut b) = (vec![0f32; embed], vec![0f32; embed]);
        for t in 0..tokens {
            let x: Vec<f32> = (0..embed)
                .map(|i| ((i * 7 + t * 13) % 17) as f32 / 9.0 - 0.9)
                .collect();
            gpt.step(&x, &mut fast, &mut a);
            gpt.step_portable(&x, &mut portable, &mut b);
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "token {t}");
        }
        assert_eq!(fast, portable);
    }

    #[test]
    #[ignore]
    fn print_kernel_times() {
        let cpu = || crate::bench::thread_cpu_s().unwrap();
        let w = Tensor::randn([192, 64], (Kind::Float, Device::Cpu));
        let lin = HostLinear::new(&w, None).unwrap();
        let x = vec![0.3f32; 64];
        let mut y = vec![0f32; 192];
        let reps = 20000;
        let c = cpu();
        for _ in 0..reps {
            lin.apply(std::hint::black_box(&x), &mut y);
        }
        println!("linear 64->192 {:.2} us", (cpu() - c) * 1e6 / reps as f64);
        let keys: Vec<f32> = (0..400 * 64).map(|i| (i % 7) as f32 * 0.1).collect();
        let kv = KvRows {
            keys: &keys,
            values: &keys,
            cap: 400,
            len: 400,
        };
        let mut scores = Vec::new();
        let mut out = vec![0f32; 64];
        let reps = 2000;
        let c = cpu();
        for _ in 0..reps {
            attend(std::hint::black_box(&x), &kv, 8, &mut scores, &mut out);
        }
        println!("attend L=400 {:.2} us", (cpu() - c) * 1e6 / reps as f64);
        let mut row: Vec<f32> = (0..400).map(|i| (i % 7) as f32 * -0.1).collect();
        let c = cpu();
        for _ in 0..reps * 8 {
            softmax(std::hint::black_box(&mut row));
        }
        println!(
            "softmax 400 {:.2} us",
            (cpu() - c) * 1e6 / (reps * 8) as f64
        );
        let mut h = vec![0.1f32; 256];
        let c = cpu();
        for _ in 0..reps * 10 {
            for v in std::hint::black_box(&mut h).iter_mut() {
                *v = gelu(*v);
            }
        }
        println!("gelu 256 {:.2} us", (cpu() - c) * 1e6 / (reps * 10) as f64);
    }
}
