//! Autoregressive imagination: from s0, a prompt and an optional prepended demonstration,
//! generate actions (agent by agent), the reward, the next state and, through the observation
//! model, the next observations and masks, until the timestep-to-go reaches 0.

use iie_framework::episode::Episode;
use iie_framework::iie::{sample_categorical, Prompt, PromptCursor, Segment};
use rand::RngCore;
use tch::{Kind, Tensor};

use crate::iie::config::ActionChoice;
use crate::iie::gpt::KvCache;
use crate::iie::imagination::ImaginationModel;

/// An imagined prefix and the prompt features the model saw at each step.
#[derive(Debug, Clone, PartialEq)]
pub struct ImaginedRollout {
    /// Starts at (obs0, s0, avail0); every transition is marked imagined.
    pub episode: Episode,
    /// `[T_t / E_max, R_t / 20, I / 10]` per imagined step.
    pub prompts: Vec<[f32; 3]>,
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    let t = t.to_kind(Kind::Float).contiguous().reshape([-1]);
    let mut out = vec![0f32; t.numel()];
    t.copy_data(&mut out, t.numel());
    out
}

impl ImaginationModel {
    /// Imagines `prompt.timestep_to_go` steps (at most `max_len - 2`, so `reset_to` can
    /// continue below the episode limit). `demo` is ignored when the ablation disables it.
    pub fn imagine(
        &self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        prompt: &Prompt,
        demo: Option<&Segment>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        tch::no_grad(|| self.imagine_inner(s0, obs0, avail0, prompt, demo, rng))
    }

    fn imagine_inner(
        &self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        prompt: &Prompt,
        demo: Option<&Segment>,
        rng: &mut dyn RngCore,
    ) -> ImaginedRollout {
        let shape = self.shape;
        let (n, na) = (shape.n_agents, shape.n_actions);
        let dev = self.device();
        let mut cache = KvCache::default();
        if let Some(x) = demo
            .filter(|_| self.ablation.demonstration)
            .and_then(|d| self.segment_tokens(d))
        {
            let _ = self.gpt().forward_cached(&x, &mut cache);
        }
        let mut limited = *prompt;
        limited.timestep_to_go = limited
            .timestep_to_go
            .min(self.space.max_timestep)
            .min(shape.max_len.saturating_sub(2));
        let mut cursor = PromptCursor::new(&limited);
        let mut episode = Episode::new(shape, obs0, s0, avail0);
        let mut prompts = Vec::with_capacity(limited.timestep_to_go);
        let mut state = Tensor::from_slice(s0).to_device(dev);
        let mut obs = Tensor::from_slice(obs0).to_device(dev);
        let mut avail = avail0.to_vec();
        let mut actions = vec![0usize; n];
        while !cursor.finished() {
            let t = cursor.steps.min(self.space.max_timestep) as i64;
            let feats = cursor.features(&self.space, &self.ablation);
            prompts.push(feats);
            let p = Tensor::from_slice(&feats).to_device(dev);
            let x = self.head_tokens(&state, &obs, &p, t);
            let mut h = self.gpt().forward_cached(&x, &mut cache).select(1, -1);
            for (agent, slot) in actions.iter_mut().enumerate() {
                let logits = to_vec(&self.action_logits(&h));
                let mask = &avail[agent * na..(agent + 1) * na];
                *slot = self.choose(&logits, mask, rng);
                let tok = self.single_action_token(*slot, agent, t);
                h = self.gpt().forward_cached(&tok, &mut cache).select(1, -1);
            }
            let reward_units = to_vec(&self.reward_of(&h))[0];
            let tok = self.single_reward_token(reward_units, t);
            h = self.gpt().forward_cached(&tok, &mut cache).select(1, -1);
            state = self.next_state_of(&h).reshape([-1]);
            let (next_obs, avail_logits) = self.observe(&state.reshape([1, -1]));
            obs = next_obs.reshape([-1]);
            let logits = to_vec(&avail_logits);
            for agent in 0..n {
                let row = &logits[agent * na..(agent + 1) * na];
                let mask = &mut avail[agent * na..(agent + 1) * na];
                for (m, &l) in mask.iter_mut().zip(row) {
                    *m = l > 0.0;
                }
                if !mask.iter().any(|&m| m) {
                    let best = row
                        .iter()
                        .enumerate()
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |b, (i, &l)| if l > b.1 { (i, l) } else { b },
                        )
                        .0;
                    mask[best] = true;
                }
            }
            episode.push(
                &actions,
                self.space.from_level_units(reward_units),
                false,
                true,
                &to_vec(&obs),
                &to_vec(&state),
                &avail,
            );
            cursor.advance(reward_units);
        }
        ImaginedRollout { episode, prompts }
    }

    /// An action among `mask`'s; any action if the mask allows none.
    fn choose(&self, logits: &[f32], mask: &[bool], rng: &mut dyn RngCore) -> usize {
        let any = mask.iter().any(|&m| m);
        let masked: Vec<f32> = logits
            .iter()
            .zip(mask)
            .map(|(&l, &m)| if m || !any { l } else { f32::NEG_INFINITY })
            .collect();
        match self.config.action_choice {
            ActionChoice::Sample => sample_categorical(&masked, rng),
            ActionChoice::Greedy => {
                masked
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f32::NEG_INFINITY),
                        |b, (i, &l)| if l > b.1 { (i, l) } else { b },
                    )
                    .0
            }
        }
    }
}
