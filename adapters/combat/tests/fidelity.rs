//! The paper's phenomena show up: focus fire beats the built-in AI on 3m where random play
//! almost never wins; on 2m_vs_1z kiting wins and standing still loses; a medivac keeps MMM's
//! units alive longer; focus fire wins the MMM mirror match (it lost every one while the enemy
//! medivac revived kills) and finds the static spine crawler of 2s_vs_1sc.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::audit::audit;
use iie_combat::policies::{ScriptedPolicy, Tactic};
use iie_combat::{CombatConfig, CombatEnv};
use iie_framework::prelude::*;

const EPISODES: u64 = 40;

fn env(map: &str) -> CombatEnv {
    CombatConfig::new(map).build_env().unwrap()
}

fn win_rate(map: &str, make: impl Fn(&CombatEnv, u64) -> ScriptedPolicy) -> f64 {
    let mut env = env(map);
    let mut wins = 0;
    for seed in 0..EPISODES {
        let mut policy = make(&env, seed);
        if rollout(&mut env, &mut policy, seed, false).unwrap().won {
            wins += 1;
        }
    }
    let rate = wins as f64 / EPISODES as f64;
    eprintln!("{map}: win rate {rate:.3}");
    rate
}

#[test]
fn focus_fire_beats_the_ai_on_3m_and_random_almost_never_wins() {
    let focus = win_rate("3m", |e, _| ScriptedPolicy::focus_fire(e));
    let random = win_rate("3m", ScriptedPolicy::random);
    eprintln!("3m focus fire {focus}, random {random}");
    assert!(focus >= 0.6, "focus fire wins {focus}");
    assert!(random <= 0.1, "random wins {random}");
}

#[test]
fn kiting_wins_2m_vs_1z_and_standing_still_loses() {
    let kite = win_rate("2m_vs_1z", |e, _| ScriptedPolicy::kiting(e));
    let stand = win_rate("2m_vs_1z", |e, _| ScriptedPolicy::stand(e));
    let focus = win_rate("2m_vs_1z", |e, _| ScriptedPolicy::focus_fire(e));
    eprintln!("2m_vs_1z kite {kite}, stand {stand}, focus fire {focus}");
    assert!(kite >= 0.8, "kiting wins {kite}");
    assert_eq!(stand, 0.0, "standing still wins {stand}");
}

/// Mean step of the first allied death (episode length if nobody died) and mean allied
/// unit-steps alive, with or without the allied medivac (removed through reset_to).
fn mmm_survival(with_medivac: bool) -> (f64, f64, f64) {
    let mut env = env("MMM");
    let (mut first_death, mut alive_steps, mut wins) = (0.0, 0.0, 0.0);
    for seed in 0..EPISODES {
        env.reset(seed).unwrap();
        if !with_medivac {
            let mut target = env.snapshot();
            // Slot 0 is the allied medivac: hp fraction 0 removes it.
            assert!(env.world().units[0].kind.is_healer());
            target.values[0] = 0.0;
            env.reset_to(&target).unwrap();
        }
        let mut policy = ScriptedPolicy::new(&env, Tactic::FocusFire, 0);
        let mut actions = vec![0; env.spec().n_agents];
        let mut first = None;
        loop {
            policy.act(env.obs(), env.avail_actions(), false, &mut actions);
            let r = env.step(&actions).unwrap();
            // Fighting units only: the medivac itself is not counted.
            let fighting = (1..10).filter(|&a| env.agent_alive(a)).count();
            alive_steps += fighting as f64;
            if first.is_none() && fighting < 9 {
                first = Some(env.timestep());
            }
            if r.done() {
                wins += f64::from(u8::from(r.won));
                break;
            }
        }
        first_death += first.unwrap_or(env.timestep()) as f64;
    }
    let n = EPISODES as f64;
    (first_death / n, alive_steps / n, wins / n)
}

#[test]
fn a_medivac_prolongs_survival_on_mmm() {
    let with = mmm_survival(true);
    let without = mmm_survival(false);
    eprintln!("MMM (first death step, unit-steps alive, win rate): with medivac {with:?}, without {without:?}");
    assert!(with.0 > without.0, "first death {with:?} vs {without:?}");
    assert!(
        with.1 > 1.1 * without.1,
        "unit-steps alive {with:?} vs {without:?}"
    );
}

#[test]
fn focus_fire_wins_most_mmm_mirror_matches_and_kills_most_enemies() {
    let row = audit("MMM", "focus_fire", Tactic::FocusFire, EPISODES).unwrap();
    eprintln!("{row:?}");
    assert!(row.win_rate >= 0.55, "{row:?}");
    assert!(row.enemies_killed >= 7.0, "{row:?}");
    // Standing still loses: the edge is the tactic's, not the map's.
    let stand = audit("MMM", "stand", Tactic::Stand, EPISODES).unwrap();
    assert!(stand.win_rate <= 0.1, "{stand:?}");
}

#[test]
fn focus_fire_goes_looking_for_a_static_enemy_out_of_sight() {
    // The spine crawler never moves and starts out of sight: waiting in place times out.
    let row = audit("2s_vs_1sc", "focus_fire", Tactic::FocusFire, 10).unwrap();
    eprintln!("{row:?}");
    assert!(row.win_rate >= 0.8, "{row:?}");
    assert!(row.length < 150.0, "{row:?}");
}
