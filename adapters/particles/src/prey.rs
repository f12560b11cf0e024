//! The scripted prey of predator-prey: a deterministic function of the state, so transitions
//! stay deterministic and `reset_to` exact.
//!
//! Each prey sums repulsions (inverse square of the gap) from predators, obstacles and walls
//! and takes the movement best aligned with the sum; it rests when nothing pushes it.

use crate::roster::{Roster, N_MOVES};
use crate::state::WorldState;

/// How strongly walls and obstacles repel relative to predators.
const SCENERY_WEIGHT: f32 = 0.3;
/// Gaps are floored here so touching discs give a large but finite push.
const MIN_GAP: f32 = 0.02;

fn push(from: [f32; 2], to: [f32; 2], gap: f32, weight: f32, acc: &mut [f32; 2]) {
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    let d = (dx * dx + dy * dy).sqrt();
    if d > 0.0 {
        let s = weight / (gap.max(MIN_GAP).powi(2) * d);
        acc[0] += dx * s;
        acc[1] += dy * s;
    }
}

/// The movement (0..5) prey disc `p` takes in state `w`.
pub fn flee(roster: &Roster, w: &WorldState, p: usize, arena: f32) -> usize {
    let me = w.pos[p];
    let r = roster.discs[p].radius;
    let mut f = [0.0f32; 2];
    for a in 0..roster.n_agents {
        let q = w.pos[a];
        let d = ((me[0] - q[0]).powi(2) + (me[1] - q[1]).powi(2)).sqrt();
        push(q, me, d - r - roster.discs[a].radius, 1.0, &mut f);
    }
    for o in &w.landmarks {
        let d = ((me[0] - o[0]).powi(2) + (me[1] - o[1]).powi(2)).sqrt();
        push(
            *o,
            me,
            d - r - roster.landmark_radius,
            SCENERY_WEIGHT,
            &mut f,
        );
    }
    for axis in 0..2 {
        let low_gap = me[axis] + arena - r;
        let high_gap = arena - me[axis] - r;
        f[axis] += SCENERY_WEIGHT / low_gap.max(MIN_GAP).powi(2);
        f[axis] -= SCENERY_WEIGHT / high_gap.max(MIN_GAP).powi(2);
    }
    let mut best = (0, 0.0f32);
    for m in 1..N_MOVES {
        let d = Roster::move_direction(m);
        let score = d[0] * f[0] + d[1] * f[1];
        if score > best.1 {
            best = (m, score);
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ParticlesConfig, Scenario};

    #[test]
    fn prey_runs_away_from_a_predator_and_from_walls() {
        let c = ParticlesConfig {
            n_agents: 1,
            n_obstacles: 0,
            ..ParticlesConfig::scenario(Scenario::PredatorPrey)
        };
        let roster = Roster::new(&c);
        let mut w = WorldState {
            pos: vec![[0.0, 0.0], [0.3, 0.0]],
            vel: vec![[0.0; 2]; 2],
            ..WorldState::default()
        };
        assert_eq!(flee(&roster, &w, 1, 1.5), 2, "predator on the left: go +x");
        w.pos = vec![[0.0, 0.3], [0.0, 0.0]];
        assert_eq!(flee(&roster, &w, 1, 1.5), 3, "predator above: go -y");
        // cornered against the right wall with the predator far left: the wall wins
        w.pos = vec![[-1.4, 0.0], [1.44, 0.0]];
        assert_eq!(flee(&roster, &w, 1, 1.5), 1);
    }
}
