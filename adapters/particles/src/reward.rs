//! MPE2's per-agent rewards for the state after a step, and the team reward made from them.

use iie_framework::env::Metrics;

use crate::config::{Scenario, TeamReward};
use crate::roster::{Roster, CAPTURE_RADIUS, TOUCH_MARGIN};
use crate::state::WorldState;

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The per-step metrics [`score`] reports for `scenario` (the env's `metric_names`).
pub fn metric_names(scenario: Scenario) -> &'static [&'static str] {
    match scenario {
        Scenario::Spread => &["landmark_dist", "occupied_landmarks", "collisions"],
        Scenario::Reference | Scenario::SpeakerListener => &["goal_dist"],
        Scenario::PredatorPrey => &["captures"],
    }
}

/// Whether discs `a` and `b` touch (MPE's `is_collision`, with rapier's slop as margin).
pub fn touching(roster: &Roster, w: &WorldState, a: usize, b: usize) -> bool {
    dist(w.pos[a], w.pos[b]) < roster.discs[a].radius + roster.discs[b].radius + TOUCH_MARGIN
}

/// The outcome of a step, for the team.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outcome {
    pub reward: f32,
    /// The task's success test on this state (all landmarks or goals reached, prey touched).
    pub success: bool,
    pub metrics: Metrics,
}

/// Per-agent rewards into `per_agent`; returns the team outcome.
pub fn score(
    roster: &Roster,
    w: &WorldState,
    local_ratio: f32,
    team: TeamReward,
    per_agent: &mut [f32],
) -> Outcome {
    let mut metrics = Metrics::default();
    let success;
    match roster.scenario {
        Scenario::Spread => {
            let mut global = 0.0;
            let mut occupied = 0;
            for l in &w.landmarks {
                let nearest = w
                    .pos
                    .iter()
                    .map(|p| dist(*p, *l))
                    .fold(f32::INFINITY, f32::min);
                global -= nearest;
                occupied += usize::from(nearest < CAPTURE_RADIUS);
            }
            let mut collisions = 0;
            for a in 0..roster.n_agents {
                let hits = (0..roster.n_agents)
                    .filter(|&b| b != a && touching(roster, w, a, b))
                    .count();
                collisions += hits;
                per_agent[a] = global * (1.0 - local_ratio) - hits as f32 * local_ratio;
            }
            success = occupied == roster.n_landmarks;
            metrics.set("landmark_dist", f64::from(-global));
            metrics.set("occupied_landmarks", occupied as f64);
            metrics.set("collisions", (collisions / 2) as f64);
        }
        Scenario::Reference => {
            // agent i knows goals[i]: the landmark the other agent must reach
            let mut local = [0.0; 2];
            for (i, l) in local.iter_mut().enumerate() {
                *l = -dist(w.pos[1 - i], w.landmarks[w.goals[i]]);
            }
            let global = (local[0] + local[1]) / 2.0;
            for i in 0..2 {
                per_agent[i] = global * (1.0 - local_ratio) + local[i] * local_ratio;
            }
            success = local.iter().all(|&l| -l < CAPTURE_RADIUS);
            metrics.set("goal_dist", f64::from(-global));
        }
        Scenario::SpeakerListener => {
            let d = dist(w.pos[0], w.landmarks[w.goals[0]]);
            per_agent.fill(-d * d);
            success = d < CAPTURE_RADIUS;
            metrics.set("goal_dist", f64::from(d));
        }
        Scenario::PredatorPrey => {
            let mut caught = 0;
            for &p in &roster.prey_discs {
                for a in 0..roster.n_agents {
                    caught += usize::from(touching(roster, w, a, p));
                }
            }
            per_agent.fill(10.0 * caught as f32);
            success = caught > 0;
            metrics.set("captures", caught as f64);
        }
    }
    let sum: f32 = per_agent.iter().sum();
    let reward = match team {
        TeamReward::Sum => sum,
        TeamReward::Mean => sum / per_agent.len() as f32,
    };
    Outcome {
        reward,
        success,
        metrics,
    }
}

/// Bounds of an episode's team return (for return-to-go prompts): the worst and best per step
/// times the episode length.
pub fn return_bounds(
    roster: &Roster,
    arena: f32,
    local_ratio: f32,
    team: TeamReward,
    limit: usize,
) -> (f32, f32) {
    let n = roster.n_agents as f32;
    let diag = 2.0 * arena * std::f32::consts::SQRT_2;
    let (worst, best) = match roster.scenario {
        Scenario::Spread => (
            -n * (roster.n_landmarks as f32 * diag * (1.0 - local_ratio) + (n - 1.0) * local_ratio),
            0.0,
        ),
        Scenario::Reference => (-n * diag, 0.0),
        Scenario::SpeakerListener => (-n * diag * diag, 0.0),
        Scenario::PredatorPrey => (0.0, n * 10.0 * n * roster.prey_discs.len() as f32),
    };
    let scale = match team {
        TeamReward::Sum => 1.0,
        TeamReward::Mean => 1.0 / n,
    };
    let steps = limit as f32;
    (worst * scale * steps, best * scale * steps)
}
