//! Segment selection: split episodes into K segments that all start at the episode's initial
//! state and end at high-influence states, with a probability floor for every state.
//!
//! Reading of the paper ("split ... into K segments, starting from the initial state ... and
//! ending at the states with top-K high-influence levels ... all state-action pairs of the
//! sampled batch assigned a minimum probability lambda / N"): over the N candidate end states
//! of the batch, the end-state distribution is the mixture
//! `p(i) = lambda / N + (1 - lambda) * [i in top-K] / K`,
//! and K distinct ends are drawn from it without replacement. `lambda = 0` gives exactly the
//! top-K; `lambda = 1` gives K uniform ends. A candidate end is any state `s_t` with `t >= 1`
//! that has an action (`1 <= t < len`): the segment is then `s_0 .. s_t` with `t` transitions,
//! and its influence is that of `(s_t, u_t)`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::episode::Episode;
use crate::iie::influence::InfluenceScale;
use crate::iie::prompt::{Prompt, PromptSpace};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// Segments per batch (K).
    pub k: usize,
    /// Weight of the uniform floor (lambda in [0, 1]).
    pub lambda: f64,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self { k: 8, lambda: 0.1 }
    }
}

/// A trajectory from an initial state to a selected end state, with the prompt describing it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// `s_0 .. s_T`: `prompt.timestep_to_go` transitions.
    pub episode: Episode,
    pub prompt: Prompt,
    /// The raw influence of the end state (before discretisation).
    pub end_influence: f32,
}

/// The first `t` transitions of `e` (states `0..=t`).
pub fn truncate_episode(e: &Episode, t: usize) -> Episode {
    let s = e.shape;
    let t = t.min(e.len());
    let mut out = e.clone();
    out.obs.truncate((t + 1) * s.n_agents * s.obs_dim);
    out.state.truncate((t + 1) * s.state_dim);
    out.avail.truncate((t + 1) * s.n_agents * s.n_actions);
    out.actions.truncate(t * s.n_agents);
    out.rewards.truncate(t);
    out.terminated.truncate(t);
    out.imagined.truncate(t);
    if t < e.len() {
        out.won = false;
    }
    out
}

/// The mixture distribution over `scores` (one per candidate): `lambda / N` for everyone plus
/// `(1 - lambda) / K` for each of the top K (ties broken by lower index). Sums to 1.
pub fn selection_probabilities(scores: &[f32], k: usize, lambda: f64) -> Vec<f64> {
    let n = scores.len();
    if n == 0 {
        return Vec::new();
    }
    let lambda = lambda.clamp(0.0, 1.0);
    let k = k.clamp(1, n);
    let mut order: Vec<usize> = (0..n).collect();
    // NaN sorts last: it is never "high influence".
    order.sort_by(|&a, &b| {
        let (x, y) = (scores[a], scores[b]);
        y.partial_cmp(&x)
            .unwrap_or_else(|| x.is_nan().cmp(&y.is_nan()))
            .then(a.cmp(&b))
    });
    let mut p = vec![lambda / n as f64; n];
    for &i in &order[..k] {
        p[i] += (1.0 - lambda) / k as f64;
    }
    p
}

/// Draws `min(k, N)` distinct segment ends from the batch. `influences[e][t]` is the raw
/// influence of `(s_t, u_t)` in episode `e` (length = that episode's `len()`). Returns
/// `(episode, t)` pairs.
pub fn select_segment_ends<R: Rng + ?Sized>(
    influences: &[&[f32]],
    config: &SegmentConfig,
    rng: &mut R,
) -> Vec<(usize, usize)> {
    let candidates: Vec<(usize, usize)> = influences
        .iter()
        .enumerate()
        .flat_map(|(e, v)| (1..v.len()).map(move |t| (e, t)))
        .collect();
    let scores: Vec<f32> = candidates.iter().map(|&(e, t)| influences[e][t]).collect();
    let mut p = selection_probabilities(&scores, config.k, config.lambda);
    let draws = config.k.min(candidates.len());
    let mut chosen = Vec::with_capacity(draws);
    for _ in 0..draws {
        let total: f64 = p.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut x = rng.random::<f64>() * total;
        let mut pick = p.iter().rposition(|&w| w > 0.0).unwrap_or(0);
        for (i, &w) in p.iter().enumerate() {
            if w > 0.0 && x < w {
                pick = i;
                break;
            }
            x -= w;
        }
        p[pick] = 0.0;
        chosen.push(candidates[pick]);
    }
    chosen
}

/// Selects ends and cuts the segments with their prompts: T = t, R = level of the return of
/// the first t rewards, I = influence level of the end state.
pub fn build_segments<R: Rng + ?Sized>(
    episodes: &[&Episode],
    influences: &[&[f32]],
    scale: &InfluenceScale,
    space: &PromptSpace,
    config: &SegmentConfig,
    rng: &mut R,
) -> Vec<Segment> {
    assert_eq!(
        episodes.len(),
        influences.len(),
        "one influence vector per episode"
    );
    select_segment_ends(influences, config, rng)
        .into_iter()
        .map(|(e, t)| {
            let ep = episodes[e];
            let raw = influences[e][t];
            let ret: f32 = ep.rewards[..t].iter().sum();
            Segment {
                episode: truncate_episode(ep, t),
                prompt: Prompt {
                    timestep_to_go: t.min(space.max_timestep),
                    return_to_go: space.return_level(ret),
                    influence: scale.level(raw),
                },
                end_influence: raw,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::EpisodeShape;
    use crate::iie::influence::InfluenceNorm;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn episode(len: usize) -> Episode {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
            max_len: 20,
        };
        let mut e = Episode::new(shape, &[0.0], &[0.0], &[true, true]);
        for t in 1..=len {
            e.push(
                &[1],
                2.0,
                t == len,
                false,
                &[t as f32],
                &[t as f32],
                &[true, true],
            );
        }
        e
    }

    #[test]
    fn probabilities_have_the_floor_and_sum_to_one() {
        let scores = [0.1, 5.0, 0.2, 3.0, f32::NAN, 0.0];
        let p = selection_probabilities(&scores, 2, 0.3);
        let floor = 0.3 / 6.0;
        assert!(p.iter().all(|&x| x >= floor - 1e-12));
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((p[1] - (floor + 0.35)).abs() < 1e-12);
        assert!((p[3] - (floor + 0.35)).abs() < 1e-12);
        assert!((p[4] - floor).abs() < 1e-12, "NaN is never top-K");
    }

    #[test]
    fn lambda_zero_selects_exactly_the_top_k() {
        let a = [0.0, 1.0, 9.0, 2.0];
        let b = [0.0, 8.0, 0.5];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let config = SegmentConfig { k: 2, lambda: 0.0 };
        let mut ends = select_segment_ends(&[&a, &b], &config, &mut rng);
        ends.sort();
        assert_eq!(ends, vec![(0, 2), (1, 1)]);
    }

    #[test]
    fn floor_lets_every_state_be_picked() {
        // 10 candidates, K = 1, lambda = 0.5: each non-top state has p = 0.05.
        let scores: Vec<f32> = (0..11).map(|i| i as f32).collect();
        let config = SegmentConfig { k: 1, lambda: 0.5 };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut counts = [0usize; 11];
        for _ in 0..4000 {
            for (_, t) in select_segment_ends(&[&scores], &config, &mut rng) {
                counts[t] += 1;
            }
        }
        assert_eq!(counts[0], 0, "t = 0 would be an empty segment");
        let top = counts[10] as f64 / 4000.0;
        assert!((top - 0.55).abs() < 0.03, "top share {top}");
        for &c in &counts[1..10] {
            let share = c as f64 / 4000.0;
            assert!((share - 0.05).abs() < 0.02, "floor share {share}");
        }
    }

    #[test]
    fn segments_start_at_s0_and_carry_prompts() {
        let e = episode(5);
        let infl = [0.0, 1.0, 4.0, 2.0, 0.5];
        let mut scale = InfluenceScale::new(InfluenceNorm::RunningMax);
        scale.observe(&infl);
        let space = PromptSpace {
            max_timestep: 10,
            return_low: 0.0,
            return_high: 20.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let segs = build_segments(
            &[&e],
            &[&infl],
            &scale,
            &space,
            &SegmentConfig { k: 2, lambda: 0.0 },
            &mut rng,
        );
        let mut segs: Vec<_> = segs.into_iter().map(|s| (s.prompt, s.episode)).collect();
        segs.sort_by_key(|(p, _)| p.timestep_to_go);
        let (p, ep) = &segs[0];
        assert_eq!(
            *p,
            Prompt {
                timestep_to_go: 2,
                return_to_go: 4,
                influence: 10
            }
        );
        assert_eq!(ep.len(), 2);
        assert_eq!(ep.state, vec![0.0, 1.0, 2.0]);
        assert!(!ep.won && !ep.terminated.iter().any(|&t| t));
        assert_eq!(
            segs[1].0,
            Prompt {
                timestep_to_go: 3,
                return_to_go: 6,
                influence: 5
            }
        );
    }
}
