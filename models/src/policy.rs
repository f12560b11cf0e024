//! Decentralised action selection with the shared agent network: epsilon-greedy among available
//! actions while training, greedy for evaluation.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Tensor};

use iie_framework::runner::{sample_available, Policy};

use crate::agent::RnnAgent;
use crate::config::EpsilonSchedule;

#[derive(Debug)]
pub struct QPolicy {
    pub agent: RnnAgent,
    hidden: Tensor,
    last_actions: Vec<Option<usize>>,
    pub rng: ChaCha8Rng,
    pub schedule: EpsilonSchedule,
    /// Env steps so far; sets epsilon.
    pub t_env: u64,
    input: Vec<f32>,
    qs: Vec<f32>,
}

impl QPolicy {
    pub fn new(agent: RnnAgent, schedule: EpsilonSchedule, seed: u64) -> Self {
        let n = agent.shape.n_agents;
        let hidden = agent.zero_hidden(n as i64);
        Self {
            agent,
            hidden,
            last_actions: vec![None; n],
            rng: ChaCha8Rng::seed_from_u64(seed),
            schedule,
            t_env: 0,
            input: Vec::new(),
            qs: Vec::new(),
        }
    }

    pub fn epsilon(&self) -> f64 {
        self.schedule.at(self.t_env)
    }

    /// Advances the recurrent state by one observation, as `act` would, and returns the Qs
    /// `[N * A]` for that step.
    fn advance(&mut self, obs: &[f32]) -> &[f32] {
        let n = self.agent.shape.n_agents as i64;
        self.agent
            .write_step_inputs(obs, &self.last_actions, &mut self.input);
        let device = self.agent.device();
        let (q, h) = tch::no_grad(|| {
            let x = Tensor::from_slice(&self.input).view([n, -1]);
            // to_device is a dispatched op even when it does nothing; skip it on the CPU.
            let x = if device == Device::Cpu {
                x
            } else {
                x.to_device(device)
            };
            self.agent.step(&x, &self.hidden)
        });
        self.hidden = h;
        let q = if device == Device::Cpu {
            q
        } else {
            q.to_device(Device::Cpu)
        };
        // fc2's output is contiguous [N, A]: copy it out without a reshape.
        let numel = q.numel();
        self.qs.resize(numel, 0.0);
        q.copy_data(&mut self.qs, numel);
        &self.qs
    }

    /// Feeds a known history (obs `[T, N, obs_dim]`, actions `[T, N]`) through the network so the
    /// hidden state is as if the policy had played it; the next `act` continues from there.
    pub fn warm(&mut self, obs: &[f32], actions: &[u32]) {
        let s = self.agent.shape;
        let steps = actions.len() / s.n_agents;
        for t in 0..steps {
            let o = &obs[t * s.n_agents * s.obs_dim..(t + 1) * s.n_agents * s.obs_dim];
            self.advance(o);
            for (agent, last) in self.last_actions.iter_mut().enumerate() {
                *last = Some(actions[t * s.n_agents + agent] as usize);
            }
        }
    }

    /// The recurrent state `[1, N, hidden]` (for IIE's bookkeeping).
    pub fn hidden(&self) -> &Tensor {
        &self.hidden
    }
}

impl Policy for QPolicy {
    fn begin_episode(&mut self, n_agents: usize) {
        self.hidden = self.agent.zero_hidden(n_agents as i64);
        self.last_actions = vec![None; n_agents];
    }

    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]) {
        let na = self.agent.shape.n_actions;
        let eps = if explore { self.epsilon() } else { 0.0 };
        self.advance(obs);
        for (agent, slot) in actions.iter_mut().enumerate() {
            let mask = &avail[agent * na..(agent + 1) * na];
            let random = explore && self.rng.random::<f64>() < eps;
            *slot = if random {
                sample_available(mask, &mut self.rng)
            } else {
                greedy(&self.qs[agent * na..(agent + 1) * na], mask)
            };
            self.last_actions[agent] = Some(*slot);
        }
    }
}

/// The best available action; ties go to the lowest index.
pub fn greedy(qs: &[f32], mask: &[bool]) -> usize {
    let mut best = None;
    for (a, (&q, &ok)) in qs.iter().zip(mask).enumerate() {
        if ok && best.is_none_or(|(_, bq)| q > bq) {
            best = Some((a, q));
        }
    }
    best.map_or(0, |(a, _)| a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::tests::shape;
    use tch::nn;

    #[test]
    fn greedy_skips_unavailable_and_random_stays_available() {
        assert_eq!(greedy(&[5.0, 1.0, 3.0], &[false, true, true]), 2);
        tch::manual_seed(0);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 8);
        let mut p = QPolicy::new(agent, EpsilonSchedule::default(), 3);
        p.begin_episode(2);
        let avail = [false, true, false, false, false, true];
        let mut acts = [0; 2];
        for _ in 0..200 {
            p.act(&[0.1; 6], &avail, true, &mut acts);
            assert_eq!(
                acts,
                [1, 2],
                "epsilon 1.0 must still pick only available actions"
            );
        }
        // Greedy: same history gives the same action regardless of rng.
        p.begin_episode(2);
        p.act(&[0.1; 6], &[true; 6], false, &mut acts);
        let first = acts;
        p.begin_episode(2);
        p.act(&[0.1; 6], &[true; 6], false, &mut acts);
        assert_eq!(first, acts);
    }

    #[test]
    fn warm_reproduces_the_hidden_state_of_acting() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 8);
        let mut p = QPolicy::new(agent, EpsilonSchedule::default(), 3);
        p.begin_episode(2);
        let obs: Vec<f32> = (0..18).map(|i| (i as f32 * 0.3).sin()).collect();
        let mut acts = [0; 2];
        let mut taken = Vec::new();
        for t in 0..3 {
            p.act(&obs[t * 6..(t + 1) * 6], &[true; 6], true, &mut acts);
            taken.extend(acts.iter().map(|&a| a as u32));
        }
        let played = p.hidden().copy();
        p.begin_episode(2);
        p.warm(&obs, &taken);
        let d = (p.hidden() - played).abs().max().double_value(&[]);
        assert!(d < 1e-6);
    }
}
