//! Inverted dropout for the GPT's training passes on CPU, with the keep mask drawn in Rust.
//!
//! Why: libtorch's CPU `dropout` draws its mask with `bernoulli_`, a serial kernel that asks the
//! Mersenne-Twister generator for a 64-bit number per element (`random64` plus the kernel's loop
//! were 7.1% of a profiled sparse-3m IIE pretraining, more than the GPT's layer norms, GELUs and
//! AdamW together), then multiplies and divides in two more passes. Here one ChaCha8 stream per
//! call, seeded by a single draw from libtorch's generator, fills a mask of `0` or `1 / (1 - p)`
//! that is applied with one multiply; autograd differentiates through that multiply as it does
//! through libtorch's. The seed given to libtorch still fixes the run: the GPT's trainer steps
//! under `seeding::with_torch_seed`.
//! Elsewhere (GPU, other kinds) it is libtorch's `dropout`.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor};

/// `x` with each element zeroed with probability `p` and the rest scaled by `1 / (1 - p)`
/// when `train`; `x` itself otherwise or when `p == 0`. `p` is in `[0, 1)`.
pub fn dropout(x: &Tensor, p: f64, train: bool) -> Tensor {
    if !train || p <= 0.0 {
        return x.shallow_clone();
    }
    if x.device() != Device::Cpu || x.kind() != Kind::Float || !(0.0..1.0).contains(&p) {
        return x.dropout(p, train);
    }
    let seed = Tensor::randint(i64::MAX, [1], (Kind::Int64, Device::Cpu)).int64_value(&[0]);
    let mask = keep_mask(x.numel(), p, seed as u64);
    x * Tensor::from_slice(&mask).view(x.size().as_slice())
}

/// `n` values, each `1 / (1 - p)` with probability `1 - p` and `0` otherwise, from a ChaCha8
/// stream seeded by `seed`: an element is kept when its 32-bit draw is at least `p * 2^32`.
fn keep_mask(n: usize, p: f64, seed: u64) -> Vec<f32> {
    let threshold = (p * 4_294_967_296.0).ceil().min(u32::MAX as f64) as u32;
    let scale = (1.0 / (1.0 - p)) as f32;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            if rng.next_u32() >= threshold {
                scale
            } else {
                0.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&t.reshape([-1])).expect("float tensor")
    }

    #[test]
    fn keeps_about_one_minus_p_and_scales_what_it_keeps() {
        let x = Tensor::ones([1000, 1000], (Kind::Float, Device::Cpu));
        let y = values(&dropout(&x, 0.1, true));
        let kept = y.iter().filter(|&&v| v != 0.0).count() as f64 / y.len() as f64;
        // binomial sd at n = 1e6, p = 0.1: 3e-4; 5 sd
        assert!((kept - 0.9).abs() < 1.5e-3, "kept {kept}");
        let scale = 1.0 / 0.9f32;
        assert!(y.iter().all(|&v| v == 0.0 || (v - scale).abs() < 1e-6));
        let mean = y.iter().map(|&v| v as f64).sum::<f64>() / y.len() as f64;
        assert!((mean - 1.0).abs() < 2e-3, "mean {mean}");
    }

    #[test]
    fn eval_and_zero_rate_are_the_identity() {
        let x = Tensor::randn([4, 5], (Kind::Float, Device::Cpu));
        assert!(dropout(&x, 0.1, false).equal(&x));
        assert!(dropout(&x, 0.0, true).equal(&x));
    }

    #[test]
    fn the_gradient_is_the_mask() {
        let x = Tensor::randn([64, 33], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let y = dropout(&x, 0.25, true);
        y.sum(Kind::Float).backward();
        let (g, x, y) = (values(&x.grad()), values(&x), values(&y));
        for ((g, x), y) in g.iter().zip(&x).zip(&y) {
            if *g == 0.0 {
                assert_eq!(*y, 0.0);
            } else {
                assert!((g - 1.0 / 0.75).abs() < 1e-6, "{g}");
                assert!((y - x / 0.75).abs() < 1e-5);
            }
        }
        assert!(g.contains(&0.0) && g.iter().any(|&g| g != 0.0));
    }

    #[test]
    fn the_torch_seed_fixes_the_masks_and_calls_differ() {
        let x = Tensor::ones([3, 100], (Kind::Float, Device::Cpu));
        let draw = || dropout(&x, 0.5, true);
        let (a, b) = crate::seeding::with_torch_seed(7, || (draw(), draw()));
        let a2 = crate::seeding::with_torch_seed(7, draw);
        assert!(a.equal(&a2));
        assert!(!a.equal(&b));
    }

    #[test]
    fn the_mask_follows_its_seed_and_its_threshold() {
        assert_eq!(keep_mask(257, 0.3, 11), keep_mask(257, 0.3, 11));
        assert_ne!(keep_mask(257, 0.3, 11), keep_mask(257, 0.3, 12));
        // the stream's first 32-bit word decides element 0
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let w = rng.next_u32();
        let p = (w as f64 + 0.5) / 4_294_967_296.0; // just above w: element 0 dropped
        assert_eq!(keep_mask(1, p, 5)[0], 0.0);
        let p = (w as f64 - 0.5).max(0.0) / 4_294_967_296.0; // just below: kept
        assert!(keep_mask(1, p, 5)[0] > 1.0);
    }
}
