//! What the states IIE initialises episodes at look like (the paper's Fig. 4e-g): mean ally
//! health, mean enemy health and mean ally-enemy distance, read through the state layout's
//! `ally[i].health|x|y` and `enemy[j].health|x|y` groups (the combat sim's names, in its
//! normalised units). Envs without those groups give no values.

use iie_framework::episode::Episode;
use iie_framework::spec::StateLayout;

/// Sums over one logging interval.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InitStats {
    count: u64,
    ally_health: f64,
    enemy_health: f64,
    distance: f64,
    distance_count: u64,
    /// Per timestep t of the interval's s0 episodes: (ally health sum, enemy health sum, n).
    real_by_t: Vec<(f64, f64, u64)>,
    /// How many initialised states came after an imagined prefix of length t.
    started_at_t: Vec<u64>,
}

/// (health, x, y) of every unit of `side` the layout names, in order.
fn units(layout: &StateLayout, state: &[f32], side: &str) -> Vec<(f32, f32, f32)> {
    let at = |name: String| {
        layout
            .group(&name)
            .and_then(|g| state.get(g.start).copied())
    };
    (0..)
        .map_while(|i| {
            let h = at(format!("{side}[{i}].health"))?;
            let x = at(format!("{side}[{i}].x")).unwrap_or(f32::NAN);
            let y = at(format!("{side}[{i}].y")).unwrap_or(f32::NAN);
            Some((h, x, y))
        })
        .collect()
}

fn mean(v: impl Iterator<Item = f32>) -> Option<f64> {
    let (sum, n) = v.fold((0.0, 0u32), |(s, n), x| (s + f64::from(x), n + 1));
    (n > 0).then(|| sum / f64::from(n))
}

impl InitStats {
    /// Records every state of an episode played from s0: the reference "real episodes at the
    /// same timestep" that initialised states are compared with.
    pub fn observe_real(&mut self, layout: &StateLayout, episode: &Episode) {
        for t in 0..=episode.len() {
            let state = episode.state_at(t);
            let (allies, enemies) = (units(layout, state, "ally"), units(layout, state, "enemy"));
            let (Some(ah), Some(eh)) = (
                mean(allies.iter().map(|u| u.0)),
                mean(enemies.iter().map(|u| u.0)),
            ) else {
                return;
            };
            if self.real_by_t.len() <= t {
                self.real_by_t.resize(t + 1, (0.0, 0.0, 0));
            }
            let r = &mut self.real_by_t[t];
            r.0 += ah;
            r.1 += eh;
            r.2 += 1;
        }
    }

    /// Records the real state a stitched episode continued from (after its imagined prefix).
    pub fn observe(&mut self, layout: &StateLayout, episode: &Episode) {
        let t = episode.imagined.iter().take_while(|&&i| i).count();
        let state = episode.state_at(t);
        let (allies, enemies) = (units(layout, state, "ally"), units(layout, state, "enemy"));
        let (Some(ah), Some(eh)) = (
            mean(allies.iter().map(|u| u.0)),
            mean(enemies.iter().map(|u| u.0)),
        ) else {
            return;
        };
        if self.started_at_t.len() <= t {
            self.started_at_t.resize(t + 1, 0);
        }
        self.started_at_t[t] += 1;
        self.count += 1;
        self.ally_health += ah;
        self.enemy_health += eh;
        let alive = |u: &&(f32, f32, f32)| u.0 > 0.0 && u.1.is_finite() && u.2.is_finite();
        let pairs = allies.iter().filter(alive).flat_map(|a| {
            enemies
                .iter()
                .filter(alive)
                .map(move |e| ((a.1 - e.1).powi(2) + (a.2 - e.2).powi(2)).sqrt())
        });
        if let Some(d) = mean(pairs) {
            self.distance += d;
            self.distance_count += 1;
        }
    }

    /// Mean (ally, enemy) health of the interval's s0 episodes at the timesteps where
    /// initialised states were (weighted like them; timesteps no s0 episode reached are
    /// skipped). NaN: nothing to compare.
    fn real_at_same_timesteps(&self) -> (f64, f64) {
        let (mut a, mut e, mut w) = (0.0, 0.0, 0.0);
        for (t, &n) in self.started_at_t.iter().enumerate() {
            if let Some(&(sa, se, c)) = self.real_by_t.get(t).filter(|r| r.2 > 0) {
                a += n as f64 * sa / c as f64;
                e += n as f64 * se / c as f64;
                w += n as f64;
            }
        }
        if w == 0.0 {
            (f64::NAN, f64::NAN)
        } else {
            (a / w, e / w)
        }
    }

    /// Named means for a log row (NaN: nothing observed); starts a new interval.
    pub fn take_row(&mut self) -> [(&'static str, f64); 5] {
        let s = std::mem::take(self);
        let per = |v: f64, n: u64| if n == 0 { f64::NAN } else { v / n as f64 };
        let (real_ally, real_enemy) = s.real_at_same_timesteps();
        [
            ("iie_init_ally_health", per(s.ally_health, s.count)),
            ("iie_init_enemy_health", per(s.enemy_health, s.count)),
            (
                "iie_init_ally_enemy_distance",
                per(s.distance, s.distance_count),
            ),
            ("iie_real_ally_health_same_t", real_ally),
            ("iie_real_enemy_health_same_t", real_enemy),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::episode::EpisodeShape;
    use iie_framework::spec::FeatureKind;

    #[test]
    fn reads_health_and_distance_at_the_first_real_state() {
        let unit = FeatureKind::Continuous {
            low: -1.0,
            high: 1.0,
        };
        let mut layout = StateLayout::new();
        for side in ["ally", "enemy"] {
            for f in ["health", "x", "y"] {
                layout.push(format!("{side}[0].{f}"), 1, unit);
            }
        }
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 6,
            n_actions: 1,
            max_len: 4,
        };
        let imagined_state = [9.0; 6];
        let mut e = Episode::new(shape, &[0.0], &imagined_state, &[true]);
        e.push(
            &[0],
            0.0,
            false,
            false,
            &[0.0],
            &[0.5, 0.0, 0.0, 1.0, 0.3, 0.4],
            &[true],
        );
        e.imagined[0] = true;
        let mut s = InitStats::default();
        s.observe(&layout, &e);
        let row = s.take_row();
        assert_eq!(row[0], ("iie_init_ally_health", 0.5));
        assert_eq!(row[1].1, 1.0);
        assert!((row[2].1 - 0.5).abs() < 1e-6, "{row:?}");
        assert!(s.take_row()[0].1.is_nan(), "taken");
        let mut none = InitStats::default();
        none.observe(&StateLayout::new(), &e);
        assert!(none.take_row()[0].1.is_nan(), "no ally groups, no values");
        // the reference: real episodes at the initialised states' timestep (t = 1 here)
        let mut real = e.clone();
        real.imagined[0] = false;
        real.state[..6].copy_from_slice(&[0.9, 0.0, 0.0, 0.2, 0.0, 0.0]);
        s.observe_real(&layout, &real);
        let mut later = real.clone();
        later.state[6..].copy_from_slice(&[0.1, 0.0, 0.0, 0.7, 0.0, 0.0]);
        s.observe_real(&layout, &later);
        s.observe(&layout, &e);
        let row = s.take_row();
        assert_eq!(row[3].0, "iie_real_ally_health_same_t");
        assert!(
            (row[3].1 - 0.3).abs() < 1e-6,
            "mean of 0.5 and 0.1 at t = 1: {row:?}"
        );
        assert!((row[4].1 - 0.85).abs() < 1e-6, "{row:?}");
    }
}
