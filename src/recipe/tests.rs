//! Parsing, overrides, locations and the moved keys of the old layout.

use super::*;

const GOOD: &str = "[env]\nkind = \"predator_prey\"\ngrid = 5\n\n[algorithm]\nkind = \"qmix\"\n\n[run]\nt_max = 1000\n";

#[test]
fn parses_overrides_and_resolves_defaults() {
    let (r, resolved) = Recipe::parse(
        "r.toml",
        GOOD,
        &["run.seed=3".into(), "algorithm.lr=0.001".into()],
    )
    .unwrap();
    assert_eq!(r.run.seed, 3);
    assert_eq!(r.algorithm.lr, 0.001);
    assert_eq!(r.run.test_episodes, 32);
    let (again, _) = Recipe::parse("resolved", &resolved, &[]).unwrap();
    assert_eq!(again.run, r.run);
    assert_eq!(again.algorithm, r.algorithm);
    assert_eq!((again.model, again.replay), (r.model, r.replay));
}

#[test]
fn unknown_field_names_file_line_column_and_field() {
    let text = GOOD.replace("t_max = 1000", "t_max = 1000\nt_maks = 5");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!((e.line, e.column), (10, 1), "{e}");
    assert_eq!(e.field, "run.t_maks");
    assert!(
        e.to_string().starts_with("r.toml:10:1: field `run.t_maks`"),
        "{e}"
    );
    assert!(e.message.contains("t_max"), "lists valid fields: {e}");
}

#[test]
fn unknown_env_field_is_located_despite_typetag() {
    let text = GOOD.replace("grid = 5", "grid = 5\ngirdd = 3");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!(e.line, 4, "{e}");
    assert_eq!(e.field, "env.girdd", "{e}");
}

#[test]
fn unknown_kinds_list_the_valid_ones() {
    let e = Recipe::parse("r.toml", &GOOD.replace("\"qmix\"", "\"qmx\""), &[]).unwrap_err();
    assert_eq!(e.field, "algorithm.kind", "{e}");
    assert!(
        e.message.contains("qmix") && e.message.contains("vdn"),
        "{e}"
    );
    assert_eq!(e.line, 6);
    let e = Recipe::parse(
        "r.toml",
        &GOOD.replace("predator_prey", "predatorprey"),
        &[],
    )
    .unwrap_err();
    assert!(e.message.contains("predator_prey"), "{e}");
    assert!(e.to_string().contains("env"), "{e}");
    assert!(env_kinds().contains(&"predator_prey".to_string()));
}

#[test]
fn bad_override_and_bad_value_are_reported() {
    let e = Recipe::parse("r.toml", GOOD, &["run.t_max=lots".into()]).unwrap_err();
    assert!(e.file.contains("--set"), "{e}");
    let e = Recipe::parse("r.toml", GOOD, &["algorithm.gamma=2.0".into()]).unwrap_err();
    assert_eq!(e.field, "algorithm.gamma");
    let e = Recipe::parse("r.toml", GOOD, &["run.t_maks=3".into()]).unwrap_err();
    assert_eq!(e.field, "run.t_maks", "{e}");
    let e = Recipe::parse("r.toml", GOOD, &["nonsense".into()]).unwrap_err();
    assert!(e.message.contains("key=value"));
    let e = Recipe::parse("r.toml", GOOD, &["=5".into()]).unwrap_err();
    assert!(e.message.contains("not a key"), "{e}");
    let e = Recipe::parse("r.toml", GOOD, &["run.seed=99999999999999999999".into()]).unwrap_err();
    assert!(e.message.contains("64-bit integer"), "{e}");
}

#[test]
fn a_misspelt_table_is_named_as_a_table_on_its_line() {
    let text = GOOD.replace("[algorithm]", "[algorithim]");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!(e.field, "algorithim", "{e}");
    assert_eq!(e.line, 5, "{e}");
}

#[test]
fn a_bad_variant_inside_env_points_at_its_own_line() {
    let text = "[env]\nkind = \"combat\"\nmap = \"3m\"\nreward = \"medium\"\n\n[algorithm]\nkind = \"qmix\"\n";
    let e = Recipe::parse("r.toml", text, &[]).unwrap_err();
    assert_eq!(e.line, 4, "{e}");
    assert_eq!(e.field, "env.reward", "{e}");
}

#[test]
fn a_nul_byte_gets_a_message() {
    let e = Recipe::parse("r.toml", &GOOD.replace("grid = 5", "grid = 5\0"), &[]).unwrap_err();
    assert!(!e.message.is_empty(), "{e}");
}

#[test]
fn an_old_layout_key_is_refused_with_its_new_table_and_line() {
    let text = GOOD.replace(
        "kind = \"qmix\"\n",
        "kind = \"qmix\"\nlr = 0.001\nbuffer_size = 100\n",
    );
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!((e.line, e.column), (8, 1), "{e}");
    assert_eq!(e.field, "algorithm.buffer_size");
    assert!(
        e.to_string()
            .starts_with("r.toml:8:1: field `algorithm.buffer_size`: moved to [replay]"),
        "{e}"
    );
    let text = GOOD.replace("kind = \"qmix\"\n", "kind = \"qmix\"\nrnn_hidden = 32\n");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!(
        (e.line, e.field.as_str()),
        (7, "algorithm.rnn_hidden"),
        "{e}"
    );
    assert!(e.message.starts_with("moved to [model]"), "{e}");
    let text = GOOD.replace("t_max = 1000", "t_max = 1000\nsave_replay = false");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (10, "run.save_replay"), "{e}");
    assert!(e.message.starts_with("moved to [replay]"), "{e}");
}

#[test]
fn an_old_layout_override_is_refused_with_its_new_table() {
    let e = Recipe::parse("r.toml", GOOD, &["algorithm.batch_size=8".into()]).unwrap_err();
    assert_eq!(e.file, "r.toml (--set algorithm.batch_size=8)");
    assert_eq!(e.field, "algorithm.batch_size");
    assert!(e.message.starts_with("moved to [replay]"), "{e}");
    assert!(e.message.contains("replay.batch_size"), "{e}");
    let whole = "algorithm={ kind = \"qmix\", buffer_size = 8 }".to_string();
    let e = Recipe::parse("r.toml", GOOD, &[whole]).unwrap_err();
    assert_eq!(e.field, "algorithm.buffer_size", "{e}");
    assert!(e.file.contains("after --set"), "{e}");
    assert_eq!(layout::moved_to("algorithm.fused_gru"), Some("model"));
    assert_eq!(layout::moved_to("algorithm.lr"), None);
}

#[test]
fn the_new_tables_parse_override_and_round_trip() {
    let text = format!(
        "{GOOD}\n[model]\nrnn_hidden = 32\n\n[replay]\nbatch_size = 8\nsave_replay = false\n"
    );
    let (r, resolved) = Recipe::parse("r.toml", &text, &["replay.buffer_size=100".into()]).unwrap();
    assert_eq!((r.model.rnn_hidden, r.model.mixing_embed), (32, 32));
    assert_eq!((r.replay.batch_size, r.replay.buffer_size), (8, 100));
    assert!(!r.replay.save_replay);
    assert_eq!(r.learner_config().batch_size, 8);
    let (again, _) = Recipe::parse("resolved", &resolved, &[]).unwrap();
    assert_eq!((again.model, again.replay), (r.model, r.replay));
}

#[test]
fn every_table_rejects_unknown_keys_on_their_line() {
    for table in ["algorithm", "model", "replay", "iie", "run"] {
        // A table already in GOOD gets the key; the others are appended.
        let text = if GOOD.contains(&format!("[{table}]")) {
            GOOD.replace(&format!("[{table}]\n"), &format!("[{table}]\nbogus = 1\n"))
        } else {
            format!("{GOOD}\n[{table}]\nbogus = 1\n")
        };
        let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
        assert_eq!(e.field, format!("{table}.bogus"), "{e}");
        assert!(e.line > 0 && e.message.contains("unknown field"), "{e}");
    }
}

#[test]
fn validation_errors_name_the_field_path_and_where_it_was_set() {
    let text = format!("{GOOD}\n[replay]\nbuffer_size = 10\nbatch_size = 20\n");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("replay.batch_size", 13), "{e}");
    assert!(e.message.contains("at most replay.buffer_size"), "{e}");
    let e = Recipe::parse("r.toml", GOOD, &["model.rnn_hidden=0".into()]).unwrap_err();
    assert_eq!(e.field, "model.rnn_hidden");
    assert_eq!(e.file, "r.toml (--set model.rnn_hidden=0)");
    assert!(e.message.contains("1..="), "{e}");
    let text = format!("{GOOD}\n[iie]\nimagination = {{ layers = 65 }}\n");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!(
        (e.field.as_str(), e.line),
        ("iie.imagination.layers", 12),
        "{e}"
    );
    assert!(e.message.contains("at most 64"), "{e}");
    let text = GOOD.replace("t_max = 1000", "t_max = 0");
    let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
    assert_eq!((e.field.as_str(), e.line), ("run.t_max", 9), "{e}");
}

#[test]
fn an_old_layout_resolved_recipe_compares_equal_to_its_new_layout() {
    let old = "[algorithm]\nkind = \"qmix\"\nbatch_size = 8\nrnn_hidden = 32\n\n[run]\nseed = 1\nsave_replay = true\n";
    let new = "[algorithm]\nkind = \"qmix\"\n\n[model]\nrnn_hidden = 32\n\n[replay]\nbatch_size = 8\nsave_replay = true\n\n[run]\nseed = 1\n";
    assert_eq!(changed_keys(old, new).unwrap(), Vec::<String>::new());
    let bigger = new.replace("batch_size = 8", "batch_size = 16");
    assert_eq!(
        changed_keys(old, &bigger).unwrap(),
        vec!["replay.batch_size"]
    );
}

#[test]
fn a_key_added_since_a_checkpoint_at_its_default_is_no_change() {
    let (_, resolved) = Recipe::parse("r.toml", GOOD, &[]).unwrap();
    assert!(resolved.contains("parallel_envs = 1"), "{resolved}");
    let older: String = resolved
        .lines()
        .filter(|l| !l.starts_with("parallel_envs"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        changed_keys(&older, &resolved).unwrap(),
        Vec::<String>::new()
    );
    let four = resolved.replace("parallel_envs = 1", "parallel_envs = 4");
    assert_eq!(
        changed_keys(&older, &four).unwrap(),
        vec!["run.parallel_envs"]
    );
}
