//! From a replay batch to IIE segments: influence of every real transition (through the
//! learner's mixer), then the framework's segment selection. With the QMIX learner:
//! `batch_influence(&learner.agent_qs(&batch), &learner.mixer, &batch)`.

use iie_framework::episode::{Episode, EpisodeBatch};
use iie_framework::iie::{build_segments, InfluenceScale, PromptSpace, Segment, SegmentConfig};
use rand::Rng;
use tch::{Kind, Tensor};

use crate::iie::influence::{influence, JointQ};

/// Raw influence per episode of the batch, `out[e][t]` for every real transition `t` of
/// episode `e` (padding dropped). `q_all` is `[B, T, N, A]` for the batch's `max_t` slots.
pub fn batch_influence(q_all: &Tensor, mixer: &dyn JointQ, batch: &EpisodeBatch) -> Vec<Vec<f32>> {
    let s = batch.shape;
    let (b, t, n, a) = (
        batch.batch_size as i64,
        batch.max_t as i64,
        s.n_agents as i64,
        s.n_actions as i64,
    );
    let dev = q_all.device();
    let actions = Tensor::from_slice(&batch.actions)
        .view([b, t, n])
        .to_device(dev);
    let avail = Tensor::from_slice(&batch.avail)
        .view([b, t, n, a])
        .to_device(dev);
    let states = Tensor::from_slice(&batch.state)
        .view([b, t, s.state_dim as i64])
        .to_device(dev);
    let values = influence(mixer, &q_all.detach(), &actions, &avail, &states)
        .to_kind(Kind::Float)
        .to_device(tch::Device::Cpu)
        .contiguous()
        .view([-1]);
    let mut flat = vec![0f32; values.numel()];
    values.copy_data(&mut flat, values.numel());
    (0..batch.batch_size)
        .map(|e| {
            let row = &flat[e * batch.max_t..(e + 1) * batch.max_t];
            let filled = &batch.filled[e * batch.max_t..(e + 1) * batch.max_t];
            row.iter()
                .zip(filled)
                .take_while(|(_, &f)| f > 0.5)
                .map(|(&v, _)| v)
                .collect()
        })
        .collect()
}

/// Influence of `episodes`, the scale updated with it, and the selected segments.
pub fn segments_from_episodes<R: Rng + ?Sized>(
    episodes: &[&Episode],
    q_all: &Tensor,
    mixer: &dyn JointQ,
    scale: &mut InfluenceScale,
    space: &PromptSpace,
    config: &SegmentConfig,
    rng: &mut R,
) -> Vec<Segment> {
    if episodes.is_empty() {
        return Vec::new();
    }
    let batch = EpisodeBatch::from_episodes(episodes);
    let infl = batch_influence(q_all, mixer, &batch);
    for v in &infl {
        scale.observe(v);
    }
    let refs: Vec<&[f32]> = infl.iter().map(Vec::as_slice).collect();
    build_segments(episodes, &refs, scale, space, config, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::episode::EpisodeShape;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    struct Sum;
    impl JointQ for Sum {
        fn mix(&self, qs: &Tensor, _states: &Tensor) -> Tensor {
            qs.sum_dim_intlist(-1, false, Kind::Float)
        }
    }

    fn episode(len: usize) -> Episode {
        let shape = EpisodeShape {
            n_agents: 2,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
            max_len: 6,
        };
        let all = [true; 4];
        let mut e = Episode::new(shape, &[0.0, 0.0], &[0.0], &all);
        for t in 0..len {
            e.push(
                &[1, 0],
                1.0,
                t + 1 == len,
                false,
                &[0.0, 0.0],
                &[t as f32],
                &all,
            );
        }
        e
    }

    #[test]
    fn influence_per_real_transition_and_segments_at_the_peak() {
        let (long, short) = (episode(4), episode(2));
        let batch = EpisodeBatch::from_episodes(&[&long, &short]);
        // Q of action 1 for agent 0 grows with t; agent 1 indifferent. Chosen: agent 0 -> 1.
        let mut q = vec![0f32; 2 * 5 * 2 * 2];
        for e in 0..2 {
            for t in 0..5 {
                q[((e * 5 + t) * 2) * 2 + 1] = t as f32 * 2.0;
            }
        }
        let q = Tensor::from_slice(&q).view([2, 5, 2, 2]);
        let infl = batch_influence(&q, &Sum, &batch);
        // agent 0: q(1) - mean(q(0), q(1)) = t
        assert_eq!(infl, vec![vec![0.0, 1.0, 2.0, 3.0], vec![0.0, 1.0]]);
        let mut scale = InfluenceScale::default();
        let space = PromptSpace {
            max_timestep: 5,
            return_low: 0.0,
            return_high: 20.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let segs = segments_from_episodes(
            &[&long, &short],
            &q,
            &Sum,
            &mut scale,
            &space,
            &SegmentConfig { k: 1, lambda: 0.0 },
            &mut rng,
        );
        assert_eq!(segs.len(), 1);
        assert_eq!(segs[0].prompt.timestep_to_go, 3);
        assert_eq!(segs[0].prompt.influence, 10);
        assert_eq!(segs[0].prompt.return_to_go, 3);
        assert_eq!(scale.running_max(), 3.0);
    }
}
