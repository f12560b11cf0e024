//! The op against libtorch's attention, both kernel paths, determinism and the fallback.

use super::*;
use tch::{Device, Kind};

fn inputs(seed: i64, shape: [i64; 4]) -> [Tensor; 3] {
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    // transposed like the GPT's heads, so the op sees non-contiguous inputs
    let make = || {
        Tensor::randn([shape[0], shape[2], shape[1], shape[3]], opts)
            .transpose(1, 2)
            .set_requires_grad(true)
    };
    [make(), make(), make()]
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

/// Output and all three gradients, against libtorch's causal SDPA.
fn check(shape: [i64; 4], seed: i64) {
    let [q, k, v] = inputs(seed, shape);
    let w = Tensor::randn(shape, (Kind::Float, Device::Cpu));
    let ours = causal_attention(&q, &k, &v);
    let loss = (&ours * &w).sum(Kind::Float);
    let g_ours = Tensor::run_backward(&[loss], &[&q, &k, &v], false, false);
    let theirs =
        Tensor::scaled_dot_product_attention::<Tensor>(&q, &k, &v, None, 0.0, true, None, false);
    let loss = (&theirs * &w).sum(Kind::Float);
    let g_theirs = Tensor::run_backward(&[loss], &[&q, &k, &v], false, false);
    assert!(
        max_abs_diff(&ours, &theirs) < 1e-5,
        "output, shape {shape:?}"
    );
    for (name, (a, b)) in ["q", "k", "v"].iter().zip(g_ours.iter().zip(&g_theirs)) {
        let scale = b.abs().max().double_value(&[]).max(1.0);
        let diff = max_abs_diff(a, b);
        assert!(diff < 2e-5 * scale, "grad {name}, shape {shape:?}: {diff}");
    }
}

#[test]
fn matches_libtorch_outputs_and_gradients() {
    check([2, 8, 37, 8], 0); // the GPT's head size
    check([1, 3, 1, 8], 1); // one token
    check([3, 2, 70, 4], 2); // a length off the block width
    check([1, 1, 19, 16], 3);
    check([2, 1, 9, 64], 4);
    check([1, 2, 12, 5], 5); // a head size the op leaves to libtorch
}

/// The GPT's layout: q, k and v are head views of one packed `[B, L, 3D]` projection (rows 3D
/// apart), merged back after the op; the gradient reaches the projection.
#[test]
fn takes_the_gpts_packed_heads() {
    let (b, l, h, hd) = (2, 29, 8, 8);
    let d = h * hd;
    tch::manual_seed(6);
    let opts = (Kind::Float, Device::Cpu);
    let qkv = Tensor::randn([b, l, 3 * d], opts).set_requires_grad(true);
    let parts = qkv.split(d, -1);
    let heads = |t: &Tensor| t.view([b, l, h, hd]).transpose(1, 2);
    let (q, k, v) = (heads(&parts[0]), heads(&parts[1]), heads(&parts[2]));
    assert_eq!(q.stride()[2], 3 * d);
    let w = Tensor::randn([b, l, d], opts);
    let ours = causal_attention(&q, &k, &v);
    let merge = |t: Tensor| t.transpose(1, 2).contiguous().view([b, l, d]);
    let loss = (merge(ours.shallow_clone()) * &w).sum(Kind::Float);
    let g_ours = Tensor::run_backward(&[loss], &[&qkv], false, false);
    let theirs =
        Tensor::scaled_dot_product_attention::<Tensor>(&q, &k, &v, None, 0.0, true, None, false);
    let loss = (merge(theirs.shallow_clone()) * &w).sum(Kind::Float);
    let g_theirs = Tensor::run_backward(&[loss], &[&qkv], false, false);
    assert!(max_abs_diff(&ours, &theirs) < 1e-5);
    let scale = g_theirs[0].abs().max().double_value(&[]).max(1.0);
    let diff = max_abs_diff(&g_ours[0], &g_theirs[0]);
    assert!(diff < 2e-5 * scale, "grad qkv: {diff}");
}

#[test]
fn is_deterministic_and_thread_count_independent() {
    let [q, k, v] = inputs(4, [4, 8, 50, 8]);
    let run = || {
        let out = causal_attention(&q, &k, &v);
        let g = Tensor::run_backward(&[out.sum(Kind::Float)], &[&q, &k, &v], false, false);
        (out, g)
    };
    let before = tch::get_num_threads();
    tch::set_num_threads(1);
    let (a, ga) = run();
    let (a2, _) = run();
    tch::set_num_threads(2);
    let (b, gb) = run();
    tch::set_num_threads(before);
    assert!(a.equal(&a2));
    assert!(a.equal(&b));
    for (x, y) in ga.iter().zip(&gb) {
        assert!(x.equal(y));
    }
}

/// The portable loops (CPUs without AVX2) against the AVX2 kernels, both directions.
#[test]
fn the_portable_path_matches_the_avx2_path() {
    let (l, hd) = (23usize, 8usize);
    let data: Vec<f32> = (0..4 * l * hd)
        .map(|i| ((i * 37 % 101) as f32 - 50.0) / 40.0)
        .collect();
    let head = Head::new(
        &data[..l * hd],
        &data[l * hd..2 * l * hd],
        &data[2 * l * hd..3 * l * hd],
        l,
        hd,
        0.35,
    );
    let grad_o = &data[3 * l * hd..];
    let run = |avx2: bool| {
        let (mut o, mut lse) = (vec![0f32; l * hd], vec![0f32; l]);
        let mut g = vec![vec![0f32; l * hd]; 3];
        let [gq, gk, gv] = &mut g[..] else {
            unreachable!()
        };
        let grads = Grads {
            q: gq,
            k: gk,
            v: gv,
        };
        if avx2 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: only called after the feature check below.
            unsafe {
                head.forward_avx2::<8>(&mut o, &mut lse);
                head.backward_avx2::<8>(&o, &lse, grad_o, grads);
            }
        } else {
            head.forward::<8>(&mut o, &mut lse);
            head.backward::<8>(&o, &lse, grad_o, grads);
        }
        [o, lse, g.concat()].concat()
    };
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        let (a, b) = (run(false), run(true));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{x} vs {y}");
        }
    }
}

#[test]
fn falls_back_to_libtorch_off_its_domain() {
    assert!(!supported(&Tensor::zeros(
        [1, 1, 3, 5],
        (Kind::Float, Device::Cpu)
    )));
    let opts = (Kind::Double, Device::Cpu);
    let q = Tensor::randn([1, 2, 5, 4], opts);
    let out = causal_attention(&q, &q, &q);
    let want =
        Tensor::scaled_dot_product_attention::<Tensor>(&q, &q, &q, None, 0.0, true, None, false);
    assert!(out.allclose(&want, 1e-12, 1e-12, false));
}
