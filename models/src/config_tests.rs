//! The learner tables' unit tests: refusals by field, defaults, every listed kind.

use super::*;

#[test]
fn non_finite_and_out_of_range_numbers_are_refused_by_field() {
    type Edit = fn(&mut LearnerConfig);
    let cases: [(&str, Edit); 10] = [
        ("algorithm.lr", |c| c.algorithm.lr = f64::NAN),
        ("algorithm.lr", |c| c.algorithm.lr = f64::INFINITY),
        ("algorithm.grad_clip", |c| c.algorithm.grad_clip = f64::NAN),
        ("algorithm.grad_clip", |c| c.algorithm.grad_clip = -1.0),
        ("algorithm.rms_eps", |c| c.algorithm.rms_eps = -1.0),
        ("algorithm.rms_alpha", |c| c.algorithm.rms_alpha = 5.0),
        ("algorithm.gamma", |c| c.algorithm.gamma = f64::NAN),
        ("model.rnn_hidden", |c| c.model.rnn_hidden = MAX_WIDTH + 1),
        ("model.mixing_embed", |c| c.model.mixing_embed = 0),
        ("replay.batch_size", |c| c.batch_size = 0),
    ];
    for (field, edit) in cases {
        let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
        edit(&mut c);
        match c.validate() {
            Err(ModelError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected a config error, got {other:?}"),
        }
    }
    assert!(LearnerConfig::new(AlgorithmKind::Qmix).validate().is_ok());
}

#[test]
fn a_batch_larger_than_the_buffer_is_refused_naming_both() {
    let r = ReplaySettings {
        buffer_size: 10,
        batch_size: 11,
        ..Default::default()
    };
    let e = r.validate().unwrap_err().to_string();
    assert!(
        e.contains("`replay.batch_size`") && e.contains("replay.buffer_size"),
        "{e}"
    );
    assert!(ReplaySettings::default().validate().is_ok());
}

#[test]
fn epsilon_decays_linearly_then_holds() {
    let s = EpsilonSchedule::default();
    assert_eq!(s.at(0), 1.0);
    assert!((s.at(25_000) - 0.525).abs() < 1e-12);
    assert!((s.at(50_000) - 0.05).abs() < 1e-12);
    assert!((s.at(1_000_000) - 0.05).abs() < 1e-12);
    let flat = EpsilonSchedule {
        anneal_steps: 0,
        ..s
    };
    assert_eq!(flat.at(0), 0.05);
}

#[test]
fn defaults_are_pymarl_qmix() {
    let c = AlgorithmConfig::new(AlgorithmKind::Qmix);
    assert_eq!((c.lr, c.rms_alpha, c.rms_eps), (5e-4, 0.99, 1e-5));
    assert_eq!((c.gamma, c.grad_clip), (0.99, 10.0));
    assert_eq!(c.target_update_episodes, 200);
    assert!(c.validate().is_ok());
    let m = ModelConfig::default();
    assert_eq!(
        (m.rnn_hidden, m.mixing_embed, m.hypernet_embed),
        (64, 32, 64)
    );
    let r = ReplaySettings::default();
    assert_eq!(
        (r.buffer_size, r.batch_size, r.save_replay),
        (5000, 32, true)
    );
    assert_eq!(
        c.truncation,
        Truncation::Bootstrap,
        "pymarl bootstraps at the limit"
    );
    let bad = AlgorithmConfig { gamma: 1.5, ..c };
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("algorithm.gamma"));
}

#[test]
fn every_listed_kind_parses_and_weighted_settings_are_checked() {
    use serde::de::{value::Error, IntoDeserializer};
    let parsed: Vec<AlgorithmKind> = AlgorithmKind::ALL
        .iter()
        .map(|name| {
            AlgorithmKind::deserialize(IntoDeserializer::<Error>::into_deserializer(*name))
                .unwrap_or_else(|e| panic!("{name}: {e}"))
        })
        .collect();
    use AlgorithmKind::*;
    assert_eq!(parsed, [Qmix, Vdn, CwQmix, OwQmix, Qplex, Mappo, Ippo]);
    let weighted: Vec<bool> = parsed.iter().map(|k| k.is_weighted()).collect();
    assert_eq!(weighted, [false, false, true, true, false, false, false]);
    let on_policy: Vec<bool> = parsed.iter().map(|k| k.is_on_policy()).collect();
    assert_eq!(on_policy, [false, false, false, false, false, true, true]);
    // `name` is serde's name, and `from_name` its inverse.
    for (kind, name) in parsed.iter().zip(AlgorithmKind::ALL) {
        assert_eq!(kind.name(), name);
        assert_eq!(AlgorithmKind::from_name(name), Some(*kind));
    }
    assert_eq!(AlgorithmKind::from_name("qmix2"), None);
    let mut c = AlgorithmConfig::new(AlgorithmKind::CwQmix);
    assert_eq!(c.wqmix_alpha, 0.5);
    assert!(c.validate().is_ok());
    for alpha in [0.0, 1.5, f64::NAN] {
        let e = AlgorithmConfig {
            wqmix_alpha: alpha,
            ..c.clone()
        };
        let msg = e.validate().unwrap_err().to_string();
        assert!(msg.contains("algorithm.wqmix_alpha"), "{alpha}: {msg}");
    }
    c.double_q = false;
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("algorithm.double_q"), "{msg}");
    c.kind = AlgorithmKind::Qmix;
    assert!(c.validate().is_ok(), "qmix may turn double Q off");
    let m = ModelConfig::default();
    assert_eq!((m.central_rnn_hidden, m.central_mixing_embed), (64, 256));
}

#[test]
fn qplex_defaults_are_pymarl2s_and_its_keys_are_checked_by_field() {
    let m = ModelConfig::default();
    assert_eq!(
        (
            m.qplex_adv_hypernet_layers,
            m.qplex_adv_hypernet_embed,
            m.qplex_num_kernel
        ),
        (2, 64, 4)
    );
    assert!(m.qplex_weighted_head && m.qplex_is_minus_one);
    type Edit = fn(&mut LearnerConfig);
    let cases: [(&str, Edit); 6] = [
        ("model.qplex_adv_hypernet_layers", |c| {
            c.model.qplex_adv_hypernet_layers = 0
        }),
        ("model.qplex_adv_hypernet_layers", |c| {
            c.model.qplex_adv_hypernet_layers = 4
        }),
        ("model.qplex_adv_hypernet_embed", |c| {
            c.model.qplex_adv_hypernet_embed = 0
        }),
        ("model.qplex_num_kernel", |c| c.model.qplex_num_kernel = 0),
        ("model.qplex_num_kernel", |c| {
            c.model.qplex_num_kernel = MAX_HEADS + 1
        }),
        ("algorithm.double_q", |c| c.algorithm.double_q = false),
    ];
    for (field, edit) in cases {
        let mut c = LearnerConfig::new(AlgorithmKind::Qplex);
        assert!(c.validate().is_ok());
        edit(&mut c);
        match c.validate() {
            Err(ModelError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected a config error, got {other:?}"),
        }
    }
    // A recipe's unknown [model] key is refused, so a misspelt QPLEX key cannot pass silently.
    let e = toml::from_str::<ModelConfig>("qplex_num_kernels = 4")
        .unwrap_err()
        .to_string();
    assert!(e.contains("qplex_num_kernels"), "{e}");
}

#[test]
fn truncation_parses_by_name_and_an_unknown_one_names_the_choices() {
    let c: AlgorithmConfig = toml::from_str("kind = \"qmix\"\ntruncation = \"terminal\"").unwrap();
    assert_eq!(c.truncation, Truncation::Terminal);
    let e = toml::from_str::<AlgorithmConfig>("kind = \"qmix\"\ntruncation = \"zero\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bootstrap") && e.contains("terminal"), "{e}");
}
