//! Decentralised action selection with the shared agent network: epsilon-greedy among available
//! actions while training (or, for PPO's actor, a draw from the softmax of its outputs over
//! the available actions), greedy for evaluation.

use iie_framework::lockstep::BatchPolicy;
use iie_framework::runner::{sample_available, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::agent::RnnAgent;
use crate::config::EpsilonSchedule;
use crate::host_agent::HostAgent;

/// How a training step picks actions from the network's outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Exploration {
    /// Q values: a uniformly random available action with probability epsilon, else greedy.
    #[default]
    EpsilonGreedy,
    /// Logits (PPO's actor): sample from their softmax over the available actions.
    Softmax,
}

#[derive(Debug)]
pub struct QPolicy {
    pub agent: RnnAgent,
    /// Host copy of `agent`'s weights that acting runs on; rebuilt when it may be stale.
    host: Option<HostAgent>,
    /// The recurrent state, `[N, hidden]` row-major.
    hidden: Vec<f32>,
    last_actions: Vec<Option<usize>>,
    pub rng: ChaCha8Rng,
    pub schedule: EpsilonSchedule,
    pub exploration: Exploration,
    /// Env steps so far; sets epsilon.
    pub t_env: u64,
    input: Vec<f32>,
    qs: Vec<f32>,
}

impl QPolicy {
    pub fn new(agent: RnnAgent, schedule: EpsilonSchedule, seed: u64) -> Self {
        let n = agent.shape.n_agents;
        let hidden = vec![0.0; n * agent.hidden as usize];
        Self {
            agent,
            host: None,
            hidden,
            last_actions: vec![None; n],
            rng: ChaCha8Rng::seed_from_u64(seed),
            schedule,
            exploration: Exploration::EpsilonGreedy,
            t_env: 0,
            input: Vec::new(),
            qs: Vec::new(),
        }
    }

    pub fn epsilon(&self) -> f64 {
        self.epsilon_at(self.t_env)
    }

    /// Epsilon at `t_env`; NaN when the policy samples from a softmax (it has none).
    pub fn epsilon_at(&self, t_env: u64) -> f64 {
        match self.exploration {
            Exploration::EpsilonGreedy => self.schedule.at(t_env),
            Exploration::Softmax => f64::NAN,
        }
    }

    /// Drops the host copy of the weights: the next step copies them again. The learner calls
    /// it after every change to the agent network (an update, a load).
    pub fn invalidate_weights(&mut self) {
        self.host = None;
    }

    /// Advances the recurrent state by one observation, as `act` would, and returns the Qs
    /// `[N * A]` for that step.
    fn advance(&mut self, obs: &[f32]) -> &[f32] {
        self.agent
            .write_step_inputs(obs, &self.last_actions, &mut self.input);
        if self.host.is_none() {
            self.host = HostAgent::of(&self.agent);
        }
        let s = self.agent.shape;
        self.qs.resize(s.n_agents * s.n_actions, 0.0);
        if let Some(host) = self.host.as_mut() {
            host.step(&self.input, &mut self.hidden, &mut self.qs);
        }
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

    /// The recurrent state, `[N, hidden]` row-major.
    pub fn hidden(&self) -> &[f32] {
        &self.hidden
    }
}

impl Policy for QPolicy {
    fn begin_episode(&mut self, n_agents: usize) {
        self.hidden = vec![0.0; n_agents * self.agent.hidden as usize];
        self.last_actions = vec![None; n_agents];
        // Weights only change between episodes; a fresh copy per episode is ~35k floats.
        self.host = None;
    }

    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]) {
        self.act_batch(obs, avail, &[true], explore, actions);
    }
}

impl BatchPolicy for QPolicy {
    fn begin_episodes(&mut self, n_envs: usize, n_agents: usize) {
        Policy::begin_episode(self, n_envs * n_agents);
    }

    fn act_batch(
        &mut self,
        obs: &[f32],
        avail: &[bool],
        active: &[bool],
        explore: bool,
        actions: &mut [usize],
    ) {
        let s = self.agent.shape;
        let (n, na, od, hd) = (
            s.n_agents,
            s.n_actions,
            s.obs_dim,
            self.agent.hidden as usize,
        );
        let eps = if explore { self.epsilon() } else { 0.0 };
        if self.host.is_none() {
            self.host = HostAgent::of(&self.agent);
        }
        self.qs.resize(n * na, 0.0);
        for e in (0..active.len()).filter(|&e| active[e]) {
            let last = &mut self.last_actions[e * n..(e + 1) * n];
            self.agent
                .write_step_inputs(&obs[e * n * od..(e + 1) * n * od], last, &mut self.input);
            if let Some(host) = self.host.as_mut() {
                host.step(
                    &self.input,
                    &mut self.hidden[e * n * hd..(e + 1) * n * hd],
                    &mut self.qs,
                );
            }
            for agent in 0..n {
                let row = e * n + agent;
                let mask = &avail[row * na..(row + 1) * na];
                let out = &self.qs[agent * na..(agent + 1) * na];
                actions[row] = match self.exploration {
                    Exploration::Softmax if explore => {
                        crate::ppo::sample::sample_masked(out, mask, self.rng.random::<f64>())
                    }
                    Exploration::Softmax => greedy(out, mask),
                    Exploration::EpsilonGreedy => {
                        if explore && self.rng.random::<f64>() < eps {
                            sample_available(mask, &mut self.rng)
                        } else {
                            greedy(out, mask)
                        }
                    }
                };
                last[agent] = Some(actions[row]);
            }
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
        let played = p.hidden().to_vec();
        p.begin_episode(2);
        p.warm(&obs, &taken);
        let d = p
            .hidden()
            .iter()
            .zip(&played)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(d < 1e-6);
    }

    #[test]
    fn a_batch_of_envs_acts_like_each_env_alone() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 8);
        let mut p = QPolicy::new(agent, EpsilonSchedule::default(), 3);
        let obs: Vec<f32> = (0..12).map(|i| (i as f32 * 0.7).cos()).collect();
        let avail = [true; 12];
        let mut alone = Vec::new();
        for e in 0..2 {
            p.begin_episode(2);
            let mut acts = [0; 2];
            for _ in 0..3 {
                p.act(&obs[e * 6..(e + 1) * 6], &avail[..6], false, &mut acts);
            }
            alone.push((acts, p.hidden().to_vec()));
        }
        p.begin_episodes(2, 2);
        let mut acts = [9; 4];
        for _ in 0..3 {
            p.act_batch(&obs, &avail, &[true, true], false, &mut acts);
        }
        assert_eq!(acts[..2], alone[0].0);
        assert_eq!(acts[2..], alone[1].0);
        assert_eq!(p.hidden()[..16], alone[0].1[..]);
        assert_eq!(p.hidden()[16..], alone[1].1[..]);
        // an inactive env's rows stay as they were
        let before = p.hidden()[16..].to_vec();
        acts[2..].copy_from_slice(&[7, 7]);
        p.act_batch(&obs, &avail, &[true, false], false, &mut acts);
        assert_eq!(acts[2..], [7, 7]);
        assert_eq!(p.hidden()[16..], before[..]);
    }
}
