//! Per-agent observations, laid out as MPE2's scenarios write them (goal colours become
//! one-hots of the goal landmark; a speaker's short observation is zero-padded).

use crate::config::Scenario;
use crate::roster::Roster;
use crate::state::WorldState;

fn rel(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Fills `out` (`n_agents * obs_dim`).
pub fn write_obs(roster: &Roster, w: &WorldState, out: &mut [f32]) {
    let d = roster.obs_dim;
    out.fill(0.0);
    for agent in 0..roster.n_agents {
        let o = &mut out[agent * d..(agent + 1) * d];
        let mut k = 0;
        let mut put = |v: [f32; 2], o: &mut [f32]| {
            o[k] = v[0];
            o[k + 1] = v[1];
            k += 2;
        };
        match roster.scenario {
            Scenario::Spread => {
                let me = w.pos[agent];
                put(w.vel[agent], o);
                put(me, o);
                for l in &w.landmarks {
                    put(rel(*l, me), o);
                }
                for (b, p) in w.pos.iter().enumerate() {
                    if b != agent {
                        put(rel(*p, me), o);
                    }
                }
                // the other agents' communication: silent in spread, zeros as in MPE
            }
            Scenario::Reference => {
                let me = w.pos[agent];
                put(w.vel[agent], o);
                for l in &w.landmarks {
                    put(rel(*l, me), o);
                }
                o[k + w.goals[agent]] = 1.0;
                k += roster.goal_size;
                if let Some(c) = w.comm[1 - agent] {
                    o[k + c] = 1.0;
                }
            }
            Scenario::SpeakerListener => {
                if agent == 0 {
                    o[w.goals[0]] = 1.0;
                } else {
                    let me = w.pos[0];
                    put(w.vel[0], o);
                    for l in &w.landmarks {
                        put(rel(*l, me), o);
                    }
                    if let Some(c) = w.comm[0] {
                        o[k + c] = 1.0;
                    }
                }
            }
            Scenario::PredatorPrey => {
                let me = w.pos[agent];
                put(w.vel[agent], o);
                put(me, o);
                for l in &w.landmarks {
                    put(rel(*l, me), o);
                }
                for (b, p) in w.pos.iter().enumerate() {
                    if b != agent {
                        put(rel(*p, me), o);
                    }
                }
                for &p in &roster.prey_discs {
                    put(w.vel[p], o);
                }
            }
        }
    }
}
