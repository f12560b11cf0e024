//! `CombatEnv`: the simulator behind the framework's environment trait.

use std::sync::Arc;

use iie_framework::encoder::{ResetTarget, StateResetEncoder};
use iie_framework::env::{Capabilities, Metrics, ResettableMultiAgentEnv, StepResult};
use iie_framework::env_core::EnvCore;
use iie_framework::error::{Error, Result};
use iie_framework::reset_support::{Fidelity, ResetSupport};
use iie_framework::spec::EnvSpec;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::encoder::{
    apply_hidden, draw_enemy_cooldowns, write_hidden, CombatEncoder, Scenario, DEAD_BELOW_HP,
};
use crate::map::MapSpec;
use crate::obs::{Layout, TimestepFeatures, FIRST_TARGET, MOVE_DIRS, NOOP, STOP};
use crate::reward::{max_return, RewardMode, RewardTracker, MAX_RETURN};
use crate::sim::{Order, World, MOVE_AMOUNT};

/// State round trips lose at most float rounding (hp fraction -> hp -> hp fraction).
pub const RESET_TOLERANCE: f32 = 1e-5;
/// Mixed into the reset seed for `reset_to`'s draws.
const RESET_TO_STREAM: u64 = 0x05ee_d0f7_e5e7_u64;

#[derive(Debug, Clone)]
pub struct CombatEnv {
    scenario: Arc<Scenario>,
    core: EnvCore,
    encoder: CombatEncoder,
    pub(crate) world: World,
    reward: RewardTracker,
    last_actions: Vec<usize>,
    /// The seed of the last `reset`: `reset_to` draws what the state lacks from it.
    seed: u64,
}

impl CombatEnv {
    /// `episode_limit` overrides the map's.
    pub fn new(map: MapSpec, reward: RewardMode, episode_limit: Option<usize>) -> Result<Self> {
        Self::with_options(map, reward, episode_limit, TimestepFeatures::default())
    }

    /// [`Self::new`]; `timesteps` says whether the state and the observations end with the
    /// timestep as a fraction of the limit (SMAC's `state_timestep_number`,
    /// `obs_timestep_number`).
    pub fn with_options(
        map: MapSpec,
        reward: RewardMode,
        episode_limit: Option<usize>,
        timesteps: TimestepFeatures,
    ) -> Result<Self> {
        let limit = episode_limit.unwrap_or(map.episode_limit);
        if limit == 0 {
            return Err(Error::Config {
                field: "episode_limit".into(),
                reason: "must be positive".into(),
            });
        }
        let scenario = Arc::new(Scenario::with_timesteps(map, timesteps, limit));
        let l = &scenario.layout;
        let spec = EnvSpec {
            name: format!("combat/{}", scenario.map.name),
            n_agents: l.n_allies,
            obs_dim: l.obs_dim,
            state_dim: l.state_dim,
            n_actions: l.n_actions,
            episode_limit: limit,
            noop_action: Some(NOOP),
            return_bounds: (0.0, spec_max_return(&scenario.map, reward)),
            state_layout: scenario.state_layout.clone(),
        };
        spec.validate().map_err(|reason| Error::Config {
            field: "map".into(),
            reason,
        })?;
        let n = scenario.n_units();
        let mut world = World::new(
            scenario.map.terrain.clone(),
            n,
            l.n_allies,
            scenario.map.ally_start,
        );
        world.ai_goal_follows_allies = scenario.map.is_procedural();
        Ok(Self {
            encoder: CombatEncoder::new(scenario.clone()),
            reward: RewardTracker::new(reward, l.n_enemies),
            last_actions: vec![usize::MAX; l.n_allies],
            seed: 0,
            world,
            core: EnvCore::new(spec),
            scenario,
        })
    }

    pub fn map(&self) -> &MapSpec {
        &self.scenario.map
    }

    pub fn layout(&self) -> &Layout {
        &self.scenario.layout
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The full state: the SMAC state followed by every hidden variable, so `reset_to`
    /// continues exactly as this env would.
    pub fn snapshot(&self) -> ResetTarget {
        let mut values = self.core.state.clone();
        write_hidden(
            &self.world.units,
            self.world.n_allies,
            &self.reward.low_water,
            &mut values,
        );
        ResetTarget {
            timestep: self.core.timestep(),
            values,
        }
    }

    fn refresh_views(&mut self) {
        self.scenario.layout.write_views(
            &self.world,
            &self.last_actions,
            self.core.timestep(),
            &mut self.core.obs,
            &mut self.core.state,
            &mut self.core.avail,
        );
    }

    fn set_orders(&mut self, actions: &[usize]) {
        let na = self.world.n_allies;
        for (i, &a) in actions.iter().enumerate() {
            let u = self.world.units[i];
            self.world.orders[i] = match a {
                NOOP | STOP => Order::Idle,
                2..=5 => {
                    let (dx, dy) = MOVE_DIRS[a - 2];
                    Order::Move {
                        x: u.x + dx * MOVE_AMOUNT,
                        y: u.y + dy * MOVE_AMOUNT,
                    }
                }
                _ if u.kind.is_healer() => Order::Heal(a - FIRST_TARGET),
                _ => Order::Attack(na + a - FIRST_TARGET),
            };
        }
    }

    fn outcome(&self) -> (bool, bool) {
        let (allies, enemies) = self.world.fighting();
        let terminated = allies == 0 || enemies == 0;
        (terminated, allies > 0 && enemies == 0)
    }
}

impl ResettableMultiAgentEnv for CombatEnv {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.seed = seed;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let goal = crate::spawn::spawn(&self.scenario.map, &mut rng, &mut self.world.units);
        self.world.ai_goal = goal;
        self.world.orders.fill(Order::Idle);
        self.world.strikes.clear();
        self.reward.restart(&self.world, None);
        self.last_actions.fill(usize::MAX);
        self.core.start(0, false);
        self.refresh_views();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.core.begin_step(actions)?;
        self.set_orders(actions);
        self.last_actions.copy_from_slice(actions);
        self.world.step();
        let (terminated, won) = self.outcome();
        let mut result = self.core.end_step(terminated);
        result.reward = self.reward.step(&self.world, won).0;
        result.won = won;
        self.refresh_views();
        let na = self.world.n_allies;
        let dead = |units: &[crate::sim::Unit]| units.iter().filter(|u| !u.alive).count() as f64;
        result
            .metrics
            .set("dead_allies", dead(&self.world.units[..na]));
        result
            .metrics
            .set("dead_enemies", dead(&self.world.units[na..]));
        Ok(result)
    }

    /// Dead units on each side after every step (SMAC's `dead_allies` / `dead_enemies`).
    fn metric_names(&self) -> &[&'static str] {
        &["dead_allies", "dead_enemies"]
    }

    /// Mean ally and enemy health and the mean distance of alive ally-enemy pairs (see
    /// [`crate::summary`]).
    fn state_summary_names(&self) -> &[&'static str] {
        &crate::summary::SUMMARY_NAMES
    }

    fn state_summary(&self, state: &[f32]) -> Metrics {
        crate::summary::state_summary(&self.scenario.layout, state)
    }

    fn agent_alive(&self, agent: usize) -> bool {
        agent < self.world.n_allies && self.world.units[agent].alive
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            // The SMAC state omits enemy cooldowns, AI targets and shield timers, so the same
            // state vector can continue differently; `snapshot()` targets carry them.
            deterministic_transitions: false,
            render: true,
        }
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }

    fn render_svg(&self) -> Option<String> {
        if !self.core.started() {
            return None;
        }
        Some(crate::render::svg(self))
    }
}

impl ResetSupport for CombatEnv {
    fn fidelity(&self) -> Fidelity {
        Fidelity::Exact {
            tolerance: RESET_TOLERANCE,
        }
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        let state_dim = self.core.spec().state_dim;
        let full = state_dim + self.scenario.hidden_len();
        if target.values.len() != state_dim && target.values.len() != full {
            return Err(Error::InvalidTarget {
                reason: format!(
                    "{} values; expected the state ({state_dim}) or a snapshot ({full})",
                    target.values.len()
                ),
            });
        }
        self.core.check_target_timestep(target)?;
        // Re-decoding guards against hand-made targets that skipped the encoder. A snapshot's
        // hidden hp says who is alive, so its state part keeps units below 1 hp.
        let snapshot = target.values.len() == full;
        let dead_below = if snapshot { 0.0 } else { DEAD_BELOW_HP };
        let checked = self
            .encoder
            .decode_with(&target.values[..state_dim], dead_below)?;
        let (mut units, last) = self
            .encoder
            .units_from_state(&checked.target.values, dead_below);
        // A stream of its own, so the draw does not repeat the spawn's first numbers.
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ RESET_TO_STREAM);
        draw_enemy_cooldowns(&mut units, self.world.n_allies, &mut rng);
        let low_water = if snapshot {
            let low = apply_hidden(
                &mut units,
                self.world.n_allies,
                &target.values[state_dim..],
                &self.scenario.map,
            )
            .map_err(|reason| Error::InvalidTarget { reason })?;
            Some(low)
        } else {
            None
        };
        self.world.units.clear();
        self.world.units.extend_from_slice(&units);
        self.world.orders.fill(Order::Idle);
        self.world.strikes.clear();
        self.world.ai_goal = self.scenario.map.ally_start;
        if self.world.ai_goal_follows_allies {
            // Recomputed from the allies at the next step.
            self.world.ai_goal = (
                self.scenario.map.width / 2.0,
                self.scenario.map.height / 2.0,
            );
        }
        self.reward.restart(&self.world, low_water.as_deref());
        self.last_actions.copy_from_slice(&last);
        let over = self.outcome().0;
        self.core.start(target.timestep, over);
        self.refresh_views();
        Ok(())
    }
}

/// The spec's upper return bound: exact on fixed rosters; procedural rosters draw their units
/// per episode, so they keep the dense bound (20), which no sparse return exceeds.
fn spec_max_return(map: &MapSpec, reward: RewardMode) -> f32 {
    match &map.roster {
        crate::map::Roster::Fixed { enemies, .. } => max_return(
            reward,
            enemies.iter().map(|k| k.stats().hp + k.stats().shield),
        ),
        crate::map::Roster::Procedural(_) => MAX_RETURN,
    }
}
