//! The agent's training forward with a hand-written GRU backward (BPTT): the recurrence runs
//! without autograd and keeps its gates, about half the op count of autograd's backward. On the
//! CPU it runs on the host ([`HostGru`]); elsewhere with libtorch's ops.

use tch::nn::Module;
use tch::{Kind, Tensor};

use super::host_gru::{GruTrace, HostGru, Steps};
use super::{live_prefix, RnnAgent};
use crate::live_rows::LiveRows;
use crate::tensors::to_vec;

impl RnnAgent {
    /// The fused forward for training, `[B, T, N, A]`, with a hand-written GRU backward: the
    /// recurrence runs without autograd and keeps its gates in the returned [`GruTape`]; after
    /// `loss.backward()`, [`GruTape::backward`] adds the GRU's and `fc1`'s gradients. Same
    /// maths as `forward_seq(inputs, true)`.
    pub fn forward_train(&self, inputs: &Tensor) -> (Tensor, GruTape<'_>) {
        let (b, t, n, _) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        self.forward_train_live(inputs, &LiveRows::all(t, b * n))
    }

    /// [`forward_train`](Self::forward_train) computing only the `live` rows of each step, as
    /// [`forward_live`](Self::forward_live) does; 0 where a row is not live.
    pub fn forward_train_live(&self, inputs: &Tensor, live: &LiveRows) -> (Tensor, GruTape<'_>) {
        self.forward_train_on(inputs, live, self.gru_w.host(self.device))
    }

    /// [`forward_train_live`](Self::forward_train_live) with the recurrence on `host`, or with
    /// libtorch's ops when `None`.
    fn forward_train_on(
        &self,
        inputs: &Tensor,
        live: &LiveRows,
        host: Option<HostGru>,
    ) -> (Tensor, GruTape<'_>) {
        let (b, t, n, d) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        let x = live.pack(&inputs.permute([1, 0, 2, 3]).reshape([t * b * n, d]));
        let x1 = self.fc1.forward(&x).relu();
        let per_step = live.per_step().to_vec();
        let (hs, recurrence) = match host {
            Some(gru) => {
                let (x, steps) = (to_vec(&x1), Steps::new(&per_step));
                let mut trace = GruTrace::default();
                let hs = gru.forward(&x, &steps, Some(&mut trace));
                let out = Tensor::from_slice(&hs).view([-1, self.hidden]);
                let host = HostRecurrence {
                    gru,
                    steps,
                    x,
                    hs,
                    trace,
                };
                (out, Recurrence::Host(Box::new(host)))
            }
            None => {
                let (hs, steps) = self.recurrence_saving(&x1, &per_step);
                (hs, Recurrence::Torch(steps))
            }
        };
        let hs = hs.set_requires_grad(true);
        let q = live
            .unpack(&self.fc2.forward(&hs))
            .view([t, b, n, self.shape.n_actions as i64])
            .permute([1, 0, 2, 3]);
        let tape = GruTape {
            agent: self,
            x1,
            hs,
            recurrence,
            per_step,
        };
        (q, tape)
    }

    /// The recurrence with libtorch's ops, without autograd, keeping each step's gates.
    fn recurrence_saving(&self, x1: &Tensor, per_step: &[i64]) -> (Tensor, Vec<GateTape>) {
        let w = &self.gru_w;
        let mut steps = Vec::with_capacity(per_step.len());
        let hs = tch::no_grad(|| {
            let gi = x1.linear(&w.w_ih, Some(&w.b_ih));
            let first = per_step.first().copied().unwrap_or(0);
            let mut h = Tensor::zeros([first, self.hidden], (Kind::Float, self.device));
            let mut outs = Vec::with_capacity(per_step.len());
            for (gi_t, &rows) in gi.split_with_sizes(per_step, 0).iter().zip(per_step) {
                let (h_new, step) = self.cell_saving(gi_t, &live_prefix(&h, rows));
                h = h_new;
                outs.push(h.shallow_clone());
                steps.push(step);
            }
            Tensor::cat(&outs, 0)
        });
        (hs, steps)
    }

    /// [`cell`](Self::cell) without autograd, keeping what its backward needs.
    fn cell_saving(&self, gi: &Tensor, h: &Tensor) -> (Tensor, GateTape) {
        let hd = self.hidden;
        let w = &self.gru_w;
        let gh = w.b_hh.addmm(h, &w.w_hh_t);
        let gh_parts = gh.split_with_sizes([2 * hd, hd], 1);
        let gi = gi.split_with_sizes([2 * hd, hd], 1);
        let rz = (&gi[0] + &gh_parts[0]).sigmoid();
        let n = gi[1].addcmul(&rz.narrow(1, 0, hd), &gh_parts[1]).tanh();
        let h_new = n.lerp_tensor(h, &rz.narrow(1, hd, hd));
        let gh_n = gh_parts[1].shallow_clone();
        (h_new, GateTape { rz, n, gh_n })
    }
}

/// One step's gates: `rz = [r, z]`, `n`, and `gh_n = W_hn h + b_hn`.
#[derive(Debug)]
struct GateTape {
    rz: Tensor,
    n: Tensor,
    gh_n: Tensor,
}

/// What [`RnnAgent::forward_train`] keeps for the GRU's backward.
#[derive(Debug)]
pub struct GruTape<'a> {
    agent: &'a RnnAgent,
    /// `relu(fc1(x))` of the live rows, `[live rows, H]` step by step, still in autograd's
    /// graph (so fc1 gets its gradient).
    x1: Tensor,
    /// The GRU outputs in the same layout, a leaf: `fc2` and the loss see it, its grad seeds
    /// BPTT.
    hs: Tensor,
    recurrence: Recurrence,
    /// Live rows of each step (a prefix of the previous step's).
    per_step: Vec<i64>,
}

/// How the forward ran the recurrence, and what its backward needs.
#[derive(Debug)]
enum Recurrence {
    /// On the host ([`HostGru`]): the CPU.
    Host(Box<HostRecurrence>),
    /// With libtorch's ops, where the tensors are: each step's gates.
    Torch(Vec<GateTape>),
}

/// The host recurrence's weights, layout, inputs, outputs and gates.
#[derive(Debug)]
struct HostRecurrence {
    gru: HostGru,
    steps: Steps,
    x: Vec<f32>,
    hs: Vec<f32>,
    trace: GruTrace,
}

impl GruTape<'_> {
    /// Back-propagates `hs`'s gradient (set by `loss.backward()`) through time and adds the
    /// gradients of the GRU's weights and of `fc1` to theirs. PyTorch's GRU equations:
    /// `r, z = σ(gi_rz + gh_rz)`, `n = tanh(gi_n + r * gh_n)`, `h' = n + z * (h - n)`.
    pub fn backward(self) {
        let d_hs = self.hs.grad();
        if !d_hs.defined() {
            return;
        }
        let agent = self.agent;
        let w = &agent.gru_w;
        let (g_w_ih, g_b_ih, g_w_hh, g_b_hh, d_x1) = match &self.recurrence {
            Recurrence::Host(r) => {
                let g = r
                    .gru
                    .backward(&r.x, &r.hs, &r.steps, &r.trace, &to_vec(&d_hs));
                let matrix = |v: &[f32]| Tensor::from_slice(v).view([-1, agent.hidden]);
                (
                    matrix(&g.w_ih),
                    Tensor::from_slice(&g.b_ih),
                    matrix(&g.w_hh),
                    Tensor::from_slice(&g.b_hh),
                    matrix(&g.x),
                )
            }
            Recurrence::Torch(steps) => self.torch_backward(steps, &d_hs),
        };
        // Handed to autograd as the gradients of `sum(param * g)`, which also carries `d x1`
        // back through fc1 and the ReLU.
        let surrogate = (&self.x1 * d_x1).sum(Kind::Float)
            + (&w.w_ih * g_w_ih).sum(Kind::Float)
            + (&w.b_ih * g_b_ih).sum(Kind::Float)
            + (&w.w_hh_t * g_w_hh.tr()).sum(Kind::Float)
            + (&w.b_hh * g_b_hh).sum(Kind::Float);
        surrogate.backward();
    }

    /// The BPTT of [`Recurrence::Torch`]: the gradients of `W_ih`, `b_ih`, `W_hh`, `b_hh` and
    /// of the GRU's input.
    fn torch_backward(
        &self,
        steps: &[GateTape],
        d_hs: &Tensor,
    ) -> (Tensor, Tensor, Tensor, Tensor, Tensor) {
        let agent = self.agent;
        let (w, hd) = (&agent.gru_w, agent.hidden);
        let offsets: Vec<i64> = self
            .per_step
            .iter()
            .scan(0, |offset, &rows| {
                let start = *offset;
                *offset += rows;
                Some(start)
            })
            .collect();
        let first = self.per_step.first().copied().unwrap_or(0);
        let hs = self.hs.detach();
        let x1 = self.x1.detach();
        // Weight gradients accumulate step by step in place (in-cache matmuls; on 8m shapes the
        // stacked all-steps form is memory-bound and slower).
        tch::no_grad(|| {
            let zeros = |shape: &[i64]| Tensor::zeros(shape, (Kind::Float, agent.device));
            let (mut g_w_ih, mut g_w_hh) = (zeros(&[3 * hd, hd]), zeros(&[3 * hd, hd]));
            let (mut g_b_ih, mut g_b_hh) = (zeros(&[1, 3 * hd]), zeros(&[1, 3 * hd]));
            let ones = Tensor::ones([1, first], (Kind::Float, agent.device));
            let w_hh = w.w_hh_t.tr();
            let mut d_x1 = Vec::with_capacity(steps.len());
            let mut d_next: Option<Tensor> = None;
            for (step, g) in steps.iter().enumerate().rev() {
                let (offset, rows) = (offsets[step], self.per_step[step]);
                let d_out = d_hs.narrow(0, offset, rows);
                // The next step's rows are a prefix of this step's.
                let dh = match &d_next {
                    Some(d) if d.size()[0] == rows => d_out + d,
                    Some(d) => {
                        let dh = d_out.copy();
                        let mut head = dh.narrow(0, 0, d.size()[0]);
                        head += d;
                        dh
                    }
                    None => d_out,
                };
                let h_prev = if step == 0 {
                    zeros(&[rows, hd])
                } else {
                    hs.narrow(0, offsets[step - 1], rows)
                };
                let (r, z) = (g.rz.narrow(1, 0, hd), g.rz.narrow(1, hd, hd));
                let dz = &dh * (&h_prev - &g.n);
                let dh_z = &dh * &z;
                let da_n = Tensor::tanh_backward(&(&dh - &dh_z), &g.n);
                let da_r = Tensor::sigmoid_backward(&(&da_n * &g.gh_n), &r);
                let da_z = Tensor::sigmoid_backward(&dz, &z);
                let d_gh = Tensor::cat(&[&da_r, &da_z, &(&da_n * &r)], 1);
                let d_gi = Tensor::cat(&[da_r, da_z, da_n], 1);
                d_next = Some(dh_z.addmm(&d_gh, &w_hh));
                let ones = ones.narrow(1, 0, rows);
                let _ = g_w_hh.addmm_(&d_gh.tr(), &h_prev);
                let _ = g_b_hh.addmm_(&ones, &d_gh);
                let _ = g_w_ih.addmm_(&d_gi.tr(), &x1.narrow(0, offset, rows));
                let _ = g_b_ih.addmm_(&ones, &d_gi);
                d_x1.push(d_gi.mm(&w.w_ih));
            }
            d_x1.reverse();
            (
                g_w_ih,
                g_b_ih.view([-1]),
                g_w_hh,
                g_b_hh.view([-1]),
                Tensor::cat(&d_x1, 0),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use tch::{nn, Device, Kind, Tensor};

    use iie_framework::episode::EpisodeBatch;

    use crate::agent::tests::{episode, shape};
    use crate::agent::RnnAgent;
    use crate::live_rows::LiveRows;

    /// Qs and every parameter's gradient of `sum(q * weights)`, by name.
    fn qs_and_grads(
        vs: &nn::VarStore,
        agent: &RnnAgent,
        inputs: &Tensor,
        live: &LiveRows,
        weights: &Tensor,
        on_host: bool,
    ) -> (Tensor, Vec<(String, Tensor)>) {
        for (_, mut p) in vs.variables() {
            p.zero_grad();
        }
        let host = if on_host {
            Some(
                agent
                    .gru_w
                    .host(Device::Cpu)
                    .expect("a CPU agent has host weights"),
            )
        } else {
            None
        };
        let (q, tape) = agent.forward_train_on(inputs, live, host);
        (&q * weights).sum(Kind::Float).backward();
        tape.backward();
        let mut grads: Vec<_> = vs
            .variables()
            .into_iter()
            .map(|(name, p)| (name, p.grad().copy()))
            .collect();
        grads.sort_by(|a, b| a.0.cmp(&b.0));
        (q.detach(), grads)
    }

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
        (a - b).abs().max().double_value(&[])
    }

    #[test]
    fn host_and_libtorch_recurrences_agree_to_1e_5_on_live_rows() {
        tch::manual_seed(7);
        let vs = nn::VarStore::new(Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 16);
        // Longest first, so that later steps have fewer live rows than the first.
        let (a, b, c) = (episode(5, 0.0), episode(3, 1.0), episode(1, 2.0));
        let batch = EpisodeBatch::from_episodes(&[&a, &b, &c]);
        let live = LiveRows::of_batch(&batch, Device::Cpu);
        assert!(live.per_step().windows(2).any(|w| w[1] < w[0]));
        // Large inputs drive the gates towards saturation, where an approximate exp would show.
        let inputs = agent.batch_inputs(&batch) * 3.0;
        let weights = Tensor::randn([3, 6, 2, 3], (Kind::Float, Device::Cpu));
        let (q_host, g_host) = qs_and_grads(&vs, &agent, &inputs, &live, &weights, true);
        let (q_torch, g_torch) = qs_and_grads(&vs, &agent, &inputs, &live, &weights, false);
        let d = max_abs_diff(&q_host, &q_torch);
        assert!(d < 1e-5, "Qs differ by {d}");
        assert_eq!(g_host.len(), 8);
        for ((name, h), (_, t)) in g_host.iter().zip(&g_torch) {
            let d = max_abs_diff(h, t);
            assert!(d < 1e-5, "{name}: gradients differ by {d}");
            assert!(
                t.abs().max().double_value(&[]) > 0.0,
                "{name} got no gradient"
            );
        }
        // The target network's forward (no autograd) runs on the host; with autograd on, the
        // same call records libtorch's ops: both give the training forward's Qs.
        let fused = agent.fused();
        let target = tch::no_grad(|| fused.forward_live(&inputs, &live));
        let recorded = fused.forward_live(&inputs, &live);
        assert!(recorded.requires_grad());
        for (what, q) in [("no-grad host", &target), ("recorded", &recorded)] {
            let d = max_abs_diff(q, &q_torch);
            assert!(d < 1e-5, "{what} forward differs by {d}");
        }
    }
}
