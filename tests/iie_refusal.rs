//! `iie check` accepts IIE where the env can `reset_to` and refuses it, naming the reason, where
//! it cannot: here the PettingZoo bridge with an MPE2 scenario (setter) and with a plain Python env
//! (no setter).

use std::path::Path;

fn write_recipe(dir: &Path, name: &str, env_table: &str) -> std::path::PathBuf {
    let body = format!(
        "[env]\n{env_table}\n\n[algorithm]\nkind = \"qmix\"\n\n[iie]\nsegments = {{ k = 4, lambda = 0.1 }}\n\n[run]\nname = \"{name}\"\nt_max = 1000\n"
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, body).expect("write recipe");
    path
}

#[test]
fn iie_on_a_bridged_env_without_a_state_setter_is_refused_at_check_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("adapters/pettingzoo/tests/python");
    let env = format!(
        "kind = \"pettingzoo\"\nenv = \"iie_fault_env\"\nsys_path = [{:?}]",
        fixtures.display().to_string()
    );
    let path = write_recipe(dir.path(), "no_setter", &env);
    let err = iie::commands::check(&path, &[]).expect_err("IIE without reset_to must be refused");
    let msg = err.to_string();
    assert!(
        msg.contains("no_setter.toml") && msg.contains("[iie]") && msg.contains("reset_to"),
        "the refusal names the file, the table and the missing capability: {msg}"
    );
    // The same env without the [iie] table is fine: the refusal is about IIE, not the env.
    let plain = dir.path().join("plain.toml");
    let text = std::fs::read_to_string(&path).expect("read back");
    let without_iie = text.replace("[iie]\nsegments = { k = 4, lambda = 0.1 }\n\n", "");
    std::fs::write(&plain, without_iie).expect("write");
    iie::commands::check(&plain, &[]).expect("plain QMIX on the same env passes check");
}

#[test]
fn shipped_pettingzoo_iie_recipe_passes_check() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/pettingzoo_spread_iie.toml");
    let summary = iie::commands::check(&path, &[]).expect("simple_spread has a state setter");
    assert!(summary.contains("+ IIE"), "{summary}");
}
