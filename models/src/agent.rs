//! The recurrent agent network shared by all agents: Linear -> ReLU -> GRU -> Linear.
//! Input per agent and step: observation, one-hot last action, one-hot agent id.

use tch::nn::{self, Module, RNN};
use tch::{Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

/// Parameters live under the given VarStore path (`fc1`, `gru`, `fc2`).
#[derive(Debug)]
pub struct RnnAgent {
    fc1: nn::Linear,
    gru: nn::GRU,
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
        Self {
            fc1: crate::init::linear(&path / "fc1", Self::input_dim(&shape), hidden),
            gru: crate::init::gru(&path / "gru", hidden, hidden),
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
    pub fn zero_hidden(&self, rows: i64) -> Tensor {
        Tensor::zeros([1, rows, self.hidden], (Kind::Float, self.device))
    }

    /// Agent inputs for every slot of a batch: `[B, T, N, input_dim]`.
    pub fn batch_inputs(&self, batch: &EpisodeBatch) -> Tensor {
        let s = &self.shape;
        let (b, t, n, a) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            s.n_agents as i64,
            s.n_actions as i64,
        );
        let obs = Tensor::from_slice(&batch.obs)
            .view([b, t, n, s.obs_dim as i64])
            .to_device(self.device);
        let actions = Tensor::from_slice(&batch.actions)
            .view([b, t, n])
            .to_device(self.device);
        let onehot = actions.one_hot(a).to_kind(Kind::Float);
        let last = Tensor::cat(
            &[
                Tensor::zeros([b, 1, n, a], (Kind::Float, self.device)),
                onehot.narrow(1, 0, t - 1),
            ],
            1,
        );
        let ids = Tensor::eye(n, (Kind::Float, self.device))
            .view([1, 1, n, n])
            .expand([b, t, n, n], false);
        Tensor::cat(&[obs, last, ids], 3)
    }

    /// Q values for all actions at every slot, `[B, T, N, A]`, from inputs `[B, T, N, in]`.
    /// `fused` runs the GRU over the whole sequence in one op; otherwise one call per step.
    pub fn forward_seq(&self, inputs: &Tensor, fused: bool) -> Tensor {
        let (b, t, n, d) = inputs.size4().expect("agent inputs are [B, T, N, in]");
        let x = inputs.permute([0, 2, 1, 3]).reshape([b * n, t, d]);
        let x = self.fc1.forward(&x).relu();
        let h0 = self.zero_hidden(b * n);
        let out = if fused {
            self.gru.seq_init(&x, &nn::GRUState(h0)).0
        } else {
            let mut h = nn::GRUState(h0);
            let mut outs = Vec::with_capacity(t as usize);
            for step in 0..t {
                h = self.gru.step(&x.select(1, step), &h);
                outs.push(h.0.select(0, 0));
            }
            Tensor::stack(&outs, 1)
        };
        self.fc2
            .forward(&out)
            .reshape([b, n, t, self.shape.n_actions as i64])
            .permute([0, 2, 1, 3])
    }

    /// One step for `rows` agent-rows: inputs `[rows, in]`, hidden `[1, rows, H]`;
    /// returns (Q `[rows, A]`, new hidden).
    pub fn step(&self, inputs: &Tensor, hidden: &Tensor) -> (Tensor, Tensor) {
        let x = self.fc1.forward(inputs).relu();
        let h = self.gru.step(&x, &nn::GRUState(hidden.shallow_clone())).0;
        let q = self.fc2.forward(&h.select(0, 0));
        (q, h)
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
