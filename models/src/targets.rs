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
/// `G_t = lambda*gamma*G_{t+1} + mask_t * (r_t + (1-lambda)*gamma*(1-term_t)*Q'(t+1))`, except
/// that each episode starts from its own last slot `L` (its filled transitions), with
/// `G_L = Q'(L) * (1 - terminated)`, where pymarl starts every row at the batch's last slot.
/// The two agree for an episode that terminates or fills the batch; an episode truncated
/// before the batch's longest (a PettingZoo env's truncation) bootstraps from `Q'(L)` instead
/// of from a padded slot's value. Targets past `L` are 0 (the loss masks them).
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
        let len = filled_len(mask, row, t);
        let ended: f32 = terminated[row..row + len].iter().sum();
        let mut g = target_q[row + len] * (1.0 - ended.min(1.0));
        for s in (0..len).rev() {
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

/// `terminated` `[B, T]` with every episode's last filled transition marked terminal: for
/// `truncation = "terminal"`, where an episode cut at its step limit bootstraps from 0. Every
/// stored episode ends terminated or truncated, so its last transition is where it ended.
pub fn truncation_as_terminal(terminated: &[f32], mask: &[f32], b: usize, t: usize) -> Vec<f32> {
    let mut out = terminated.to_vec();
    for i in 0..b {
        let row = i * t;
        if let Some(last) = filled_len(mask, row, t).checked_sub(1) {
            out[row + last] = 1.0;
        }
    }
    out
}

/// The filled transitions of the row starting at `row`: one past its last filled slot.
fn filled_len(mask: &[f32], row: usize, t: usize) -> usize {
    (0..t - 1)
        .rev()
        .find(|&s| mask[row + s] > 0.0)
        .map_or(0, |s| s + 1)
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

    #[test]
    fn an_episode_truncated_before_the_longest_bootstraps_from_its_own_last_slot() {
        // Row 0: two transitions, truncated (not terminal), padded to T = 4; row 1 fills it.
        // Row 0's G2 = Q'(2) = 30, whatever the padded slot 3 holds (99).
        let (gamma, lambda) = (0.5, 0.5);
        let y = td_lambda(
            &[1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0],
            &[0.0; 8],
            &[1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0],
            &[10.0, 20.0, 30.0, 99.0, 10.0, 20.0, 30.0, 40.0],
            2,
            4,
            gamma,
            lambda,
        );
        // G1 = 0.25*30 + (1 + 0.25*30) = 16; G0 = 0.25*16 + (1 + 0.25*20) = 10.
        assert_eq!(&y[..3], &[10.0, 16.0, 0.0]);
        // Row 1 as pymarl: G3 = 40; G2 = 0.25*40 + 1 + 0.25*40 = 21; G1 = 0.25*21 + 1 +
        // 0.25*30 = 13.75; G0 = 0.25*13.75 + 1 + 0.25*20 = 9.4375.
        assert_eq!(&y[3..], &[9.4375, 13.75, 21.0]);
    }

    #[test]
    fn truncation_as_terminal_stops_the_bootstrap_at_each_episodes_own_end() {
        // Row 0: two transitions, truncated, padded to T = 4; row 1: three, truncated; row 2:
        // one, terminated. Only each row's last filled transition becomes terminal.
        let mask = [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let term = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let cut = truncation_as_terminal(&term, &mask, 3, 4);
        assert_eq!(
            cut,
            vec![0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        );
        // Row 0 under TD(lambda) now ends at G1 = r1 = 1 (no Q'(2) = 30 bootstrap), and
        // G0 = 0.25*1 + (1 + 0.25*20) = 6.25; bootstrapping gave 16 and 10 above.
        let rewards = [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let q = [
            10.0, 20.0, 30.0, 99.0, 10.0, 20.0, 30.0, 40.0, 10.0, 20.0, 30.0, 40.0,
        ];
        let y = td_lambda(&rewards, &cut, &mask, &q, 3, 4, 0.5, 0.5);
        assert_eq!(&y[..2], &[6.25, 1.0]);
        assert_eq!(y[5], 1.0);
        assert_eq!(y[6], 1.0, "a terminated episode is unchanged");
        let y = one_step(&rewards, &cut, &q, 3, 4, 0.5);
        assert_eq!(&y[..2], &[11.0, 1.0]);
    }
}
