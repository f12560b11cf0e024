//! The GRU recurrence of the agents' training forward, and its BPTT, in plain Rust on host
//! copies of the GRU's weights: what the fused path runs on the CPU.
//!
//! Why (issue 22): a step of the recurrence on 3m is one `[96, 64] x [64, 192]` matmul and
//! ~6k elements of gate arithmetic, but through libtorch it cost ~128 us forward and ~200 us
//! backward against ~30 us for the matmul itself (`models/examples/qmix_stages.rs`): a dozen
//! dispatched ops a step, each allocating its output. Here the products go through ndarray's
//! `general_mat_mul` (matrixmultiply's runtime-selected kernels: 73-88 GFLOP/s on these shapes
//! on the build machine, against ~65 for libtorch's MKL call with its dispatch) into
//! step-sized buffers, and the gates are one loop a step. Whole dense 3m trainings ran 1.4x
//! faster (`results/qmix_bench.md`). A register-blocked product without matrixmultiply's
//! per-call packing of the weights (11% of a training's time) was tried and was no faster;
//! the backward's weight gradients as one product over all rows were slower (8m 174-248 ms
//! an update against 157-172 with them per step: the all-rows gate gradients leave the cache).
//! Same equations as `GruWeights::cell` and the libtorch BPTT in `gru_tape.rs`, which stays
//! for other devices; the two agree to 1e-5 (tests here and in `gru_tape.rs`).

use ndarray::linalg::general_mat_mul;
use ndarray::{ArrayView2, ArrayViewMut2};
use tch::Tensor;

use crate::iie::host_math::exp_nonpositive;
use crate::tensors::host_values;

/// `1 / (1 + e^-x)` without a libm call, so that a row of gates vectorises.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    let e = exp_nonpositive(-x.abs());
    let s = 1.0 / (1.0 + e);
    if x >= 0.0 {
        s
    } else {
        e * s
    }
}

/// `tanh(x) = sign(x) (1 - e^-2|x|) / (1 + e^-2|x|)`, within ~1e-7 of `f32::tanh`.
#[inline(always)]
fn tanh(x: f32) -> f32 {
    let e = exp_nonpositive(-2.0 * x.abs());
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

fn view(data: &[f32], rows: usize, cols: usize) -> ArrayView2<'_, f32> {
    ArrayView2::from_shape((rows, cols), &data[..rows * cols])
        .expect("a host buffer holds rows * cols values")
}

fn view_mut(data: &mut [f32], rows: usize, cols: usize) -> ArrayViewMut2<'_, f32> {
    ArrayViewMut2::from_shape((rows, cols), &mut data[..rows * cols])
        .expect("a host buffer holds rows * cols values")
}

/// `rows` copies of `bias`, the starting value of `x W^T + b`.
fn rows_of(bias: &[f32], rows: usize, out: &mut [f32]) {
    for row in out.chunks_exact_mut(bias.len()).take(rows) {
        row.copy_from_slice(bias);
    }
}

/// Adds the column sums of `rows` to `sums`.
fn add_column_sums(rows: &ArrayView2<'_, f32>, sums: &mut [f32]) {
    for row in rows.rows() {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
}

/// The packed layout of a sequence: the live rows of each step, each step's rows a prefix of
/// the previous step's (see [`crate::live_rows::LiveRows`]).
#[derive(Debug, Clone)]
pub(crate) struct Steps {
    rows: Vec<usize>,
    offsets: Vec<usize>,
    total: usize,
    widest: usize,
}

impl Steps {
    pub fn new(per_step: &[i64]) -> Self {
        let rows: Vec<usize> = per_step.iter().map(|&r| r.max(0) as usize).collect();
        let mut offsets = Vec::with_capacity(rows.len());
        let mut total = 0;
        for &r in &rows {
            offsets.push(total);
            total += r;
        }
        let widest = rows.iter().copied().max().unwrap_or(0);
        Self {
            rows,
            offsets,
            total,
            widest,
        }
    }
}

/// Host copies of a GRU's weights: `W_ih`, `W_hh` in PyTorch's layout (`[3H, H]` row-major,
/// gates r, z, n) for the backward, and transposed (`[H, 3H]`) for the forward.
#[derive(Debug, Clone)]
pub(crate) struct HostGru {
    hidden: usize,
    w_ih: Vec<f32>,
    w_hh: Vec<f32>,
    w_ih_t: Vec<f32>,
    w_hh_t: Vec<f32>,
    b_ih: Vec<f32>,
    b_hh: Vec<f32>,
}

/// What the backward needs of each packed row: the gates `[r, z]`, `n`, and `W_hn h + b_hn`.
#[derive(Debug, Default)]
pub(crate) struct GruTrace {
    rz: Vec<f32>,
    n: Vec<f32>,
    gh_n: Vec<f32>,
}

/// The gradients of the GRU's weights (PyTorch's layout) and of its input.
#[derive(Debug)]
pub(crate) struct GruGrads {
    pub w_ih: Vec<f32>,
    pub b_ih: Vec<f32>,
    pub w_hh: Vec<f32>,
    pub b_hh: Vec<f32>,
    pub x: Vec<f32>,
}

impl HostGru {
    /// From `weight_ih`, `weight_hh` (`[3H, H]`) and their biases; `None` if a tensor cannot be
    /// read back as f32 or the shapes do not fit.
    pub fn new(w_ih: &Tensor, w_hh: &Tensor, b_ih: &Tensor, b_hh: &Tensor) -> Option<Self> {
        let size = w_ih.size();
        let [gates, hidden] = size[..] else {
            return None;
        };
        let (gates, hidden) = (usize::try_from(gates).ok()?, usize::try_from(hidden).ok()?);
        let gru = Self {
            hidden,
            w_ih: host_values(w_ih)?,
            w_hh: host_values(w_hh)?,
            w_ih_t: host_values(&w_ih.tr())?,
            w_hh_t: host_values(&w_hh.tr())?,
            b_ih: host_values(b_ih)?,
            b_hh: host_values(b_hh)?,
        };
        let fits = gates == 3 * hidden
            && gru.w_ih.len() == gates * hidden
            && gru.w_hh.len() == gates * hidden
            && gru.w_ih_t.len() == gates * hidden
            && gru.w_hh_t.len() == gates * hidden
            && gru.b_ih.len() == gates
            && gru.b_hh.len() == gates;
        fits.then_some(gru)
    }

    /// The outputs `h_t` of every packed row of `x` (`[total, H]`, the GRU's inputs), from a
    /// zero state; with `trace`, also what [`backward`](Self::backward) needs.
    ///
    /// On x86-64 CPUs with AVX2 the same code runs compiled for 256-bit vectors (the gate loops
    /// ran at ~36 us a step on 3m shapes as SSE2); without FMA contraction the gates are the
    /// same arithmetic in the same order on both paths (matrixmultiply picks its own kernel by
    /// CPU either way). Each path is deterministic.
    pub fn forward(&self, x: &[f32], steps: &Steps, trace: Option<&mut GruTrace>) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked on the line above.
            #[allow(unsafe_code)]
            return unsafe { self.forward_avx2(x, steps, trace) };
        }
        self.forward_portable(x, steps, trace)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32], steps: &Steps, trace: Option<&mut GruTrace>) -> Vec<f32> {
        self.forward_portable(x, steps, trace)
    }

    /// [`Self::backward`] compiled for AVX2, as [`Self::forward`] is.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn backward_avx2(
        &self,
        x: &[f32],
        hs: &[f32],
        steps: &Steps,
        trace: &GruTrace,
        d_hs: &[f32],
    ) -> GruGrads {
        self.backward_portable(x, hs, steps, trace, d_hs)
    }

    /// [`Self::forward`] for the baseline target (SSE2 on x86-64).
    #[inline(always)]
    fn forward_portable(
        &self,
        x: &[f32],
        steps: &Steps,
        mut trace: Option<&mut GruTrace>,
    ) -> Vec<f32> {
        let (hd, total) = (self.hidden, steps.total);
        let g = 3 * hd;
        if let Some(t) = trace.as_deref_mut() {
            t.rz = vec![0.0; total * 2 * hd];
            t.n = vec![0.0; total * hd];
            t.gh_n = vec![0.0; total * hd];
        }
        let mut hs = vec![0.0; total * hd];
        // Per-step projections into step-sized buffers: small matmuls run at least as fast as
        // one over all steps here, and the buffers stay in cache.
        let (mut gi, mut gh) = (vec![0.0; steps.widest * g], vec![0.0; steps.widest * g]);
        let (zeros, mut scratch_rz, mut scratch_n) =
            (vec![0.0; hd], vec![0.0; 2 * hd], vec![0.0; hd]);
        for (step, (&rows, &offset)) in steps.rows.iter().zip(&steps.offsets).enumerate() {
            rows_of(&self.b_ih, rows, &mut gi);
            general_mat_mul(
                1.0,
                &view(&x[offset * hd..], rows, hd),
                &view(&self.w_ih_t, hd, g),
                1.0,
                &mut view_mut(&mut gi, rows, g),
            );
            rows_of(&self.b_hh, rows, &mut gh);
            let (done, rest) = hs.split_at_mut(offset * hd);
            let h_prev = (step > 0).then(|| &done[steps.offsets[step - 1] * hd..][..rows * hd]);
            if let Some(h) = h_prev {
                general_mat_mul(
                    1.0,
                    &view(h, rows, hd),
                    &view(&self.w_hh_t, hd, g),
                    1.0,
                    &mut view_mut(&mut gh, rows, g),
                );
            }
            let out = &mut rest[..rows * hd];
            for i in 0..rows {
                let row = offset + i;
                let gi_row = &gi[i * g..][..g];
                let gh_row = &gh[i * g..][..g];
                let prev = h_prev.map_or(&zeros[..], |h| &h[i * hd..][..hd]);
                let (rz, n) = match trace.as_deref_mut() {
                    Some(t) => {
                        t.gh_n[row * hd..][..hd].copy_from_slice(&gh_row[2 * hd..]);
                        (
                            &mut t.rz[row * 2 * hd..][..2 * hd],
                            &mut t.n[row * hd..][..hd],
                        )
                    }
                    None => (&mut scratch_rz[..], &mut scratch_n[..]),
                };
                gates(gi_row, gh_row, prev, rz, n, &mut out[i * hd..][..hd]);
            }
        }
        hs
    }

    /// BPTT from the gradient `d_hs` of every output of [`forward`](Self::forward) (`x`, `hs`
    /// and `trace` as it took and returned them); AVX2 where the CPU has it, as the forward.
    pub fn backward(
        &self,
        x: &[f32],
        hs: &[f32],
        steps: &Steps,
        trace: &GruTrace,
        d_hs: &[f32],
    ) -> GruGrads {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked on the line above.
            #[allow(unsafe_code)]
            return unsafe { self.backward_avx2(x, hs, steps, trace, d_hs) };
        }
        self.backward_portable(x, hs, steps, trace, d_hs)
    }

    #[inline(always)]
    fn backward_portable(
        &self,
        x: &[f32],
        hs: &[f32],
        steps: &Steps,
        trace: &GruTrace,
        d_hs: &[f32],
    ) -> GruGrads {
        let (hd, total) = (self.hidden, steps.total);
        let g = 3 * hd;
        let (mut w_ih, mut w_hh) = (vec![0.0; g * hd], vec![0.0; g * hd]);
        let (mut b_ih, mut b_hh) = (vec![0.0; g], vec![0.0; g]);
        let mut d_x = vec![0.0; total * hd];
        // Step-sized buffers, as in the forward.
        let (mut d_gi, mut d_gh) = (vec![0.0; steps.widest * g], vec![0.0; steps.widest * g]);
        // The gradient reaching each step's state from the step after it, and in all.
        let (mut d_next, mut dh) = (vec![0.0; steps.widest * hd], vec![0.0; steps.widest * hd]);
        let (zeros, mut next_rows) = (vec![0.0; hd], 0);
        for step in (0..steps.rows.len()).rev() {
            let (rows, offset) = (steps.rows[step], steps.offsets[step]);
            dh[..rows * hd].copy_from_slice(&d_hs[offset * hd..][..rows * hd]);
            for (d, n) in dh.iter_mut().zip(&d_next[..next_rows * hd]) {
                *d += n;
            }
            let h_prev = (step > 0).then(|| &hs[steps.offsets[step - 1] * hd..][..rows * hd]);
            for i in 0..rows {
                let row = offset + i;
                gates_backward(
                    &trace.rz[row * 2 * hd..][..2 * hd],
                    &trace.n[row * hd..][..hd],
                    &trace.gh_n[row * hd..][..hd],
                    h_prev.map_or(&zeros[..], |h| &h[i * hd..][..hd]),
                    &dh[i * hd..][..hd],
                    &mut d_gi[i * g..][..g],
                    &mut d_gh[i * g..][..g],
                    &mut d_next[i * hd..][..hd],
                );
            }
            let (d_gi, d_gh) = (view(&d_gi, rows, g), view(&d_gh, rows, g));
            let d_next_view = &mut view_mut(&mut d_next, rows, hd);
            general_mat_mul(1.0, &d_gh, &view(&self.w_hh, g, hd), 1.0, d_next_view);
            let d_x_t = &mut view_mut(&mut d_x[offset * hd..], rows, hd);
            general_mat_mul(1.0, &d_gi, &view(&self.w_ih, g, hd), 1.0, d_x_t);
            let x_t = view(&x[offset * hd..], rows, hd);
            let w_ih = &mut view_mut(&mut w_ih, g, hd);
            general_mat_mul(1.0, &d_gi.t(), &x_t, 1.0, w_ih);
            if let Some(h) = h_prev {
                let w_hh = &mut view_mut(&mut w_hh, g, hd);
                general_mat_mul(1.0, &d_gh.t(), &view(h, rows, hd), 1.0, w_hh);
            }
            add_column_sums(&d_gi, &mut b_ih);
            add_column_sums(&d_gh, &mut b_hh);
            next_rows = rows;
        }
        GruGrads {
            w_ih,
            b_ih,
            w_hh,
            b_hh,
            x: d_x,
        }
    }
}

/// One row's gates and output, PyTorch's GRU equations: `r, z = σ(gi_rz + gh_rz)`,
/// `n = tanh(gi_n + r * gh_n)`, `h' = n + z * (h - n)`.
#[inline(always)]
fn gates(gi: &[f32], gh: &[f32], prev: &[f32], rz: &mut [f32], n: &mut [f32], out: &mut [f32]) {
    let hd = out.len();
    // Zipped slices, not indices: without bounds checks the loops vectorise.
    for (rz, (gi, gh)) in rz.iter_mut().zip(gi.iter().zip(gh)) {
        *rz = sigmoid(gi + gh);
    }
    let (r, z) = rz.split_at(hd);
    let (gi_n, gh_n) = (&gi[2 * hd..], &gh[2 * hd..]);
    for (n, ((gi, gh), r)) in n.iter_mut().zip(gi_n.iter().zip(gh_n).zip(r)) {
        *n = tanh(gi + r * gh);
    }
    for (h, ((n, z), p)) in out.iter_mut().zip(n.iter().zip(z).zip(prev)) {
        *h = n + z * (p - n);
    }
}

/// One row's gate gradients from `dh`, the gradient of its output: `d_gi = [da_r, da_z, da_n]`,
/// `d_gh = [da_r, da_z, r da_n]`, and `dh z` (the part that reaches `h` directly) into
/// `d_prev`.
#[inline(always)]
fn gates_backward(
    rz: &[f32],
    n: &[f32],
    gh_n: &[f32],
    prev: &[f32],
    dh: &[f32],
    d_gi: &mut [f32],
    d_gh: &mut [f32],
    d_prev: &mut [f32],
) {
    let hd = dh.len();
    // Slices of exactly `hd` values: indexing them by `j < hd` needs no bounds checks, so the
    // loop vectorises.
    let (r, z) = (&rz[..hd], &rz[hd..][..hd]);
    let (n, gh_n, p, d_prev) = (&n[..hd], &gh_n[..hd], &prev[..hd], &mut d_prev[..hd]);
    let (d_ir, rest) = d_gi.split_at_mut(hd);
    let (d_iz, d_in) = rest.split_at_mut(hd);
    let (d_ir, d_iz, d_in) = (&mut d_ir[..hd], &mut d_iz[..hd], &mut d_in[..hd]);
    let (d_hr, rest) = d_gh.split_at_mut(hd);
    let (d_hz, d_hn) = rest.split_at_mut(hd);
    let (d_hr, d_hz, d_hn) = (&mut d_hr[..hd], &mut d_hz[..hd], &mut d_hn[..hd]);
    for j in 0..hd {
        let d = dh[j];
        let dz = d * (p[j] - n[j]);
        let dh_z = d * z[j];
        let da_n = (d - dh_z) * (1.0 - n[j] * n[j]);
        let da_r = da_n * gh_n[j] * r[j] * (1.0 - r[j]);
        let da_z = dz * z[j] * (1.0 - z[j]);
        d_ir[j] = da_r;
        d_iz[j] = da_z;
        d_in[j] = da_n;
        d_hr[j] = da_r;
        d_hz[j] = da_z;
        d_hn[j] = da_n * r[j];
        d_prev[j] = dh_z;
    }
}

#[cfg(test)]
mod tests {
    use tch::{Device, Kind, Tensor};

    use super::{GruTrace, HostGru, Steps};
    use crate::tensors::host_values;

    /// At a 3m batch's sizes (hidden 64, 96 rows thinning out over 40 steps), the host forward
    /// and BPTT against libtorch's own `gru_cell` with autograd: products with long inner
    /// dimensions and the per-step recurrence both get exercised.
    #[test]
    fn forward_and_bptt_match_libtorch_autograd_at_3m_sizes() {
        tch::manual_seed(11);
        let (hd, steps_n) = (64i64, 40usize);
        let per_step: Vec<i64> = (0..steps_n as i64).map(|t| 96 - 2 * t).collect();
        let total: i64 = per_step.iter().sum();
        let param = |shape: &[i64]| Tensor::randn(shape, (Kind::Float, Device::Cpu)) * 0.3;
        let (w_ih, w_hh) = (param(&[3 * hd, hd]), param(&[3 * hd, hd]));
        let (b_ih, b_hh) = (param(&[3 * hd]), param(&[3 * hd]));
        let x = param(&[total, hd]) * 3.0;
        let d_hs = Tensor::randn([total, hd], (Kind::Float, Device::Cpu));

        let leaf = |t: &Tensor| t.detach().set_requires_grad(true);
        let (tw_ih, tw_hh, tb_ih, tb_hh, tx) =
            (leaf(&w_ih), leaf(&w_hh), leaf(&b_ih), leaf(&b_hh), leaf(&x));
        let mut h = Tensor::zeros([per_step[0], hd], (Kind::Float, Device::Cpu));
        let mut outs = Vec::new();
        for (x_t, &rows) in tx.split_with_sizes(&per_step, 0).iter().zip(&per_step) {
            h = x_t.gru_cell(
                &h.narrow(0, 0, rows),
                &tw_ih,
                &tw_hh,
                Some(&tb_ih),
                Some(&tb_hh),
            );
            outs.push(h.shallow_clone());
        }
        let hs_torch = Tensor::cat(&outs, 0);
        (&hs_torch * &d_hs).sum(Kind::Float).backward();

        let gru = HostGru::new(&w_ih, &w_hh, &b_ih, &b_hh).expect("host weights");
        let x_host = host_values(&x).expect("x");
        let steps = Steps::new(&per_step);
        let mut trace = GruTrace::default();
        let hs = gru.forward(&x_host, &steps, Some(&mut trace));
        let grads = gru.backward(
            &x_host,
            &hs,
            &steps,
            &trace,
            &host_values(&d_hs).expect("d"),
        );

        let max_diff = |a: &[f32], b: &Tensor| {
            let b = host_values(b).expect("readable");
            assert_eq!(a.len(), b.len());
            let scale = b.iter().fold(1f32, |m, v| m.max(v.abs()));
            a.iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max)
                / scale
        };
        assert!(max_diff(&hs, &hs_torch) < 1e-5, "outputs");
        for (name, got, want) in [
            ("w_ih", &grads.w_ih, tw_ih.grad()),
            ("w_hh", &grads.w_hh, tw_hh.grad()),
            ("b_ih", &grads.b_ih, tb_ih.grad()),
            ("b_hh", &grads.b_hh, tb_hh.grad()),
            ("x", &grads.x, tx.grad()),
        ] {
            let d = max_diff(got, &want);
            assert!(d < 1e-5, "{name}: relative difference {d}");
        }
    }
}
