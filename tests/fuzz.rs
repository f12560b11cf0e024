//! Bounded fuzzing (issue 21): every decoder of outside input gets arbitrary bytes or numbers
//! and must answer with a value or an error, never a panic. proptest shrinks any failure to a
//! small case and prints it. Cases per target: `FUZZ_CASES` (default 256), so CI stays fast and
//! a longer local run is `FUZZ_CASES=20000 cargo test --test fuzz`.

use proptest::prelude::*;

use iie::framework::episode::EpisodeShape;
use iie::framework::replay::ReplayBuffer;
use iie::pettingzoo::protocol::ObsLayout;
use iie::recipe::Recipe;

fn cases() -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

const VALID: &str = r#"
[env]
kind = "combat"
map = "3m"
reward = "sparse"

[algorithm]
kind = "qmix"
lr = 0.0005

[replay]
batch_size = 32

[iie]
epochs = 5
alpha = { pretrain_steps = 50000, anneal_steps = 50000, start = 1.0, end = 0.5 }

[run]
name = "fuzz"
t_max = 100000
"#;

/// Any float, NaN and infinities included, with ordinary values most of the time.
fn float() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -2.0f32..2.0,
        1 => proptest::num::f32::ANY,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(-1e30f32),
    ]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn recipe_parsing_never_panics_on_arbitrary_text(text in "\\PC{0,300}") {
        let _ = Recipe::parse("fuzz.toml", &text, &[]);
    }

    #[test]
    fn recipe_parsing_never_panics_on_a_mutated_recipe(
        at in 0usize..VALID.len(),
        cut in 0usize..40,
        insert in "[\\[\\]=\"a-z0-9._{}, \\n-]{0,12}",
    ) {
        let at = (0..=at).rev().find(|&i| VALID.is_char_boundary(i)).unwrap_or(0);
        let end = (at + cut).min(VALID.len());
        let end = (end..=VALID.len()).find(|&i| VALID.is_char_boundary(i)).unwrap_or(VALID.len());
        let text = format!("{}{}{}", &VALID[..at], insert, &VALID[end..]);
        let _ = Recipe::parse("fuzz.toml", &text, &[]);
    }

    #[test]
    fn overrides_never_panic(key in "[a-z_.]{0,20}", value in "\\PC{0,20}") {
        let _ = Recipe::parse("fuzz.toml", VALID, &[format!("{key}={value}")]);
        let _ = Recipe::parse("fuzz.toml", VALID, &[value]);
    }

    #[test]
    fn replay_decoding_never_panics_and_bad_buffers_fail_their_check(
        bytes in proptest::collection::vec(any::<u8>(), 0..400),
    ) {
        let shape = EpisodeShape { n_agents: 2, obs_dim: 3, state_dim: 4, n_actions: 5, max_len: 11 };
        if let Ok(buffer) = bincode::deserialize::<ReplayBuffer>(&bytes) {
            if buffer.check(&shape).is_ok() {
                // A buffer that passes its check can be used without panicking.
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                let _ = buffer.sample_n(1, &mut rng);
            }
        }
    }

    #[test]
    fn a_mutated_replay_file_never_panics(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = valid_replay_bytes();
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        if let Ok(buffer) = bincode::deserialize::<ReplayBuffer>(&bytes) {
            if buffer.check(&replay_shape()).is_ok() {
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                if let Some(batch) = buffer.sample_n(2, &mut rng) {
                    prop_assert_eq!(batch.batch_size, 2);
                }
            }
        }
    }

    #[test]
    fn pettingzoo_observation_frames_never_panic(
        body in proptest::collection::vec(any::<u8>(), 0..120),
        n_agents in 1usize..4,
        obs_dim in 0usize..4,
        state_dim in 0usize..4,
        n_actions in 1usize..4,
    ) {
        let layout = ObsLayout { n_agents, obs_dim, state_dim, n_actions };
        let mut obs = vec![0.0; n_agents * obs_dim];
        let mut state = vec![0.0; state_dim];
        let mut alive = vec![false; n_agents];
        let mut avail = vec![false; n_agents * n_actions];
        let _ = layout.decode(&body, &mut obs, &mut state, &mut alive, &mut avail, "fuzz");
        // Frames of exactly the right length exercise the field decoding too.
        let mut sized = body.clone();
        sized.resize(layout.body_len(), 0);
        let _ = layout.decode(&sized, &mut obs, &mut state, &mut alive, &mut avail, "fuzz");
    }
}

fn replay_shape() -> EpisodeShape {
    EpisodeShape {
        n_agents: 2,
        obs_dim: 3,
        state_dim: 4,
        n_actions: 5,
        max_len: 11,
    }
}

/// A small buffer of three real episodes, serialized as checkpoints write it.
fn valid_replay_bytes() -> Vec<u8> {
    use iie::framework::episode::Episode;
    use iie::framework::replay::ReplayConfig;
    let shape = replay_shape();
    let mut buffer = ReplayBuffer::new(ReplayConfig {
        capacity: 4,
        batch_size: 2,
    });
    for len in [2usize, 3, 4] {
        let mut e = Episode::new(shape, &[0.5; 6], &[0.1; 4], &[true; 10]);
        for t in 0..len {
            e.push(
                &[t % 5, 1],
                1.0,
                t + 1 == len,
                false,
                &[0.5; 6],
                &[0.1; 4],
                &[true; 10],
            );
        }
        buffer.insert(e);
    }
    bincode::serialize(&buffer).expect("serializes")
}

/// Every built-in env's encoder: arbitrary state vectors (of the right length and of wrong
/// ones) decode to a target or an error.
fn decode_never_panics(kind: &str, extra: &str) {
    let text = format!("[env]\nkind = \"{kind}\"\n{extra}\n[algorithm]\nkind = \"qmix\"\n");
    let (recipe, _) = Recipe::parse("fuzz.toml", &text, &[]).expect("env recipe");
    let mut env = recipe.env.build(0).expect("env builds");
    let n = env.spec().state_dim;
    let encoder = env
        .reset_support()
        .expect("built-in envs support reset_to")
        .encoder();
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let lengths = prop_oneof![8 => Just(n), 1 => 0..n + 3];
    let strategy = lengths.prop_flat_map(|len| proptest::collection::vec(float(), len));
    runner
        .run(&strategy, |state| {
            let _ = encoder.decode(&state);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{kind} {extra}: {e}"));
}

#[test]
fn combat_decode_never_panics() {
    for map in ["3m", "MMM2", "2s3z", "3s_vs_5z"] {
        decode_never_panics("combat", &format!("map = \"{map}\""));
    }
}

#[test]
fn predator_prey_decode_never_panics() {
    decode_never_panics("predator_prey", "");
}

#[test]
fn particles_decode_never_panics() {
    decode_never_panics("particles", "scenario = \"spread\"\nn_agents = 3");
}

#[test]
fn mujoco_decode_never_panics() {
    decode_never_panics("mujoco", "scene = \"box_push\"");
}
