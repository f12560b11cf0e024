//! The prompt generator P(s0): an MLP trunk on s0 (hidden {64, 32}) with categorical heads
//! conditioned as Algorithm 1 samples them: I from s0, T from (s0, I), R from (s0, I, T), the
//! conditions fed as one-hots. Trained by cross-entropy on segment prompts (teacher forcing).

use iie_framework::iie::{
    sample_prompt_below, Prompt, PromptSpace, Segment, INFLUENCE_LEVELS, RETURN_LEVELS,
};
use rand::RngCore;
use std::path::Path;

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::iie::config::PromptGeneratorConfig;
use crate::optim::{load_network, save_network, Optimizer, Params, Rule};
use crate::tensors::to_vec;

pub struct PromptGenerator {
    pub config: PromptGeneratorConfig,
    pub space: PromptSpace,
    state_dim: usize,
    vs: nn::VarStore,
    opt: Optimizer,
    trunk: nn::Sequential,
    influence_head: nn::Linear,
    timestep_head: nn::Linear,
    return_head: nn::Linear,
}

impl std::fmt::Debug for PromptGenerator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PromptGenerator")
            .field("config", &self.config)
            .field("space", &self.space)
            .finish_non_exhaustive()
    }
}

/// The three heads' logits: `[B, 11]`, `[B, E_max + 1]`, `[B, 21]`.
#[derive(Debug)]
pub struct PromptLogits {
    pub influence: Tensor,
    pub timestep: Tensor,
    pub ret: Tensor,
}

impl PromptGenerator {
    pub fn new(
        state_dim: usize,
        space: PromptSpace,
        config: PromptGeneratorConfig,
        device: Device,
    ) -> Result<Self, String> {
        if config.hidden.is_empty() || config.hidden.contains(&0) {
            return Err(format!(
                "prompt generator hidden sizes must be non-empty and positive, got {:?}",
                config.hidden
            ));
        }
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let mut trunk = nn::seq();
        let mut width = state_dim as i64;
        for (i, &h) in config.hidden.iter().enumerate() {
            trunk = trunk
                .add(crate::init::linear(
                    &root / format!("trunk{i}"),
                    width,
                    h as i64,
                ))
                .add_fn(|x| x.relu());
            width = h as i64;
        }
        let (ni, nt, nr) = (
            INFLUENCE_LEVELS as i64,
            space.timestep_classes() as i64,
            RETURN_LEVELS as i64,
        );
        let influence_head = crate::init::linear(&root / "influence", width, ni);
        let timestep_head = crate::init::linear(&root / "timestep", width + ni, nt);
        let return_head = crate::init::linear(&root / "return", width + ni + nt, nr);
        let opt = Optimizer::new(&vs, Params::InCreationOrder, Rule::ADAM, config.lr);
        Ok(Self {
            config,
            space,
            state_dim,
            vs,
            opt,
            trunk,
            influence_head,
            timestep_head,
            return_head,
        })
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// Logits of all heads, conditioned on the given I and T (`[B]` int64 each).
    pub fn forward(&self, s0: &Tensor, influence: &Tensor, timestep: &Tensor) -> PromptLogits {
        let h = self.trunk.forward(s0);
        let i1 = influence
            .one_hot(INFLUENCE_LEVELS as i64)
            .to_kind(Kind::Float);
        let t1 = timestep
            .one_hot(self.space.timestep_classes() as i64)
            .to_kind(Kind::Float);
        PromptLogits {
            influence: self.influence_head.forward(&h),
            timestep: self.timestep_head.forward(&Tensor::cat(&[&h, &i1], -1)),
            ret: self.return_head.forward(&Tensor::cat(&[&h, &i1, &t1], -1)),
        }
    }

    /// Prompt levels as `[B]` int64 labels: I, T, R.
    fn labels<'a>(&self, prompts: impl Iterator<Item = &'a Prompt>) -> (Tensor, Tensor, Tensor) {
        let dev = self.device();
        let (mut i, mut t, mut r) = (Vec::new(), Vec::new(), Vec::new());
        for p in prompts {
            i.push(p.influence.min(INFLUENCE_LEVELS - 1) as i64);
            t.push(p.timestep_to_go.min(self.space.max_timestep) as i64);
            r.push(p.return_to_go.min(RETURN_LEVELS - 1) as i64);
        }
        let long = |v: &[i64]| Tensor::from_slice(v).to_device(dev);
        (long(&i), long(&t), long(&r))
    }

    /// Summed cross-entropy of the three heads at `states` (`[B, state_dim]`) against
    /// `segments`' prompts (means over the batch).
    pub fn loss_at(&self, states: &Tensor, segments: &[&Segment]) -> Tensor {
        self.loss_for(states, segments.iter().map(|g| &g.prompt))
    }

    /// [`loss_at`](Self::loss_at) against given prompts: `-log P(I, T, R | state)` (mean).
    pub fn loss_for<'a>(
        &self,
        states: &Tensor,
        prompts: impl Iterator<Item = &'a Prompt>,
    ) -> Tensor {
        let (i, t, r) = self.labels(prompts);
        let l = self.forward(states, &i, &t);
        l.influence.cross_entropy_for_logits(&i)
            + l.timestep.cross_entropy_for_logits(&t)
            + l.ret.cross_entropy_for_logits(&r)
    }

    /// Summed cross-entropy at the segments' initial states (P(s0), Algorithm 1).
    pub fn loss(&self, segments: &[&Segment]) -> Tensor {
        let mut s0 = Vec::with_capacity(segments.len() * self.state_dim);
        for g in segments {
            s0.extend_from_slice(g.episode.state_at(0));
        }
        let s0 = Tensor::from_slice(&s0)
            .view([segments.len() as i64, self.state_dim as i64])
            .to_device(self.device());
        self.loss_at(&s0, segments)
    }

    /// One Adam step; returns the loss before the step.
    pub fn train_step(&mut self, segments: &[&Segment]) -> f64 {
        if segments.is_empty() {
            return 0.0;
        }
        let loss = self.loss(segments);
        self.opt.backward_step(&loss, None);
        f64::try_from(&loss).unwrap_or(f64::NAN)
    }

    /// One Adam step of the heads at `states` (a classifier C(P | s) of other states than
    /// s0, e.g. CVAE-GAN's on segment end states); the loss before the step.
    pub fn train_step_at(&mut self, states: &Tensor, segments: &[&Segment]) -> f64 {
        if segments.is_empty() {
            return 0.0;
        }
        let loss = self.loss_at(states, segments);
        self.opt.backward_step(&loss, None);
        f64::try_from(&loss).unwrap_or(f64::NAN)
    }

    /// Writes weights (`<name>.ot`) and Adam state (`<name>_opt.ot`) into `dir`.
    pub fn save(&self, dir: &Path, name: &str) -> crate::error::Result<()> {
        save_network(&self.vs, &self.opt, dir, name)
    }

    /// Restores what [`save`](Self::save) wrote.
    pub fn load(&mut self, dir: &Path, name: &str) -> crate::error::Result<()> {
        load_network(&mut self.vs, &mut self.opt, dir, name)
    }

    /// Algorithm 1 on one initial state: I, then T given I, then R given (I, T), each tilted by
    /// kappa.
    pub fn sample(&self, s0: &[f32], rng: &mut dyn RngCore) -> Prompt {
        self.sample_below(s0, self.space.max_timestep, rng)
    }

    /// [`sample`](Self::sample) with T drawn from `0..=timestep_high` only (Algorithm 1's
    /// `T_max`; the tilt spans that range).
    pub fn sample_below(&self, s0: &[f32], timestep_high: usize, rng: &mut dyn RngCore) -> Prompt {
        tch::no_grad(|| {
            let dev = self.device();
            let s = Tensor::from_slice(s0).to_device(dev).view([1, -1]);
            let h = self.trunk.forward(&s);
            let i_logits = to_vec(&self.influence_head.forward(&h));
            let onehot = |v: usize, k: usize| {
                Tensor::from_slice(&[v as i64])
                    .to_device(dev)
                    .one_hot(k as i64)
                    .to_kind(Kind::Float)
            };
            let nt = self.space.timestep_classes();
            sample_prompt_below(
                &i_logits,
                |i| {
                    let x = Tensor::cat(&[&h, &onehot(i, INFLUENCE_LEVELS)], -1);
                    to_vec(&self.timestep_head.forward(&x))
                },
                |i, t| {
                    let x = Tensor::cat(&[&h, &onehot(i, INFLUENCE_LEVELS), &onehot(t, nt)], -1);
                    to_vec(&self.return_head.forward(&x))
                },
                self.config.kappa,
                timestep_high,
                rng,
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::episode::{Episode, EpisodeShape};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Segments from two initial states whose lengths lie in 4..=12 (E_max = 60).
    fn segments() -> Vec<Segment> {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 2,
            n_actions: 2,
            max_len: 60,
        };
        (0..64)
            .map(|i| Segment {
                episode: Episode::new(shape, &[0.0], &[(i % 2) as f32, 1.0], &[true, true]),
                prompt: Prompt {
                    timestep_to_go: 4 + i % 9,
                    return_to_go: i % 3,
                    influence: 8 + i % 3,
                },
                end_influence: 1.0,
            })
            .collect()
    }

    fn mean_sampled_t(g: &PromptGenerator, rng: &mut ChaCha8Rng) -> f64 {
        let n = 400;
        let sum: usize = (0..n)
            .map(|i| g.sample(&[(i % 2) as f32, 1.0], rng).timestep_to_go)
            .sum();
        sum as f64 / n as f64
    }

    /// Why imagined prefixes were ~54 of 60 steps: near-uniform logits plus the kappa = 10
    /// tilt put T at about E_max - E_max / kappa. Training on the segments pulls the sampled
    /// T down towards their lengths; after 300 Adam steps the never-seen long classes are
    /// still few nats down, and the tilt (up to +10 nats) keeps a tail there (mean ~26 with
    /// segments of 4..=12), so the generator needs many more steps than the GPT.
    #[test]
    fn sampled_timestep_follows_segment_lengths_once_trained() {
        let space = PromptSpace {
            max_timestep: 60,
            return_low: 0.0,
            return_high: 20.0,
        };
        let mut g = crate::seeding::with_torch_seed(1, || {
            PromptGenerator::new(2, space, PromptGeneratorConfig::default(), Device::Cpu)
        })
        .expect("generator");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let untrained = mean_sampled_t(&g, &mut rng);
        assert!(untrained > 45.0, "untrained mean T {untrained}");
        let segs = segments();
        let refs: Vec<&Segment> = segs.iter().collect();
        let before = g.train_step(&refs);
        for _ in 0..300 {
            g.train_step(&refs);
        }
        assert!(g.train_step(&refs) < before * 0.6, "loss falls");
        let trained = mean_sampled_t(&g, &mut rng);
        assert!(
            trained < untrained - 20.0 && trained > 8.0,
            "trained mean T {trained}, untrained {untrained} (segments 4..=12)"
        );
    }
}
