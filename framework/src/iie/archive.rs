//! The GC-policy's goal archive (the paper's "first-in-first-out buffer that stores states with
//! the top-128 influence value"): at most `capacity` segment end states, the ones of highest
//! raw influence seen so far, kept in arrival order. A candidate enters when the archive has
//! room or its influence is at least the lowest held; it then evicts the oldest of the lowest
//! (the FIFO tie-break, so a newer state replaces an equally influential stale one).

use serde::{Deserialize, Serialize};

use crate::iie::prompt::Prompt;

/// One archived goal: the state, the prompt of the real trajectory that reached it (its T and
/// R; its influence level is recomputed from `influence` when it is used, as for the store's
/// segments), and the raw influence it was ranked by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArchivedGoal {
    pub state: Vec<f32>,
    pub prompt: Prompt,
    pub influence: f32,
    /// Insertion number (0 for the first goal ever admitted).
    pub born: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalArchive {
    capacity: usize,
    /// Oldest first.
    goals: Vec<ArchivedGoal>,
    admitted: u64,
}

impl GoalArchive {
    /// An archive of at most `capacity` goals (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            goals: Vec::new(),
            admitted: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.goals.len()
    }

    pub fn is_empty(&self) -> bool {
        self.goals.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The goals, oldest first.
    pub fn goals(&self) -> &[ArchivedGoal] {
        &self.goals
    }

    /// Offers a state; true when it was admitted. A non-finite influence or state is never
    /// admitted (it cannot be ranked, or walked towards).
    pub fn offer(&mut self, state: &[f32], prompt: Prompt, influence: f32) -> bool {
        if !influence.is_finite() || state.iter().any(|v| !v.is_finite()) {
            return false;
        }
        if self.goals.len() >= self.capacity {
            // The first minimum is the oldest of the lowest.
            let Some((i, lowest)) = self
                .goals
                .iter()
                .enumerate()
                .min_by(|(_, a), (_, b)| a.influence.total_cmp(&b.influence))
                .map(|(i, g)| (i, g.influence))
            else {
                return false;
            };
            if influence < lowest {
                return false;
            }
            self.goals.remove(i);
        }
        self.goals.push(ArchivedGoal {
            state: state.to_vec(),
            prompt,
            influence,
            born: self.admitted,
        });
        self.admitted += 1;
        true
    }

    /// Indices of the goals a walk of at most `max_steps` steps can reach (`1 <= T <= max`).
    pub fn reachable(&self, max_steps: usize) -> Vec<usize> {
        (0..self.goals.len())
            .filter(|&i| (1..=max_steps).contains(&self.goals[i].prompt.timestep_to_go))
            .collect()
    }

    /// Whether a decoded archive keeps its invariants and holds `state_dim`-feature states.
    pub fn check(&self, state_dim: usize) -> Result<(), String> {
        if self.capacity == 0 || self.goals.len() > self.capacity {
            return Err(format!(
                "{} goals for capacity {}",
                self.goals.len(),
                self.capacity
            ));
        }
        for (i, g) in self.goals.iter().enumerate() {
            if g.state.len() != state_dim {
                return Err(format!(
                    "goal {i} has {} state features, the env {state_dim}",
                    g.state.len()
                ));
            }
            if !g.influence.is_finite() || g.state.iter().any(|v| !v.is_finite()) {
                return Err(format!("goal {i} has a non-finite state or influence"));
            }
            if g.born >= self.admitted || (i > 0 && g.born <= self.goals[i - 1].born) {
                return Err(format!("goal {i} is out of arrival order"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prompt(t: usize) -> Prompt {
        Prompt {
            timestep_to_go: t,
            return_to_go: 0,
            influence: 0,
        }
    }

    #[test]
    fn keeps_the_top_influences_in_arrival_order() {
        let mut a = GoalArchive::new(128);
        // 300 states with influences in a scrambled order (7 is coprime to 300).
        let influence = |i: usize| ((i * 7) % 300) as f32;
        for i in 0..300 {
            a.offer(&[i as f32], prompt(1), influence(i));
        }
        assert_eq!(a.len(), 128);
        let mut kept: Vec<f32> = a.goals().iter().map(|g| g.influence).collect();
        assert!(
            a.goals().windows(2).all(|w| w[0].born < w[1].born),
            "arrival order"
        );
        let arrival: Vec<f32> = a.goals().iter().map(|g| g.state[0]).collect();
        assert!(arrival.windows(2).all(|w| w[0] < w[1]), "{arrival:?}");
        kept.sort_by(f32::total_cmp);
        let top: Vec<f32> = (172..300).map(|v| v as f32).collect();
        assert_eq!(kept, top, "exactly the 128 highest");
        assert!(a.check(1).is_ok());
    }

    #[test]
    fn ties_evict_the_oldest_and_lower_or_non_finite_ones_are_refused() {
        let mut a = GoalArchive::new(2);
        assert!(a.offer(&[0.0], prompt(1), 1.0));
        assert!(a.offer(&[1.0], prompt(1), 1.0));
        assert!(!a.offer(&[2.0], prompt(1), 0.5));
        assert!(a.offer(&[3.0], prompt(1), 1.0), "a tie enters");
        let states: Vec<f32> = a.goals().iter().map(|g| g.state[0]).collect();
        assert_eq!(states, [1.0, 3.0], "the oldest tie left");
        assert!(!a.offer(&[4.0], prompt(1), f32::NAN));
        assert!(!a.offer(&[f32::INFINITY], prompt(1), 9.0));
        assert_eq!(a.len(), 2);
    }

    #[test]
    fn reachable_goals_fit_the_walk_and_decoded_archives_are_checked() {
        let mut a = GoalArchive::new(4);
        for t in [0, 3, 5, 9] {
            a.offer(&[0.0, 1.0], prompt(t), 1.0);
        }
        assert_eq!(a.reachable(5), vec![1, 2]);
        assert!(a.reachable(0).is_empty());
        assert!(a.check(3).unwrap_err().contains("state features"));
        let mut bad = a.clone();
        bad.goals.swap(0, 1);
        assert!(bad.check(2).unwrap_err().contains("order"));
        let mut bad = a;
        bad.goals[0].influence = f32::NAN;
        assert!(bad.check(2).unwrap_err().contains("non-finite"));
    }
}
