//! The canonical world state and its global-state vector: raw positions and velocities (arena
//! units), then one-hot goal assignments and last communication symbols.
//!
//! Layout, in order: `<disc>.pos` (2), `<disc>.vel` (2) per movable disc; `landmark[j].pos`
//! (or `obstacle[j].pos`); `goal[k]` one-hot; `<speaker>.comm` one-hot (all zeros = silent).

use iie_framework::spec::{FeatureKind, StateLayout};

use crate::roster::Roster;

/// Everything the dynamics need besides the step counter.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WorldState {
    pub pos: Vec<[f32; 2]>,
    pub vel: Vec<[f32; 2]>,
    pub landmarks: Vec<[f32; 2]>,
    pub goals: Vec<usize>,
    /// Per speaker, its last symbol (None before it first speaks).
    pub comm: Vec<Option<usize>>,
}

pub fn layout(roster: &Roster, arena: f32) -> StateLayout {
    let pos = FeatureKind::Continuous {
        low: -arena,
        high: arena,
    };
    let mut layout = StateLayout::new();
    for (name, disc) in roster.disc_names.iter().zip(&roster.discs) {
        layout.push(format!("{name}.pos"), 2, pos);
        let v = disc.max_speed;
        layout.push(
            format!("{name}.vel"),
            2,
            FeatureKind::Continuous { low: -v, high: v },
        );
    }
    let landmark = if roster.obstacles {
        "obstacle"
    } else {
        "landmark"
    };
    for j in 0..roster.n_landmarks {
        layout.push(format!("{landmark}[{j}].pos"), 2, pos);
    }
    for k in 0..roster.n_goals {
        layout.push(
            format!("goal[{k}]"),
            roster.goal_size,
            FeatureKind::OneHot { allow_none: false },
        );
    }
    for &s in &roster.speakers {
        layout.push(
            format!("agent[{s}].comm"),
            roster.comm_size,
            FeatureKind::OneHot { allow_none: true },
        );
    }
    layout
}

/// Writes `world` into `out` (state_dim long).
pub fn pack(roster: &Roster, world: &WorldState, out: &mut [f32]) {
    let mut k = 0;
    for d in 0..roster.n_discs() {
        out[k..k + 2].copy_from_slice(&world.pos[d]);
        out[k + 2..k + 4].copy_from_slice(&world.vel[d]);
        k += 4;
    }
    for l in &world.landmarks {
        out[k..k + 2].copy_from_slice(l);
        k += 2;
    }
    for &g in &world.goals {
        let slot = &mut out[k..k + roster.goal_size];
        slot.fill(0.0);
        slot[g] = 1.0;
        k += roster.goal_size;
    }
    for c in &world.comm {
        let slot = &mut out[k..k + roster.comm_size];
        slot.fill(0.0);
        if let Some(c) = *c {
            slot[c] = 1.0;
        }
        k += roster.comm_size;
    }
}

/// Reads a projected state vector (one-hots already snapped) back into a world.
pub fn unpack(roster: &Roster, values: &[f32]) -> WorldState {
    let mut w = WorldState::default();
    let mut k = 0;
    for _ in 0..roster.n_discs() {
        w.pos.push([values[k], values[k + 1]]);
        w.vel.push([values[k + 2], values[k + 3]]);
        k += 4;
    }
    for _ in 0..roster.n_landmarks {
        w.landmarks.push([values[k], values[k + 1]]);
        k += 2;
    }
    let hot = |slot: &[f32]| slot.iter().position(|&v| v >= 0.5);
    for _ in 0..roster.n_goals {
        w.goals
            .push(hot(&values[k..k + roster.goal_size]).unwrap_or(0));
        k += roster.goal_size;
    }
    for _ in &roster.speakers {
        w.comm.push(hot(&values[k..k + roster.comm_size]));
        k += roster.comm_size;
    }
    w
}

/// Offset of disc `d`'s position (x, y) in the state vector.
pub fn disc_offset(d: usize) -> usize {
    4 * d
}

/// Offset of landmark (or obstacle) `j`'s position (x, y) in the state vector.
pub fn landmark_offset(roster: &Roster, j: usize) -> usize {
    disc_offset(roster.n_discs()) + 2 * j
}

/// Offset of goal slot `k`'s one-hot (`goal_size` long) in the state vector.
pub fn goal_offset(roster: &Roster, k: usize) -> usize {
    landmark_offset(roster, roster.n_landmarks) + k * roster.goal_size
}

/// The state vector's length (what [`layout`] sums to).
pub fn state_len(roster: &Roster) -> usize {
    goal_offset(roster, roster.n_goals) + roster.speakers.len() * roster.comm_size
}

/// Offsets of each disc's velocity in the state vector (for the speed projection).
pub fn velocity_offsets(roster: &Roster) -> impl Iterator<Item = (usize, f32)> + '_ {
    roster
        .discs
        .iter()
        .enumerate()
        .map(|(d, disc)| (4 * d + 2, disc.max_speed))
}
