//! TD targets on plain arrays (pymarl's formulas), so they are easy to check by hand.
//!
//! Arrays are `[B, T]` row-major. `target_q[b, t]` is the target network's Q_tot at slot `t`
//! (all `T` slots); `rewards`, `terminated`, `mask` are read for transitions `t < T - 1`.
//! The result is `[B, T - 1]`.

/// `y_t = r_t + gamma * (1 - terminated_t) * Q'(t + 1)`.
pub fn one_step(
    rewards: &[f32],
    terminated: &[f32],
    target_q: &[f32],
    b: usize,
    t: usize,
    gamma: f32,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(b * (t - 1));
    for i in 0..b {
        for s in 0..t - 1 {
            let k = i * t + s;
            out.push(rewards[k] + gamma * (1.0 - terminated[k]) * target_q[k + 1]);
        }
    }
    out
}

/// TD(lambda) returns as in pymarl's `build_td_lambda_targets`:
/// `G_t = lambda*gamma*G_{t+1} + mask_t * (r_t + (1-lambda)*gamma*(1-term_t)*Q'(t+1))`, with
/// `G_{T-1} = Q'(T-1) * (1 - any terminated)`.
pub fn td_lambda(
    rewards: &[f32],
    terminated: &[f32],
    mask: &[f32],
    target_q: &[f32],
    b: usize,
    t: usize,
    gamma: f32,
    lambda: f32,
) -> Vec<f32> {
    let mut out = vec![0.0; b * (t - 1)];
    for i in 0..b {
        let row = i * t;
        let ended: f32 = terminated[row..row + t - 1].iter().sum();
        let mut g = target_q[row + t - 1] * (1.0 - ended.min(1.0));
        for s in (0..t - 1).rev() {
            let k = row + s;
            g = lambda * gamma * g
                + mask[k]
                    * (rewards[k]
                        + (1.0 - lambda) * gamma * target_q[k + 1] * (1.0 - terminated[k]));
            out[i * (t - 1) + s] = g;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    // One episode of 2 transitions (terminates on the second), padded to T = 4 slots.
    const R: [f32; 4] = [1.0, 2.0, 0.0, 0.0];
    const TERM: [f32; 4] = [0.0, 1.0, 0.0, 0.0];
    const MASK: [f32; 4] = [1.0, 1.0, 0.0, 0.0];
    const Q: [f32; 4] = [10.0, 20.0, 30.0, 40.0];

    #[test]
    fn one_step_bootstraps_only_before_termination() {
        let y = one_step(&R, &TERM, &Q, 1, 4, 0.5);
        // y0 = 1 + 0.5 * 20 = 11; y1 = 2 (terminal); y2 = 0 + 0.5 * 40 = 20 (padding, masked later)
        assert_eq!(y, vec![11.0, 2.0, 20.0]);
    }

    #[test]
    fn td_lambda_matches_hand_computation() {
        let (g, l) = (0.5, 0.5);
        let y = td_lambda(&R, &TERM, &MASK, &Q, 1, 4, g, l);
        // G3 = 0 (episode terminated); G2 = 0.25*0 + 0 = 0
        // G1 = 0.25*0 + 1*(2 + 0.25*30*0) = 2
        // G0 = 0.25*2 + 1*(1 + 0.25*20*1) = 0.5 + 6 = 6.5
        assert_eq!(y, vec![6.5, 2.0, 0.0]);
        // lambda = 0 gives the one-step target on filled steps.
        let y0 = td_lambda(&R, &TERM, &MASK, &Q, 1, 4, g, 0.0);
        let y1 = one_step(&R, &TERM, &Q, 1, 4, g);
        assert_eq!(&y0[..2], &y1[..2]);
    }

    #[test]
    fn truncated_episode_bootstraps_from_last_slot() {
        // Two transitions, neither terminal, T = 3: G2 = Q'(2) = 30.
        let y = td_lambda(
            &[1.0, 1.0, 0.0],
            &[0.0; 3],
            &[1.0, 1.0, 0.0],
            &[10.0, 20.0, 30.0],
            1,
            3,
            1.0,
            1.0,
        );
        assert_eq!(y, vec![32.0, 31.0]);
    }
}
