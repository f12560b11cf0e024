//! Segments as padded tensors for one whole-sequence pass of the imagination model.
//!
//! Per step t the model reads the tokens `[s_t, o_t^1..o_t^n, P_t, u_t^1..u_t^n, r_t]`. Rewards
//! are in prompt level units (`PromptSpace::to_level_units`), P_t = `[T_t / E_max, R_t / 20,
//! I / 10]` with `T_t = T - t` and `R_t = R - (rewards so far)`, exactly as imagination
//! produces them.

use iie_framework::iie::{segment_prompt_features, PromptAblation, PromptSpace, Segment};
use tch::{Device, Kind, Tensor};

/// `B` segments padded to `L` steps (the longest segment's transitions).
#[derive(Debug)]
pub struct SegmentBatch {
    pub batch: i64,
    pub steps: i64,
    /// `[B, L, S]`: s_t
    pub states: Tensor,
    /// `[B, L, S]`: s_{t+1}
    pub next_states: Tensor,
    /// `[B, L, N, O]`
    pub obs: Tensor,
    /// `[B, L, N, A]`, 1.0 where available
    pub avail: Tensor,
    /// `[B, L, 3]`
    pub prompts: Tensor,
    /// `[B, L, N]` int64
    pub actions: Tensor,
    /// `[B, L, 1]`, level units
    pub rewards: Tensor,
    /// `[B, L]`, 1.0 on real steps
    pub mask: Tensor,
    /// `[B, L]` int64, the within-episode timestep (clamped to E_max)
    pub timesteps: Tensor,
}

impl SegmentBatch {
    /// Pads the segments. Empty segments contribute only masked padding.
    pub fn new(
        segments: &[&Segment],
        space: &PromptSpace,
        ablation: &PromptAblation,
        device: Device,
    ) -> Self {
        assert!(!segments.is_empty(), "a segment batch needs a segment");
        let shape = segments[0].episode.shape;
        let (n, o, s, a) = (
            shape.n_agents,
            shape.obs_dim,
            shape.state_dim,
            shape.n_actions,
        );
        let b = segments.len();
        let l = segments
            .iter()
            .map(|g| g.episode.len())
            .max()
            .unwrap_or(0)
            .max(1);
        let mut states = vec![0f32; b * l * s];
        let mut next_states = vec![0f32; b * l * s];
        let mut obs = vec![0f32; b * l * n * o];
        let mut avail = vec![0f32; b * l * n * a];
        let mut prompts = vec![0f32; b * l * 3];
        let mut actions = vec![0i64; b * l * n];
        let mut rewards = vec![0f32; b * l];
        let mut mask = vec![0f32; b * l];
        let mut timesteps = vec![0i64; b * l];
        for (i, g) in segments.iter().enumerate() {
            let e = &g.episode;
            let len = e.len();
            let feats = segment_prompt_features(&g.prompt, &e.rewards, space, ablation);
            for t in 0..len {
                let row = i * l + t;
                states[row * s..(row + 1) * s].copy_from_slice(e.state_at(t));
                next_states[row * s..(row + 1) * s].copy_from_slice(e.state_at(t + 1));
                obs[row * n * o..(row + 1) * n * o].copy_from_slice(e.obs_at(t));
                avail[row * n * a..(row + 1) * n * a]
                    .copy_from_slice(&e.avail[t * n * a..(t + 1) * n * a]);
                prompts[row * 3..(row + 1) * 3].copy_from_slice(&feats[t]);
                for (dst, &u) in actions[row * n..(row + 1) * n]
                    .iter_mut()
                    .zip(e.actions_at(t))
                {
                    *dst = i64::from(u);
                }
                rewards[row] = space.to_level_units(e.rewards[t]);
                mask[row] = 1.0;
                timesteps[row] = t.min(space.max_timestep) as i64;
            }
        }
        let (b, l, n, o, s, a) = (b as i64, l as i64, n as i64, o as i64, s as i64, a as i64);
        let f = |v: &[f32], dims: &[i64]| Tensor::from_slice(v).view(dims).to_device(device);
        Self {
            batch: b,
            steps: l,
            states: f(&states, &[b, l, s]),
            next_states: f(&next_states, &[b, l, s]),
            obs: f(&obs, &[b, l, n, o]),
            avail: f(&avail, &[b, l, n, a]),
            prompts: f(&prompts, &[b, l, 3]),
            actions: Tensor::from_slice(&actions)
                .view([b, l, n])
                .to_device(device),
            rewards: f(&rewards, &[b, l, 1]),
            mask: f(&mask, &[b, l]),
            timesteps: Tensor::from_slice(&timesteps)
                .view([b, l])
                .to_kind(Kind::Int64)
                .to_device(device),
        }
    }
}
