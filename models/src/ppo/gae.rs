//! Generalised advantage estimation (Schulman et al. 2016) over a padded episode batch.
//!
//! A terminated episode's last transition bootstraps from 0; a truncated one (the episode
//! limit, `terminated = 0` on its last filled transition) bootstraps from the value of the
//! state it ended in, which the batch holds in the slot after it. The recursion never
//! crosses an episode's end.

/// Advantages and returns (`advantages + values`), each `[B, T-1, N]`, from rewards,
/// terminated and filled flags `[B, T]` and per-agent values `[B, T, N]` (denormalised;
/// slot `t + 1` of a filled transition `t` is the state it led to). Unfilled slots get 0.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    terminated: &[f32],
    filled: &[f32],
    values: &[f32],
    (b, t, n): (usize, usize, usize),
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let steps = t.saturating_sub(1);
    let mut adv = vec![0.0f32; b * steps * n];
    let mut ret = vec![0.0f32; b * steps * n];
    for i in 0..b {
        for a in 0..n {
            let v = |s: usize| f64::from(values[(i * t + s) * n + a]);
            let mut running = 0.0f64;
            for s in (0..steps).rev() {
                let k = i * t + s;
                if filled[k] == 0.0 {
                    running = 0.0;
                    continue;
                }
                let done = terminated[k] != 0.0;
                let next_v = if done { 0.0 } else { v(s + 1) };
                let delta = f64::from(rewards[k]) + gamma * next_v - v(s);
                // Carry the next step's estimate only within the episode.
                let carries = !done && s + 1 < steps && filled[k + 1] != 0.0;
                running = delta
                    + if carries {
                        gamma * lambda * running
                    } else {
                        0.0
                    };
                let o = (i * steps + s) * n + a;
                adv[o] = running as f32;
                ret[o] = (running + v(s)) as f32;
            }
        }
    }
    (adv, ret)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((f64::from(*x) - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn terminated_episode_bootstraps_from_zero() {
        // One episode of 2 transitions (3 slots), one agent, terminated on the second.
        // gamma 0.9, lambda 0.5; values 1, 2, 7 (the 7 must be ignored).
        let (adv, ret) = gae(
            &[1.0, 2.0, 0.0],
            &[0.0, 1.0, 0.0],
            &[1.0, 1.0, 0.0],
            &[1.0, 2.0, 7.0],
            (1, 3, 1),
            0.9,
            0.5,
        );
        // delta1 = 2 + 0 - 2 = 0; A1 = 0
        // delta0 = 1 + 0.9*2 - 1 = 1.8; A0 = 1.8 + 0.45*0 = 1.8
        close(&adv, &[1.8, 0.0]);
        close(&ret, &[2.8, 2.0]);
    }

    #[test]
    fn truncated_episode_bootstraps_from_the_last_state() {
        let (adv, ret) = gae(
            &[1.0, 2.0, 0.0],
            &[0.0, 0.0, 0.0],
            &[1.0, 1.0, 0.0],
            &[1.0, 2.0, 7.0],
            (1, 3, 1),
            0.9,
            0.5,
        );
        // delta1 = 2 + 0.9*7 - 2 = 6.3; A1 = 6.3
        // delta0 = 1.8; A0 = 1.8 + 0.45*6.3 = 4.635
        close(&adv, &[4.635, 6.3]);
        close(&ret, &[5.635, 8.3]);
    }

    #[test]
    fn padding_agents_and_episodes_stay_apart() {
        // Two episodes, T = 3, two agents. Episode 0 has one transition (terminated), its
        // slot 2 is padding; episode 1 has two (truncated). gamma 1, lambda 1.
        let rewards = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0];
        let terminated = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let filled = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0];
        // [B, T, N]: agent 1's values are agent 0's + 1.
        let values = [0.5, 1.5, 9.0, 9.0, 9.0, 9.0, 0.0, 1.0, 1.0, 2.0, 3.0, 4.0];
        let (adv, ret) = gae(&rewards, &terminated, &filled, &values, (2, 3, 2), 1.0, 1.0);
        // e0: A = 1 - 0.5 = 0.5 (agent 0), 1 - 1.5 = -0.5 (agent 1); padding 0.
        // e1 agent 0: d1 = 1 + 3 - 1 = 3, d0 = 1 + 1 - 0 = 2, A0 = 5.
        // e1 agent 1: d1 = 1 + 4 - 2 = 3, d0 = 1 + 2 - 1 = 2, A0 = 5.
        close(&adv, &[0.5, -0.5, 0.0, 0.0, 5.0, 5.0, 3.0, 3.0]);
        close(&ret, &[1.0, 1.0, 0.0, 0.0, 5.0, 6.0, 4.0, 5.0]);
    }
}
