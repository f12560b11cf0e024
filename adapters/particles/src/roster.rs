//! Who is in a scenario: the movable discs, the landmarks, goal and communication slots, and
//! the sizes that follow (actions, observation length). MPE's constants live here.

use crate::config::{ParticlesConfig, Scenario};
use crate::physics::{Disc, DT, MPE_DAMPING};

/// MPE's default action sensitivity (`accel`): force per unit action, mass 1.
pub const MPE_ACCEL: f32 = 5.0;
/// Movement actions: no-op, -x, +x, -y, +y (MPE's discrete convention).
pub const N_MOVES: usize = 5;
/// Within this distance of a landmark an agent "occupies" it (MPE's `CAPTURE_RADIUS`).
pub const CAPTURE_RADIUS: f32 = 0.1;
/// Two discs touch when their gap is below this (rapier's default linear slop): rigid contacts
/// keep touching discs at a gap of about zero, where MPE's soft contacts let them overlap.
pub const TOUCH_MARGIN: f32 = 0.005;
const REFERENCE_COMM: usize = 10;
const SPEAKER_COMM: usize = 3;
const GOAL_LANDMARKS: usize = 3;

/// The speed cap for scenarios MPE leaves uncapped: the terminal speed `accel * dt / damping`
/// (2.0), which only contact impulses can exceed.
pub fn uncapped_max_speed() -> f32 {
    MPE_ACCEL * DT / MPE_DAMPING
}

/// A scenario's cast and sizes, fixed for the env's lifetime.
#[derive(Debug, Clone, PartialEq)]
pub struct Roster {
    pub scenario: Scenario,
    pub n_agents: usize,
    /// Movable discs, in state order.
    pub discs: Vec<Disc>,
    pub disc_names: Vec<String>,
    /// Acceleration per unit action of each disc.
    pub accel: Vec<f32>,
    /// The disc an agent drives (the speaker has none).
    pub agent_disc: Vec<Option<usize>>,
    /// Scripted prey discs (predator-prey).
    pub prey_discs: Vec<usize>,
    pub n_landmarks: usize,
    pub landmark_radius: f32,
    /// Landmarks are fixed obstacles that discs bounce off (predator-prey).
    pub obstacles: bool,
    /// Goal slots, each a landmark index among the first `GOAL_LANDMARKS`.
    pub n_goals: usize,
    pub goal_size: usize,
    /// Agents that speak, each holding its last symbol of `comm_size`.
    pub speakers: Vec<usize>,
    pub comm_size: usize,
    pub n_actions: usize,
    pub obs_dim: usize,
}

impl Roster {
    pub fn new(c: &ParticlesConfig) -> Self {
        let cap = uncapped_max_speed();
        let disc = |radius, max_speed, collide| Disc {
            radius,
            max_speed,
            collide,
        };
        match c.scenario {
            Scenario::Spread => {
                let n = c.n_agents;
                Self {
                    scenario: c.scenario,
                    n_agents: n,
                    discs: vec![disc(0.15, cap, true); n],
                    disc_names: (0..n).map(|i| format!("agent[{i}]")).collect(),
                    accel: vec![MPE_ACCEL; n],
                    agent_disc: (0..n).map(Some).collect(),
                    prey_discs: Vec::new(),
                    n_landmarks: n,
                    landmark_radius: 0.05,
                    obstacles: false,
                    n_goals: 0,
                    goal_size: 0,
                    speakers: Vec::new(),
                    comm_size: 0,
                    n_actions: N_MOVES,
                    // vel, pos, landmarks, other agents, their (silent) comm as in MPE
                    obs_dim: 4 + 2 * n + 4 * (n - 1),
                }
            }
            Scenario::Reference => Self {
                scenario: c.scenario,
                n_agents: 2,
                discs: vec![disc(0.05, cap, false); 2],
                disc_names: vec!["agent[0]".into(), "agent[1]".into()],
                accel: vec![MPE_ACCEL; 2],
                agent_disc: vec![Some(0), Some(1)],
                prey_discs: Vec::new(),
                n_landmarks: GOAL_LANDMARKS,
                landmark_radius: 0.05,
                obstacles: false,
                n_goals: 2,
                goal_size: GOAL_LANDMARKS,
                speakers: vec![0, 1],
                comm_size: REFERENCE_COMM,
                n_actions: N_MOVES * REFERENCE_COMM,
                // vel, landmarks, goal, the other's comm
                obs_dim: 2 + 2 * GOAL_LANDMARKS + GOAL_LANDMARKS + REFERENCE_COMM,
            },
            Scenario::SpeakerListener => Self {
                scenario: c.scenario,
                n_agents: 2,
                discs: vec![disc(0.075, cap, false)],
                disc_names: vec!["listener".into()],
                accel: vec![MPE_ACCEL],
                agent_disc: vec![None, Some(0)],
                prey_discs: Vec::new(),
                n_landmarks: GOAL_LANDMARKS,
                landmark_radius: 0.04,
                obstacles: false,
                n_goals: 1,
                goal_size: GOAL_LANDMARKS,
                speakers: vec![0],
                comm_size: SPEAKER_COMM,
                n_actions: N_MOVES,
                // the listener's view (vel, landmarks, comm); the speaker's goal is padded
                obs_dim: 2 + 2 * GOAL_LANDMARKS + SPEAKER_COMM,
            },
            Scenario::PredatorPrey => {
                let (n, m) = (c.n_agents, c.n_prey);
                let mut discs = vec![disc(0.075, 1.0, true); n];
                discs.extend(vec![disc(0.05, 1.3, true); m]);
                let mut names: Vec<String> = (0..n).map(|i| format!("predator[{i}]")).collect();
                names.extend((0..m).map(|i| format!("prey[{i}]")));
                let mut accel = vec![3.0; n];
                accel.extend(vec![4.0; m]);
                Self {
                    scenario: c.scenario,
                    n_agents: n,
                    discs,
                    disc_names: names,
                    accel,
                    agent_disc: (0..n).map(Some).collect(),
                    prey_discs: (n..n + m).collect(),
                    n_landmarks: c.n_obstacles,
                    landmark_radius: 0.2,
                    obstacles: true,
                    n_goals: 0,
                    goal_size: 0,
                    speakers: Vec::new(),
                    comm_size: 0,
                    n_actions: N_MOVES,
                    // vel, pos, obstacles, other agents and prey, prey velocities
                    obs_dim: 4 + 2 * c.n_obstacles + 2 * (n - 1 + m) + 2 * m,
                }
            }
        }
    }

    pub fn n_discs(&self) -> usize {
        self.discs.len()
    }

    /// What agent `agent`'s action means: a movement (0..5) and a symbol, if it speaks.
    pub fn split_action(&self, agent: usize, action: usize) -> (usize, Option<usize>) {
        match self.scenario {
            Scenario::Spread | Scenario::PredatorPrey => (action, None),
            Scenario::Reference => (action % N_MOVES, Some(action / N_MOVES)),
            Scenario::SpeakerListener if agent == 0 => (0, Some(action)),
            Scenario::SpeakerListener => (action, None),
        }
    }

    /// Whether `action` is available to `agent` (masks never change during an episode).
    pub fn available(&self, agent: usize, action: usize) -> bool {
        match self.scenario {
            Scenario::SpeakerListener if agent == 0 => action < SPEAKER_COMM,
            _ => action < self.n_actions,
        }
    }

    /// The movement's unit direction.
    pub fn move_direction(movement: usize) -> [f32; 2] {
        match movement {
            1 => [-1.0, 0.0],
            2 => [1.0, 0.0],
            3 => [0.0, -1.0],
            4 => [0.0, 1.0],
            _ => [0.0, 0.0],
        }
    }
}
