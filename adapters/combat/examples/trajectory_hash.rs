//! Fingerprints of random-play trajectories on every map (obs, state, masks, rewards), to check
//! that a speed change keeps behaviour bit for bit:
//! `cargo run --release -p iie-combat --example trajectory_hash -- [steps]`.

use iie_combat::CombatConfig;
use iie_framework::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// FNV-1a over 32-bit words.
fn mix(h: &mut u64, word: u32) {
    for b in word.to_le_bytes() {
        *h ^= u64::from(b);
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

fn main() -> anyhow::Result<()> {
    let steps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(3_000);
    for map in iie_combat::map_names() {
        let mut env = CombatConfig::new(&map).build_env()?;
        let n = env.spec().n_agents;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut actions = vec![0usize; n];
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut seed = 0;
        env.reset(seed)?;
        for _ in 0..steps {
            for (a, slot) in actions.iter_mut().enumerate() {
                *slot = sample_available(env.agent_avail(a), &mut rng);
            }
            let r = env.step(&actions)?;
            mix(&mut h, r.reward.to_bits());
            mix(&mut h, u32::from(r.terminated) | u32::from(r.won) << 1);
            for v in env.obs().iter().chain(env.state()) {
                mix(&mut h, v.to_bits());
            }
            for &m in env.avail_actions() {
                mix(&mut h, u32::from(m));
            }
            if r.done() {
                seed += 1;
                env.reset(seed)?;
            }
        }
        println!("{map} {h:016x} episodes {seed}");
    }
    Ok(())
}
