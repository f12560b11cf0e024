//! The GC-policy's training data: hindsight goals. Every stored segment is a real trajectory
//! from s0 that reached its end state, so each of its steps is a demonstration of reaching that
//! state, labelled with the end state's prompt as it stands at that step (the framework's
//! [`segment_prompt_features`], the same features the walk's `PromptCursor` gives).

use rand::{Rng, RngCore};

use iie_framework::iie::{
    segment_prompt_features, DemoStore, InfluenceScale, Prompt, PromptAblation, PromptSpace,
    Segment,
};

/// A training batch: `len` transitions of `shape`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    pub len: usize,
    /// `[len, state_dim]`
    pub states: Vec<f32>,
    /// The goal prompt's features at each transition.
    pub goals: Vec<[f32; 3]>,
    /// `[len, n_agents]`
    pub actions: Vec<i64>,
    /// `[len, n_agents, n_actions]`, 1 where available.
    pub avail: Vec<f32>,
}

/// `batch` transitions drawn uniformly over the store's segments' steps, each labelled with
/// its segment's end-state prompt at that step (influence levelled against the store now).
/// `None`: the store has no transitions.
pub fn sample_transitions(
    store: &DemoStore,
    scale: &InfluenceScale,
    space: &PromptSpace,
    ablation: &PromptAblation,
    batch: usize,
    rng: &mut dyn RngCore,
) -> Option<Transitions> {
    let segments = store.segments();
    let ends: Vec<usize> = segments
        .iter()
        .scan(0, |total, s| {
            *total += s.episode.len();
            Some(*total)
        })
        .collect();
    let total = *ends.last()?;
    if total == 0 {
        return None;
    }
    let shape = segments[0].episode.shape;
    let (n, a) = (shape.n_agents, shape.n_actions);
    let mut out = Transitions {
        len: batch,
        states: Vec::with_capacity(batch * shape.state_dim),
        goals: Vec::with_capacity(batch),
        actions: Vec::with_capacity(batch * n),
        avail: Vec::with_capacity(batch * n * a),
    };
    for _ in 0..batch {
        let u = rng.random_range(0..total);
        let i = ends.partition_point(|&end| end <= u);
        let seg: &Segment = &segments[i];
        let t = u - (ends[i] - seg.episode.len());
        let e = &seg.episode;
        let prompt = Prompt {
            influence: store.influence_level(seg.end_influence, scale),
            ..seg.prompt
        };
        let features = segment_prompt_features(&prompt, &e.rewards[..=t], space, ablation);
        out.goals.push(features[t]);
        out.states.extend_from_slice(e.state_at(t));
        out.actions
            .extend(e.actions_at(t).iter().map(|&u| i64::from(u)));
        out.avail
            .extend_from_slice(&e.avail[t * n * a..(t + 1) * n * a]);
    }
    Some(out)
}
