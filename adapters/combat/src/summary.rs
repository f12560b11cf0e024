//! The env's state summary: what a battle state looks like in three numbers, read from the
//! SMAC state vector through the [`Layout`]'s offsets (the IIE paper's Fig. 4e-g diagnostics).
//!
//! - `ally_health`, `enemy_health`: mean health fraction over every unit of the side, dead
//!   units counting with health 0.
//! - `ally_enemy_distance`: mean Euclidean distance over the alive (health above 0)
//!   ally-enemy pairs, in the state's normalised units (x divided by the map's width, y by its
//!   height); unset when no pair is alive.
//!
//! The vector may be imagined: health is clamped to [0, 1] and a non-finite health counts as
//! 0, positions are clamped to [-0.5, 0.5] and a unit with a non-finite one stays out of the
//! distance; a vector of the wrong length gives an empty summary.

use iie_framework::env::Metrics;

use crate::obs::Layout;

/// The names [`state_summary`] sets (the env's `state_summary_names`).
pub const SUMMARY_NAMES: [&str; 3] = ["ally_health", "enemy_health", "ally_enemy_distance"];

/// A value in `[low, high]`, `None` when not finite.
fn read(v: f32, low: f32, high: f32) -> Option<f32> {
    v.is_finite().then(|| v.clamp(low, high))
}

/// The health of each unit of one side and, for the live ones, their position.
struct Unit {
    health: f32,
    at: Option<(f32, f32)>,
}

fn unit(state: &[f32], health: usize, x: usize) -> Unit {
    let health = read(state[health], 0.0, 1.0).unwrap_or(0.0);
    let at = match (read(state[x], -0.5, 0.5), read(state[x + 1], -0.5, 0.5)) {
        (Some(x), Some(y)) if health > 0.0 => Some((x, y)),
        _ => None,
    };
    Unit { health, at }
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / f64::from(n))
}

/// [`SUMMARY_NAMES`] of `state`, a vector laid out as `layout` says.
pub fn state_summary(layout: &Layout, state: &[f32]) -> Metrics {
    let mut summary = Metrics::default();
    if state.len() != layout.state_dim {
        return summary;
    }
    // ally: health, cooldown, x, y, ...; enemy: health, x, y, ...
    let allies: Vec<Unit> = (0..layout.n_allies)
        .map(|i| unit(state, layout.state_ally(i), layout.state_ally(i) + 2))
        .collect();
    let enemies: Vec<Unit> = (0..layout.n_enemies)
        .map(|e| unit(state, layout.state_enemy(e), layout.state_enemy(e) + 1))
        .collect();
    let health = |side: &[Unit]| mean(side.iter().map(|u| f64::from(u.health)));
    if let Some(h) = health(&allies) {
        summary.set(SUMMARY_NAMES[0], h);
    }
    if let Some(h) = health(&enemies) {
        summary.set(SUMMARY_NAMES[1], h);
    }
    let pairs = allies.iter().filter_map(|a| a.at).flat_map(|(ax, ay)| {
        enemies
            .iter()
            .filter_map(|e| e.at)
            .map(move |(ex, ey)| (f64::from(ax - ex).powi(2) + f64::from(ay - ey).powi(2)).sqrt())
    });
    if let Some(d) = mean(pairs) {
        summary.set(SUMMARY_NAMES[2], d);
    }
    summary
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{map_names, MapSpec};
    use crate::reward::RewardMode;
    use crate::CombatEnv;
    use iie_framework::env::ResettableMultiAgentEnv;

    fn env(map: &str) -> CombatEnv {
        CombatEnv::new(MapSpec::load(map, None).unwrap(), RewardMode::Dense, None).unwrap()
    }

    /// A 3m state: ally and enemy (health, x, y), everything else 0.
    fn state_3m(
        env: &CombatEnv,
        allies: [(f32, f32, f32); 3],
        enemies: [(f32, f32, f32); 3],
    ) -> Vec<f32> {
        let layout = env.spec().state_layout.clone();
        let mut state = vec![0.0; env.spec().state_dim];
        let mut put = |name: String, v: f32| state[layout.group(&name).unwrap().start] = v;
        for (side, units) in [("ally", allies), ("enemy", enemies)] {
            for (i, (h, x, y)) in units.into_iter().enumerate() {
                put(format!("{side}[{i}].health"), h);
                put(format!("{side}[{i}].x"), x);
                put(format!("{side}[{i}].y"), y);
            }
        }
        state
    }

    fn close(got: Option<f64>, want: f64) {
        let got = got.unwrap_or_else(|| panic!("unset, want {want}"));
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    #[test]
    fn three_marines_with_one_ally_dead() {
        let e = env("3m");
        assert_eq!(e.state_summary_names(), SUMMARY_NAMES);
        // ally 2 is dead (a dead unit's features are all zeros)
        let state = state_3m(
            &e,
            [(1.0, 0.0, 0.0), (0.5, 0.3, 0.0), (0.0, 0.0, 0.0)],
            [(0.6, 0.0, 0.4), (0.0, 0.25, 0.25), (0.3, 0.3, 0.4)],
        );
        let s = e.state_summary(&state);
        close(s.get("ally_health"), 0.5);
        close(s.get("enemy_health"), 0.3);
        // alive pairs: ally 0 and 1 with enemy 0 and 2
        let want = (0.4 + 0.5 + 0.5 + 0.4) / 4.0;
        close(s.get("ally_enemy_distance"), want);
        assert_eq!(s.iter().count(), 3);
    }

    #[test]
    fn no_alive_pair_leaves_the_distance_unset() {
        let e = env("3m");
        let dead = (0.0, 0.0, 0.0);
        let state = state_3m(&e, [(0.2, 0.1, 0.1), dead, dead], [dead; 3]);
        let s = e.state_summary(&state);
        close(s.get("ally_health"), 0.2 / 3.0);
        close(s.get("enemy_health"), 0.0);
        assert_eq!(s.get("ally_enemy_distance"), None);
    }

    #[test]
    fn imagined_values_are_clamped_and_wrong_lengths_give_nothing() {
        let e = env("3m");
        let state = state_3m(
            &e,
            [
                (1.7, 2.0, 0.0),
                (f32::NAN, 0.0, 0.0),
                (0.5, f32::INFINITY, 0.0),
            ],
            [(-0.4, 0.0, 0.0), (1.0, -0.5, 0.0), (1.0, -0.5, f32::NAN)],
        );
        let s = e.state_summary(&state);
        // healths 1 (clamped), 0 (NaN), 0.5; enemies 0 (clamped), 1, 1
        close(s.get("ally_health"), 0.5);
        close(s.get("enemy_health"), 2.0 / 3.0);
        // only ally 0 (x clamped to 0.5) and enemy 1 have a position: 1.0 apart
        close(s.get("ally_enemy_distance"), 1.0);
        assert_eq!(e.state_summary(&state[1..]).iter().count(), 0);
        assert_eq!(e.state_summary(&[]).iter().count(), 0);
        let s = e.state_summary(&vec![f32::NAN; e.spec().state_dim]);
        close(s.get("ally_health"), 0.0);
        assert_eq!(s.get("ally_enemy_distance"), None);
    }

    /// The offsets the summary reads are the layout's `ally[i].health|x|y` and
    /// `enemy[j].health|x|y` groups on every map (shields, types, medivacs).
    #[test]
    fn offsets_match_the_state_layout_groups() {
        for map in map_names() {
            let e = env(&map);
            let (l, groups) = (e.layout(), &e.spec().state_layout);
            let at = |name: String| groups.group(&name).unwrap().start;
            for i in 0..l.n_allies {
                assert_eq!(at(format!("ally[{i}].health")), l.state_ally(i), "{map}");
                assert_eq!(at(format!("ally[{i}].x")), l.state_ally(i) + 2, "{map}");
                assert_eq!(at(format!("ally[{i}].y")), l.state_ally(i) + 3, "{map}");
            }
            for j in 0..l.n_enemies {
                assert_eq!(at(format!("enemy[{j}].health")), l.state_enemy(j), "{map}");
                assert_eq!(at(format!("enemy[{j}].x")), l.state_enemy(j) + 1, "{map}");
                assert_eq!(at(format!("enemy[{j}].y")), l.state_enemy(j) + 2, "{map}");
            }
        }
    }

    /// What the runner read itself before this capability (its `iie_init_stats`): the
    /// `<side>[i].health|x|y` groups by name, alive = health above 0.
    fn by_group_names(e: &CombatEnv, state: &[f32]) -> (f64, f64, Option<f64>) {
        let layout = &e.spec().state_layout;
        let units = |side: &str| -> Vec<(f32, f32, f32)> {
            let at = |name: String| state[layout.group(&name).unwrap().start];
            (0..)
                .map_while(|i| {
                    layout.group(&format!("{side}[{i}].health"))?;
                    let f = |what: &str| at(format!("{side}[{i}].{what}"));
                    Some((f("health"), f("x"), f("y")))
                })
                .collect()
        };
        let (allies, enemies) = (units("ally"), units("enemy"));
        let health = |side: &[(f32, f32, f32)]| mean(side.iter().map(|u| f64::from(u.0)));
        let alive = |u: &&(f32, f32, f32)| u.0 > 0.0;
        let pairs = allies.iter().filter(alive).flat_map(|a| {
            enemies
                .iter()
                .filter(alive)
                .map(move |e| f64::from(((a.1 - e.1).powi(2) + (a.2 - e.2).powi(2)).sqrt()))
        });
        (
            health(&allies).unwrap(),
            health(&enemies).unwrap(),
            mean(pairs),
        )
    }

    #[test]
    fn real_states_give_what_the_runner_read_by_group_names() {
        use rand::SeedableRng;
        for map in ["3m", "MMM", "2s3z", "protoss_5v5"] {
            let mut e = env(map);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            e.reset(5).unwrap();
            // every state of a random episode, the terminal one included
            let mut done = false;
            loop {
                let s = e.state_summary(e.state());
                let (ally, enemy, distance) = by_group_names(&e, e.state());
                close(s.get("ally_health"), ally);
                close(s.get("enemy_health"), enemy);
                match distance {
                    Some(d) => close(s.get("ally_enemy_distance"), d),
                    None => assert_eq!(s.get("ally_enemy_distance"), None, "{map}"),
                }
                if done {
                    break;
                }
                let actions: Vec<usize> = (0..e.spec().n_agents)
                    .map(|a| iie_framework::runner::sample_available(e.agent_avail(a), &mut rng))
                    .collect();
                done = e.step(&actions).unwrap().done();
            }
        }
    }

    #[test]
    fn the_state_after_reset_is_full_health() {
        let mut e = env("2s3z");
        e.reset(3).unwrap();
        let s = e.state_summary(e.state());
        close(s.get("ally_health"), 1.0);
        close(s.get("enemy_health"), 1.0);
        let d = s.get("ally_enemy_distance").unwrap();
        assert!(d > 0.0 && d < 2f64.sqrt(), "{d}");
    }
}
