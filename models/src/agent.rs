//! The recurrent agent network shared by all agents: Linear -> ReLU -> GRU -> Linear.
//! Input per agent and step: observation, one-hot last action, one-hot agent id.

use tch::nn::{self, Module, RNN};
use tch::{Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use crate::live_rows::LiveRows;
use crate::tensors::host_values;

mod gru_tape;
mod host_gru;
pub use gru_tape::GruTape;
use host_gru::{HostGru, Steps};

/// The GRU's parameters in PyTorch's layout (gates r, z, n), shared with `RnnAgent::gru`.
#[derive(Debug)]
struct GruWeights {
    w_ih: Tensor,
    /// `weight_hh_l0` transposed (a view), the right operand of `h · W_hh^T`.
    w_hh_t: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
}

impl GruWeights {
    fn shallow_clone(&self) -> Self {
        Self {
            w_ih: self.w_ih.shallow_clone(),
            w_hh_t: self.w_hh_t.shallow_clone(),
            b_ih: self.b_ih.shallow_clone(),
            b_hh: self.b_hh.shallow_clone(),
        }
    }

    /// One GRU step from the input projection `gi = x · W_ih^T + b_ih` (`[rows, 3H]`) and `h`
    /// (`[rows, H]`): PyTorch's equations, `n + z * (h - n)` written as `lerp(n, h, z)`.
    fn cell(&self, gi: &Tensor, h: &Tensor) -> Tensor {
        let hd = self.w_hh_t.size()[0];
        let gh = self
            .b_hh
            .addmm(h, &self.w_hh_t)
            .split_with_sizes([2 * hd, hd], 1);
        let gi = gi.split_with_sizes([2 * hd, hd], 1);
        let rz = (&gi[0] + &gh[0]).sigmoid().split(hd, 1);
        let n = gi[1].addcmul(&rz[0], &gh[1]).tanh();
        n.lerp_tensor(h, &rz[1])
    }

    /// Host copies for the plain-Rust recurrence ([`HostGru`]), on the CPU only (elsewhere
    /// libtorch's ops run where the tensors are).
    fn host(&self, device: Device) -> Option<HostGru> {
        (device == Device::Cpu)
            .then(|| HostGru::new(&self.w_ih, &self.w_hh_t.tr(), &self.b_ih, &self.b_hh))
            .flatten()
    }

    /// The recurrence over packed rows `x` (`relu(fc1(inputs))`, `[total, H]`) from a zero
    /// state: every step's outputs, `[total, H]`. Without autograd (the target network's
    /// forward) it runs on the host where it can; with autograd libtorch's ops record the graph.
    fn outputs(&self, x: &Tensor, per_step: &[i64], hidden: i64, device: Device) -> Tensor {
        let host = (!x.requires_grad())
            .then(|| self.host(device).zip(host_values(x)))
            .flatten();
        if let Some((gru, x)) = host {
            let hs = gru.forward(&x, &Steps::new(per_step), None);
            return Tensor::from_slice(&hs).view([-1, hidden]);
        }
        let gi = x.linear(&self.w_ih, Some(&self.b_ih));
        let first = per_step.first().copied().unwrap_or(0);
        let mut h = Tensor::zeros([first, hidden], (Kind::Float, device));
        let mut outs = Vec::with_capacity(per_step.len());
        // One split (not a narrow per step): its backward is one cat, a narrow's a zero
        // tensor of the whole input per step.
        for (gi_t, &rows) in gi.split_with_sizes(per_step, 0).iter().zip(per_step) {
            h = self.cell(gi_t, &live_prefix(&h, rows));
            outs.push(h.shallow_clone());
        }
        Tensor::cat(&outs, 0)
    }
}

/// What the fused forward reads, as shallow copies of an agent's parameters. `Send` (an
/// `RnnAgent` also holds libtorch's GRU module, which cannot be copied), so that a learner can
/// run the target network's forward on its own thread.
#[derive(Debug)]
pub struct FusedAgent {
    fc1: nn::Linear,
    gru_w: GruWeights,
    fc2: nn::Linear,
    hidden: i64,
    n_actions: i64,
    device: Device,
}

fn shallow_linear(l: &nn::Linear) -> nn::Linear {
    nn::Linear {
        ws: l.ws.shallow_clone(),
        bs: l.bs.as_ref().map(Tensor::shallow_clone),
    }
}

impl FusedAgent {
    /// The fused forward computing only the `live` rows of each step (see
    /// [`LiveRows`]): `[B, T, N, A]`, 0 where a row is not live.
    pub fn forward_live(&self, inputs: &Tensor, live: &LiveRows) -> Tensor {
        let (b, t, n, d) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        let na = self.n_actions;
        // Time-major rows so that each step's rows are contiguous.
        let x = live.pack(&inputs.permute([1, 0, 2, 3]).reshape([t * b * n, d]));
        let x = self.fc1.forward(&x).relu();
        let hs = self
            .gru_w
            .outputs(&x, live.per_step(), self.hidden, self.device);
        live.unpack(&self.fc2.forward(&hs))
            .view([t, b, n, na])
            .permute([1, 0, 2, 3])
    }
}

/// Parameters live under the given VarStore path (`fc1`, `gru`, `fc2`).
#[derive(Debug)]
pub struct RnnAgent {
    fc1: nn::Linear,
    /// libtorch's GRU: only the per-step (pymarl GRUCell) formulation calls it.
    gru: nn::GRU,
    /// The same tensors as `gru`'s, for the hand-written cell that the fused path and acting use.
    gru_w: GruWeights,
    fc2: nn::Linear,
    pub shape: EpisodeShape,
    pub hidden: i64,
    device: Device,
}

impl RnnAgent {
    pub fn input_dim(shape: &EpisodeShape) -> i64 {
        (shape.obs_dim + shape.n_actions + shape.n_agents) as i64
    }

    pub fn new(path: nn::Path, shape: EpisodeShape, hidden: i64) -> Self {
        let device = path.device();
        let gru_path = &path / "gru";
        let gru = crate::init::gru(&gru_path, hidden, hidden);
        let var = |name: &str| {
            gru_path
                .get(name)
                .expect("nn::gru creates weight_ih_l0, weight_hh_l0, bias_ih_l0, bias_hh_l0")
        };
        let gru_w = GruWeights {
            w_ih: var("weight_ih_l0"),
            w_hh_t: var("weight_hh_l0").tr(),
            b_ih: var("bias_ih_l0"),
            b_hh: var("bias_hh_l0"),
        };
        Self {
            fc1: crate::init::linear(&path / "fc1", Self::input_dim(&shape), hidden),
            gru,
            gru_w,
            fc2: crate::init::linear(&path / "fc2", hidden, shape.n_actions as i64),
            shape,
            hidden,
            device,
        }
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// Zero hidden state for `rows` agent-rows: `[1, rows, hidden]`.
    /// `(fc1, gru input, gru hidden, fc2)` as (weight `[out, in]`, bias) pairs, for the host
    /// copy that acting uses ([`crate::host_agent::HostAgent`]).
    pub(crate) fn linear_layers(&self) -> [(Tensor, Option<Tensor>); 4] {
        let w = &self.gru_w;
        [
            (
                self.fc1.ws.shallow_clone(),
                self.fc1.bs.as_ref().map(Tensor::shallow_clone),
            ),
            (w.w_ih.shallow_clone(), Some(w.b_ih.shallow_clone())),
            (w.w_hh_t.tr(), Some(w.b_hh.shallow_clone())),
            (
                self.fc2.ws.shallow_clone(),
                self.fc2.bs.as_ref().map(Tensor::shallow_clone),
            ),
        ]
    }

    pub fn zero_hidden(&self, rows: i64) -> Tensor {
        Tensor::zeros([1, rows, self.hidden], (Kind::Float, self.device))
    }

    /// Agent inputs for every slot of a batch: `[B, T, N, input_dim]`. Stored time-major (a
    /// permuted view of a contiguous `[T, B, N, in]`), so the fused GRU path needs no copy.
    pub fn batch_inputs(&self, batch: &EpisodeBatch) -> Tensor {
        let s = &self.shape;
        let (b, t, n, a) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            s.n_agents as i64,
            s.n_actions as i64,
        );
        let on_device = |x: Tensor| {
            if self.device == Device::Cpu {
                x
            } else {
                x.to_device(self.device)
            }
        };
        let obs = on_device(Tensor::from_slice(&batch.obs))
            .view([b, t, n, s.obs_dim as i64])
            .permute([1, 0, 2, 3]);
        let actions = on_device(Tensor::from_slice(&batch.actions))
            .view([b, t, n])
            .permute([1, 0, 2]);
        let onehot = actions.narrow(0, 0, t - 1).one_hot(a).to_kind(Kind::Float);
        let last = Tensor::cat(
            &[
                Tensor::zeros([1, b, n, a], (Kind::Float, self.device)),
                onehot,
            ],
            0,
        );
        let ids = Tensor::eye(n, (Kind::Float, self.device))
            .view([1, 1, n, n])
            .expand([t, b, n, n], false);
        Tensor::cat(&[obs, last, ids], 3).permute([1, 0, 2, 3])
    }

    /// Q values for all actions at every slot, `[B, T, N, A]`, from inputs `[B, T, N, in]`.
    /// `fused` projects the inputs of all T steps through W_ih in one matmul and loops only over
    /// `h · W_hh` with a six-op cell (what libtorch's CPU `at::gru` does too, with ~14 ops a
    /// step); otherwise it calls libtorch's GRU once per step, as pymarl's GRUCell agent does.
    pub fn forward_seq(&self, inputs: &Tensor, fused: bool) -> Tensor {
        let (b, t, n, d) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        let na = self.shape.n_actions as i64;
        if fused {
            return self.forward_live(inputs, &LiveRows::all(t, b * n));
        }
        let x = inputs.permute([0, 2, 1, 3]).reshape([b * n, t, d]);
        let x = self.fc1.forward(&x).relu();
        let mut h = nn::GRUState(self.zero_hidden(b * n));
        let mut outs = Vec::with_capacity(t as usize);
        for step in 0..t {
            h = self.gru.step(&x.select(1, step), &h);
            outs.push(h.0.select(0, 0));
        }
        self.fc2
            .forward(&Tensor::stack(&outs, 1))
            .reshape([b, n, t, na])
            .permute([0, 2, 1, 3])
    }

    /// The fused forward computing only the `live` rows of each step (see
    /// [`LiveRows`]): `[B, T, N, A]`, 0 where a row is not live.
    pub fn forward_live(&self, inputs: &Tensor, live: &LiveRows) -> Tensor {
        self.fused().forward_live(inputs, live)
    }

    /// Shallow copies of what the fused forward reads (the same tensors, not copies of them).
    pub fn fused(&self) -> FusedAgent {
        FusedAgent {
            fc1: shallow_linear(&self.fc1),
            gru_w: self.gru_w.shallow_clone(),
            fc2: shallow_linear(&self.fc2),
            hidden: self.hidden,
            n_actions: self.shape.n_actions as i64,
            device: self.device,
        }
    }

    /// One GRU step (see [`GruWeights::cell`]).
    fn cell(&self, gi: &Tensor, h: &Tensor) -> Tensor {
        self.gru_w.cell(gi, h)
    }

    /// One step for `rows` agent-rows: inputs `[rows, in]`, hidden `[1, rows, H]`;
    /// returns (Q `[rows, A]`, new hidden).
    pub fn step(&self, inputs: &Tensor, hidden: &Tensor) -> (Tensor, Tensor) {
        let x = self.fc1.forward(inputs).relu();
        let w = &self.gru_w;
        let h = self.cell(&x.linear(&w.w_ih, Some(&w.b_ih)), &hidden.select(0, 0));
        let q = self.fc2.forward(&h);
        (q, h.unsqueeze(0))
    }

    /// Writes one step's inputs for all agents into `out` (`N * input_dim`).
    pub fn write_step_inputs(
        &self,
        obs: &[f32],
        last_actions: &[Option<usize>],
        out: &mut Vec<f32>,
    ) {
        let s = &self.shape;
        out.clear();
        for agent in 0..s.n_agents {
            out.extend_from_slice(&obs[agent * s.obs_dim..(agent + 1) * s.obs_dim]);
            let start = out.len();
            out.resize(start + s.n_actions + s.n_agents, 0.0);
            if let Some(a) = last_actions[agent] {
                out[start + a] = 1.0;
            }
            out[start + s.n_actions + agent] = 1.0;
        }
    }
}

/// The first `rows` rows of `h` (all of it when it has no more): a step's live rows are a
/// prefix of the previous step's.
fn live_prefix(h: &Tensor, rows: i64) -> Tensor {
    if rows < h.size()[0] {
        h.narrow(0, 0, rows)
    } else {
        h.shallow_clone()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use iie_framework::episode::Episode;

    pub(crate) fn shape() -> EpisodeShape {
        EpisodeShape {
            n_agents: 2,
            obs_dim: 3,
            state_dim: 4,
            n_actions: 3,
            max_len: 6,
        }
    }

    pub(crate) fn episode(len: usize, seed: f32) -> Episode {
        let s = shape();
        let obs = |t: usize| -> Vec<f32> {
            (0..6)
                .map(|i| ((i as f32 + seed) * 0.37 + t as f32 * 0.11).sin())
                .collect()
        };
        let state = |t: usize| -> Vec<f32> {
            (0..4)
                .map(|i| ((i as f32 - seed) * 0.5 + t as f32 * 0.2).cos())
                .collect()
        };
        let avail = vec![true; 6];
        let mut e = Episode::new(s, &obs(0), &state(0), &avail);
        for t in 0..len {
            let acts = [t % 3, (t + seed as usize) % 3];
            e.push(
                &acts,
                1.0 + t as f32 * 0.1,
                t + 1 == len,
                false,
                &obs(t + 1),
                &state(t + 1),
                &avail,
            );
        }
        e
    }

    #[test]
    fn fused_and_per_step_gru_agree_and_match_incremental_stepping() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 8);
        let (e1, e2) = (episode(5, 0.0), episode(3, 1.0));
        let batch = EpisodeBatch::from_episodes(&[&e1, &e2]);
        let inputs = agent.batch_inputs(&batch);
        assert_eq!(inputs.size(), vec![2, 6, 2, 3 + 3 + 2]);
        let fused = agent.forward_seq(&inputs, true);
        let stepped = agent.forward_seq(&inputs, false);
        assert_eq!(fused.size(), vec![2, 6, 2, 3]);
        let diff = (&fused - &stepped).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "fused vs per-step differ by {diff}");
        // And libtorch's whole-sequence GRU agrees with the hand-written cell.
        let x = agent
            .fc1
            .forward(&inputs.permute([0, 2, 1, 3]).reshape([4, 6, -1]))
            .relu();
        let (out, _) = agent.gru.seq_init(&x, &nn::GRUState(agent.zero_hidden(4)));
        let at_gru = agent
            .fc2
            .forward(&out)
            .view([2, 2, 6, 3])
            .permute([0, 2, 1, 3]);
        let diff = (&fused - &at_gru).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "hand-written GRU vs at::gru differ by {diff}");

        // The hand-written backward gives autograd's gradients for every parameter.
        let weights = Tensor::randn(fused.size(), (Kind::Float, Device::Cpu));
        let grads = |train: bool| -> Vec<(String, Tensor)> {
            for (_, mut p) in vs.variables() {
                p.zero_grad();
            }
            if train {
                let (q, tape) = agent.forward_train(&inputs);
                (q * &weights).sum(Kind::Float).backward();
                tape.backward();
            } else {
                (agent.forward_seq(&inputs, false) * &weights)
                    .sum(Kind::Float)
                    .backward();
            }
            let mut v: Vec<_> = vs
                .variables()
                .into_iter()
                .map(|(k, p)| (k, p.grad().copy()))
                .collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let (manual, auto) = (grads(true), grads(false));
        assert_eq!(manual.len(), 8);
        for ((name, m), (_, a)) in manual.iter().zip(&auto) {
            let scale = a.abs().max().double_value(&[]).max(1e-3);
            let d = (m - a).abs().max().double_value(&[]) / scale;
            assert!(
                d < 1e-4,
                "{name}: hand-written grad differs by {d} (relative)"
            );
        }

        // Acting step by step on episode 1 reproduces the training-time Qs.
        let mut h = agent.zero_hidden(2);
        let mut last = vec![None, None];
        let mut buf = Vec::new();
        for t in 0..=e1.len() {
            agent.write_step_inputs(e1.obs_at(t), &last, &mut buf);
            let (q, nh) = agent.step(&Tensor::from_slice(&buf).view([2, -1]), &h);
            h = nh;
            let want = fused.get(0).get(t as i64);
            let d = (q - want).abs().max().double_value(&[]);
            assert!(d < 1e-5, "step {t} differs by {d}");
            if t < e1.len() {
                last = e1.actions_at(t).iter().map(|&a| Some(a as usize)).collect();
            }
        }
    }
}
