use super::*;
use crate::iie::state_generator::toy::{prompt, segments, SPACE};
use iie_framework::episode::Episode;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The toy goal task: the state generators' one-step segments, where the goal decides the
/// action: R = 5 segments take action 1, R = 0 ones action 0, from the same s0.
fn toy_store() -> DemoStore {
    let mut store = DemoStore::new(64);
    for mut s in segments() {
        s.episode.actions[0] = u32::from(s.prompt.return_to_go == 5);
        store.insert(s);
    }
    store
}

fn toy_shape() -> EpisodeShape {
    segments()[0].episode.shape
}

fn policy(seed: i64, config: GcPolicyConfig) -> GcPolicy {
    crate::seeding::with_torch_seed(seed, || {
        GcPolicy::new(
            toy_shape(),
            SPACE,
            PromptAblation::default(),
            config,
            Device::Cpu,
        )
    })
    .expect("gc policy")
}

fn greedy() -> GcPolicyConfig {
    GcPolicyConfig {
        action_choice: ActionChoice::Greedy,
        batch_size: 32,
        ..GcPolicyConfig::default()
    }
}

fn act(p: &GcPolicy, r: usize, avail: &[bool], rng: &mut ChaCha8Rng) -> usize {
    let mut actions = [0];
    let s0 = segments()[0].episode.state_at(0).to_vec();
    p.act(
        &PromptCursor::new(&prompt(r)),
        &s0,
        avail,
        rng,
        &mut actions,
    )
    .expect("act");
    actions[0]
}

#[test]
fn inputs_and_logits_have_one_row_per_transition_and_agent() {
    let shape = EpisodeShape {
        n_agents: 3,
        obs_dim: 2,
        state_dim: 5,
        n_actions: 4,
        max_len: 10,
    };
    let p = GcPolicy::new(
        shape,
        SPACE,
        PromptAblation::default(),
        GcPolicyConfig::default(),
        Device::Cpu,
    )
    .expect("policy");
    let x = p.inputs(&[0.5; 10], &[[0.1, 0.2, 0.3]; 2]);
    assert_eq!(x.size(), [6, 5 + 3 + 3]);
    let row = crate::tensors::to_vec(&x.get(4));
    assert_eq!(
        &row[5..],
        &[0.1, 0.2, 0.3, 0.0, 1.0, 0.0],
        "goal, then agent 1"
    );
    assert_eq!(p.logits(&x).size(), [6, 4]);
    assert_eq!(p.walk_cap(), 9, "E_max - 1 at the default fraction");
}

#[test]
fn hindsight_goals_label_every_step_with_the_end_states_prompt() {
    let store = toy_store();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = SPACE;
    let t = sample_transitions(
        &store,
        &InfluenceScale::default(),
        &space,
        &PromptAblation::default(),
        64,
        &mut rng,
    )
    .expect("transitions");
    assert_eq!((t.len, t.goals.len(), t.actions.len()), (64, 64, 64));
    for (g, &a) in t.goals.iter().zip(&t.actions) {
        // T = 1 of 10; R = 5 or 0 of 20; the action follows R.
        assert_eq!(g[0], 0.1);
        assert_eq!(a, i64::from(g[1] > 0.0), "{g:?}");
    }
    assert!(sample_transitions(
        &DemoStore::new(4),
        &InfluenceScale::default(),
        &space,
        &PromptAblation::default(),
        8,
        &mut rng
    )
    .is_none());
}

#[test]
fn cross_entropy_falls_and_the_goal_steers_the_action() {
    let mut p = policy(0, greedy());
    let store = toy_store();
    let scale = InfluenceScale::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let space = SPACE;
    let ablation = PromptAblation::default();
    let batch = sample_transitions(&store, &scale, &space, &ablation, 64, &mut rng).unwrap();
    let ce = |p: &GcPolicy| f64::try_from(&p.loss(&batch)).unwrap();
    let first = ce(&p);
    p.train_env_steps(300, &store, &scale, &mut rng)
        .expect("steps");
    let last = ce(&p);
    assert!(last < first * 0.2, "cross-entropy {first} -> {last}");
    let row = p.take_row();
    assert!(row[0] < first, "the window's mean {}", row[0]);
    assert_eq!(row[1], 300.0, "one gradient step per env step");
    let all = [true, true];
    assert_eq!(act(&p, 5, &all, &mut rng), 1);
    assert_eq!(act(&p, 0, &all, &mut rng), 0);
}

#[test]
fn masked_actions_are_never_chosen_greedy_or_sampled() {
    for choice in [ActionChoice::Greedy, ActionChoice::Sample] {
        let mut p = policy(
            0,
            GcPolicyConfig {
                action_choice: choice,
                ..greedy()
            },
        );
        let store = toy_store();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        p.train_env_steps(100, &store, &InfluenceScale::default(), &mut rng)
            .expect("train");
        // The goal asks for action 1; only 0 is allowed.
        for _ in 0..200 {
            assert_eq!(act(&p, 5, &[true, false], &mut rng), 0, "{choice:?}");
        }
        let mut actions = [0];
        let e = p
            .act(
                &PromptCursor::new(&prompt(5)),
                &[0.5, 0.0],
                &[false, false],
                &mut rng,
                &mut actions,
            )
            .unwrap_err();
        assert!(e.contains("no available action"), "{e}");
        let e = p
            .act(
                &PromptCursor::new(&prompt(5)),
                &[0.5],
                &[true, true],
                &mut rng,
                &mut actions,
            )
            .unwrap_err();
        assert!(e.contains("1 features"), "{e}");
    }
}

#[test]
fn goals_come_from_the_archive_within_the_walk_cap() {
    let mut p = policy(
        0,
        GcPolicyConfig {
            archive: 2,
            max_walk_fraction: 0.3,
            ..GcPolicyConfig::default()
        },
    );
    let store = toy_store();
    let scale = InfluenceScale::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    assert_eq!(
        p.choose_goal(&store, &scale, &mut rng),
        None,
        "empty archive"
    );
    let segs = segments();
    p.offer(&segs[..3]);
    assert_eq!(p.archive.len(), 2, "capacity");
    let goal = p.choose_goal(&store, &scale, &mut rng).expect("a goal");
    assert_eq!(goal.timestep_to_go, 1);
    assert_eq!(p.walk_cap(), 3);
    // A goal beyond the cap is never drawn.
    let mut far = segs[0].clone();
    far.prompt.timestep_to_go = 4;
    far.end_influence = 9.0;
    p.offer(&[far.clone(), far]);
    assert_eq!(p.choose_goal(&store, &scale, &mut rng), None);
    // An empty segment offers nothing.
    let empty = iie_framework::iie::Segment {
        episode: Episode::new(toy_shape(), &[0.0], &[0.5, 0.0], &[true, true]),
        ..segs[0].clone()
    };
    p.offer(&[empty]);
    assert_eq!(p.archive.len(), 2);
}

#[test]
fn a_seed_gives_the_same_run_and_a_checkpoint_continues_it_exactly() {
    // libtorch's thread count is process-global and other tests set it to 1: a run that
    // starts on the default and finishes on 1 thread reduces in another order.
    crate::init_torch_threads();
    let store = toy_store();
    let scale = InfluenceScale::default();
    // The two runs start from the same weights copied through a checkpoint, not rebuilt from
    // the seed: other tests in this binary draw from libtorch's global generator without the
    // seeding lock (`randn`, `manual_seed`) and can land inside a locked build; a rebuilt
    // network once came out different that way in CI (2026-12-23).
    let config = GcPolicyConfig {
        batch_size: 16,
        ..GcPolicyConfig::default()
    };
    let init = tempfile::tempdir().expect("tempdir");
    policy(7, config.clone())
        .save(init.path(), "init")
        .expect("save");
    let run = |steps: usize| {
        let mut p = policy(123, config.clone());
        p.load(init.path(), "init").expect("load");
        p.offer(&segments());
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        p.train_env_steps(steps, &store, &scale, &mut rng)
            .expect("train");
        (p, rng)
    };
    let (mut a, mut rng_a) = run(20);
    let (mut b, _) = run(20);
    let row = |p: &mut GcPolicy| format!("{:?}", p.take_row());
    assert_eq!(row(&mut a), row(&mut b));
    let dir = tempfile::tempdir().expect("tempdir");
    a.train_env_steps(3, &store, &scale, &mut rng_a)
        .expect("train");
    a.save(dir.path(), "gc").expect("save");
    let mut restored = policy(
        123,
        GcPolicyConfig {
            batch_size: 16,
            ..GcPolicyConfig::default()
        },
    );
    restored.load(dir.path(), "gc").expect("load");
    assert_eq!(restored.archive, a.archive);
    let mut rng_b = rng_a.clone();
    a.train_env_steps(5, &store, &scale, &mut rng_a)
        .expect("train");
    restored
        .train_env_steps(5, &store, &scale, &mut rng_b)
        .expect("train");
    assert_eq!(
        row(&mut a),
        row(&mut restored),
        "window, counters, weights and Adam"
    );
    let all = [true, true];
    assert_eq!(
        act(&a, 5, &all, &mut rng_a),
        act(&restored, 5, &all, &mut rng_b)
    );
}

#[test]
fn a_corrupt_archive_is_refused_on_load() {
    let mut p = policy(0, GcPolicyConfig::default());
    p.offer(&segments());
    let dir = tempfile::tempdir().expect("tempdir");
    p.save(dir.path(), "gc").expect("save");
    let path = dir.path().join("gc_window.json");
    let text = std::fs::read_to_string(&path).expect("json");
    // Drop one feature of the first archived state.
    let broken = text.replacen("\"state\":[0.1,-1.5]", "\"state\":[0.1]", 1);
    assert_ne!(broken, text, "{text}");
    std::fs::write(&path, broken).expect("write");
    let e = p.load(dir.path(), "gc").unwrap_err().to_string();
    assert!(
        e.contains("GC-policy archive") && e.contains("state features"),
        "{e}"
    );
    std::fs::write(&path, "{").expect("write");
    assert!(p.load(dir.path(), "gc").is_err());
}

#[test]
fn bad_settings_are_refused_with_the_key_and_the_allowed_range() {
    let check = |config: GcPolicyConfig, key: &str, allowed: &str| {
        let e = config.validate().unwrap_err().to_string();
        assert!(
            e.contains(&format!("iie.gc_policy.{key}")) && e.contains(allowed),
            "{e}"
        );
    };
    let d = GcPolicyConfig::default;
    assert!(d().validate().is_ok());
    check(
        GcPolicyConfig {
            hidden: vec![],
            ..d()
        },
        "hidden",
        "at least one",
    );
    check(
        GcPolicyConfig {
            hidden: vec![256, 0],
            ..d()
        },
        "hidden",
        "1..=65536",
    );
    check(
        GcPolicyConfig {
            lr: f64::NAN,
            ..d()
        },
        "lr",
        "> 0",
    );
    check(
        GcPolicyConfig {
            batch_size: 0,
            ..d()
        },
        "batch_size",
        "1..=",
    );
    check(GcPolicyConfig { archive: 0, ..d() }, "archive", "1..=");
    check(
        GcPolicyConfig {
            max_walk_fraction: 1.5,
            ..d()
        },
        "max_walk_fraction",
        "(0, 1]",
    );
    let e = toml::from_str::<GcPolicyConfig>("hiden = [1]").unwrap_err();
    assert!(e.to_string().contains("hidden"), "{e}");
    let e = toml::from_str::<GcPolicyConfig>("action_choice = \"best\"").unwrap_err();
    assert!(e.to_string().contains("greedy"), "{e}");
    let e = GcPolicy::new(
        toy_shape(),
        SPACE,
        PromptAblation::default(),
        GcPolicyConfig { lr: -1.0, ..d() },
        Device::Cpu,
    )
    .unwrap_err();
    assert!(e.contains("iie.gc_policy.lr"), "{e}");
}
