//! The env's state summary: how far a state is from the task, per scenario, read from the
//! state vector through its offsets ([`crate::state`]). Distances are centre to centre, in
//! arena units (the state's raw positions).
//!
//! - `spread`: `landmark_distance`, the mean over agents of the distance to the nearest
//!   landmark; `occupied_landmarks`, how many landmarks have an agent within
//!   [`CAPTURE_RADIUS`] (all of them: the task is done).
//! - `reference`, `speaker_listener`: `goal_distance`, the mean over goals of the distance from
//!   the disc that must reach the goal to its landmark (reference: agent `1 - i` to the landmark
//!   `goal[i]` names; speaker-listener: the listener to `goal[0]`), the distance the reward
//!   penalises.
//! - `predator_prey`: `prey_distance`, the mean over predators of the distance to the nearest
//!   prey.
//!
//! The vector may be imagined: positions are clamped to the arena, a disc or landmark with a
//! non-finite coordinate is left out (a distance with nothing left to measure stays unset), a
//! goal one-hot is read as the encoder snaps it (its largest value); a vector of the wrong
//! length gives an empty summary.

use iie_framework::env::Metrics;

use crate::config::Scenario;
use crate::roster::{Roster, CAPTURE_RADIUS};
use crate::state::{disc_offset, goal_offset, landmark_offset, state_len};

/// The names [`state_summary`] sets for `scenario` (the env's `state_summary_names`).
pub fn names(scenario: Scenario) -> &'static [&'static str] {
    match scenario {
        Scenario::Spread => &["landmark_distance", "occupied_landmarks"],
        Scenario::Reference | Scenario::SpeakerListener => &["goal_distance"],
        Scenario::PredatorPrey => &["prey_distance"],
    }
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f64 {
    f64::from((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / f64::from(n))
}

/// Distance from `p` to the nearest of `to`, if any.
fn nearest(p: [f32; 2], to: &[[f32; 2]]) -> Option<f64> {
    to.iter().map(|&q| dist(p, q)).reduce(f64::min)
}

/// [`names`] of `state`, a vector laid out for `roster` in an arena of half-width `arena`.
pub fn state_summary(roster: &Roster, arena: f32, state: &[f32]) -> Metrics {
    let mut summary = Metrics::default();
    if state.len() != state_len(roster) {
        return summary;
    }
    let point = |k: usize| -> Option<[f32; 2]> {
        let (x, y) = (state[k], state[k + 1]);
        (x.is_finite() && y.is_finite()).then(|| [x.clamp(-arena, arena), y.clamp(-arena, arena)])
    };
    let disc = |d: usize| point(disc_offset(d));
    let landmark = |j: usize| point(landmark_offset(roster, j));
    let landmarks: Vec<[f32; 2]> = (0..roster.n_landmarks).filter_map(landmark).collect();
    // The landmark goal slot `k` names: the encoder's snap (the largest value, NaN ignored).
    let goal = |k: usize| -> usize {
        let slot = &state[goal_offset(roster, k)..][..roster.goal_size];
        slot.iter()
            .enumerate()
            .fold((0, f32::NEG_INFINITY), |best, (i, &v)| {
                if v > best.1 {
                    (i, v)
                } else {
                    best
                }
            })
            .0
    };
    match roster.scenario {
        Scenario::Spread => {
            let agents: Vec<[f32; 2]> = (0..roster.n_agents).filter_map(disc).collect();
            if let Some(d) = mean(agents.iter().filter_map(|&a| nearest(a, &landmarks))) {
                summary.set("landmark_distance", d);
            }
            let occupied = landmarks
                .iter()
                .filter(|&&l| nearest(l, &agents).is_some_and(|d| d < f64::from(CAPTURE_RADIUS)))
                .count();
            summary.set("occupied_landmarks", occupied as f64);
        }
        Scenario::Reference | Scenario::SpeakerListener => {
            // Goal k is for disc 1 - k (reference) or the listener, disc 0 (speaker-listener).
            let seeker = |k: usize| match roster.scenario {
                Scenario::Reference => 1 - k,
                _ => 0,
            };
            let distances = (0..roster.n_goals)
                .filter_map(|k| Some(dist(disc(seeker(k))?, landmark(goal(k))?)));
            if let Some(d) = mean(distances) {
                summary.set("goal_distance", d);
            }
        }
        Scenario::PredatorPrey => {
            let prey: Vec<[f32; 2]> = roster.prey_discs.iter().filter_map(|&p| disc(p)).collect();
            let distances = (0..roster.n_agents).filter_map(|a| nearest(disc(a)?, &prey));
            if let Some(d) = mean(distances) {
                summary.set("prey_distance", d);
            }
        }
    }
    summary
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ParticlesConfig;
    use crate::state::{pack, WorldState};
    use crate::Particles;
    use iie_framework::env::ResettableMultiAgentEnv;

    fn close(got: Option<f64>, want: f64) {
        let got = got.unwrap_or_else(|| panic!("unset, want {want}"));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    /// The env and the state vector of `world` (velocities zero, no symbols said).
    fn packed(
        config: ParticlesConfig,
        pos: &[[f32; 2]],
        landmarks: &[[f32; 2]],
        goals: &[usize],
    ) -> (Particles, Vec<f32>) {
        let env = Particles::new(config).unwrap();
        let roster = Roster::new(env.config());
        let world = WorldState {
            pos: pos.to_vec(),
            vel: vec![[0.0; 2]; pos.len()],
            landmarks: landmarks.to_vec(),
            goals: goals.to_vec(),
            comm: vec![None; roster.speakers.len()],
        };
        let mut state = vec![0.0; env.spec().state_dim];
        pack(&roster, &world, &mut state);
        (env, state)
    }

    #[test]
    fn spread_measures_agents_to_landmarks() {
        let (env, state) = packed(
            ParticlesConfig::scenario(Scenario::Spread),
            &[[0.0, 0.0], [0.05, 0.0], [1.0, 1.0]],
            &[[0.0, 0.0], [0.0, 0.5], [1.0, 0.6]],
            &[],
        );
        assert_eq!(
            env.state_summary_names(),
            &["landmark_distance", "occupied_landmarks"]
        );
        let s = env.state_summary(&state);
        // nearest landmarks: 0, 0.05, 0.4; only landmark 0 has an agent within 0.1
        close(s.get("landmark_distance"), 0.45 / 3.0);
        close(s.get("occupied_landmarks"), 1.0);
        assert_eq!(s.iter().count(), 2);
    }

    #[test]
    fn reference_and_speaker_listener_measure_the_goal_distance() {
        // goal[0] = landmark 2, for agent 1; goal[1] = landmark 0, for agent 0
        let (env, state) = packed(
            ParticlesConfig::scenario(Scenario::Reference),
            &[[0.0, 0.0], [1.0, 0.0]],
            &[[0.0, 0.3], [5.0, 5.0], [1.0, -0.4]],
            &[2, 0],
        );
        assert_eq!(env.state_summary_names(), &["goal_distance"]);
        close(
            env.state_summary(&state).get("goal_distance"),
            (0.4 + 0.3) / 2.0,
        );
        // the listener (the one disc) to landmark goal[0] = 1
        let (env, state) = packed(
            ParticlesConfig::scenario(Scenario::SpeakerListener),
            &[[0.3, 0.4]],
            &[[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]],
            &[1],
        );
        close(env.state_summary(&state).get("goal_distance"), 0.5);
    }

    #[test]
    fn predator_prey_measures_predators_to_the_nearest_prey() {
        let config = ParticlesConfig {
            n_prey: 2,
            ..ParticlesConfig::scenario(Scenario::PredatorPrey)
        };
        // predators 0-2, prey 3-4, two obstacles
        let (env, state) = packed(
            config,
            &[[0.0, 0.0], [1.0, 0.0], [-1.0, -1.0], [0.0, 0.3], [1.0, 0.5]],
            &[[0.5, 0.5], [-0.5, 0.5]],
            &[],
        );
        assert_eq!(env.state_summary_names(), &["prey_distance"]);
        // 0.3, 0.5, and sqrt(1 + 1.69) from (-1, -1) to (0, 0.3)
        let want = (0.3 + 0.5 + 2.69f64.sqrt()) / 3.0;
        close(env.state_summary(&state).get("prey_distance"), want);
    }

    #[test]
    fn imagined_values_are_clamped_or_left_out_and_wrong_lengths_give_nothing() {
        let (env, mut state) = packed(
            ParticlesConfig::scenario(Scenario::Spread),
            &[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
            &[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
            &[],
        );
        let roster = Roster::new(env.config());
        state[disc_offset(0)] = 9.0; // agent 0 clamped to x = 1.5 (the arena)
        state[disc_offset(1) + 1] = f32::NAN; // agent 1 left out
        state[landmark_offset(&roster, 1)] = f32::INFINITY; // landmark 1 left out
        let s = env.state_summary(&state);
        close(s.get("landmark_distance"), 1.5 / 2.0);
        close(s.get("occupied_landmarks"), 2.0);
        assert_eq!(env.state_summary(&state[1..]).iter().count(), 0);
        let s = env.state_summary(&vec![f32::NAN; state.len()]);
        assert_eq!(s.get("landmark_distance"), None);
        close(s.get("occupied_landmarks"), 0.0);

        let (env, mut state) = packed(
            ParticlesConfig::scenario(Scenario::Reference),
            &[[0.0, 0.0], [1.0, 0.0]],
            &[[0.0, 0.3], [5.0, 5.0], [1.0, -0.4]],
            &[2, 0],
        );
        let roster = Roster::new(env.config());
        // goal[0]'s one-hot garbled: its largest value (landmark 1 at the clamped corner) wins
        let g = goal_offset(&roster, 0);
        state[g..g + 3].copy_from_slice(&[f32::NAN, 0.7, 0.2]);
        state[disc_offset(0)] = f32::NAN; // agent 0 left out: goal[1] is not measured
        let want = dist([1.0, 0.0], [1.5, 1.5]);
        close(env.state_summary(&state).get("goal_distance"), want);
        state[disc_offset(1)] = f32::NAN;
        assert_eq!(env.state_summary(&state).get("goal_distance"), None);
    }

    /// Where a step metric measures the same thing on the state after the step, they agree.
    #[test]
    fn summaries_agree_with_the_step_metrics_of_the_same_state() {
        use Scenario::*;
        let same = [
            (Spread, "occupied_landmarks", "occupied_landmarks"),
            (Reference, "goal_dist", "goal_distance"),
            (SpeakerListener, "goal_dist", "goal_distance"),
        ];
        for (scenario, metric, summary) in same {
            let mut env = Particles::new(ParticlesConfig::scenario(scenario)).unwrap();
            env.reset(9).unwrap();
            for t in 0..10 {
                let actions: Vec<usize> = (0..env.spec().n_agents).map(|a| (a + t) % 3).collect();
                let r = env.step(&actions).unwrap();
                let s = env.state_summary(env.state());
                let (m, v) = (r.metrics.get(metric).unwrap(), s.get(summary).unwrap());
                assert!((m - v).abs() < 1e-5, "{scenario:?} step {t}: {m} vs {v}");
            }
        }
    }

    /// The offsets the summary reads are the layout's groups in every scenario.
    #[test]
    fn offsets_match_the_state_layout_groups() {
        use Scenario::*;
        for scenario in [Spread, Reference, SpeakerListener, PredatorPrey] {
            let env = Particles::new(ParticlesConfig::scenario(scenario)).unwrap();
            let roster = Roster::new(env.config());
            let layout = &env.spec().state_layout;
            let at = |name: String| layout.group(&name).unwrap().start;
            assert_eq!(state_len(&roster), layout.len(), "{scenario:?}");
            for (d, name) in roster.disc_names.iter().enumerate() {
                assert_eq!(at(format!("{name}.pos")), disc_offset(d), "{scenario:?}");
            }
            let kind = if roster.obstacles {
                "obstacle"
            } else {
                "landmark"
            };
            for j in 0..roster.n_landmarks {
                assert_eq!(at(format!("{kind}[{j}].pos")), landmark_offset(&roster, j));
            }
            for k in 0..roster.n_goals {
                assert_eq!(at(format!("goal[{k}]")), goal_offset(&roster, k));
            }
        }
    }

    #[test]
    fn every_scenario_sets_its_names_after_reset() {
        use Scenario::*;
        for scenario in [Spread, Reference, SpeakerListener, PredatorPrey] {
            let mut env = Particles::new(ParticlesConfig::scenario(scenario)).unwrap();
            env.reset(4).unwrap();
            let s = env.state_summary(env.state());
            let set: Vec<&str> = s.iter().map(|(n, _)| n).collect();
            assert_eq!(set, env.state_summary_names(), "{scenario:?}");
        }
    }
}
