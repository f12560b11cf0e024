//! An example replay: an HTML page with one SVG frame per step.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::policies::ScriptedPolicy;
use iie_combat::{replay_html, CombatConfig};
use iie_framework::prelude::*;

#[test]
fn replay_page_holds_every_frame() {
    let config = CombatConfig::new("MMM");
    let env = config.build_env().unwrap();
    let mut policy = ScriptedPolicy::focus_fire(&env);
    let page = replay_html(&config, &mut policy, 0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mmm.html");
    std::fs::write(&path, &page).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // Same episode played directly: frames = steps + 1.
    let mut env = config.build_env().unwrap();
    let mut policy = ScriptedPolicy::focus_fire(&env);
    let steps = rollout(&mut env, &mut policy, 0, false).unwrap().len();
    assert_eq!(text.matches("<svg").count(), steps + 1);
    assert!(
        text.contains("<circle") && text.contains("<line"),
        "units and attack lines"
    );
    assert!(
        text.contains("fill-opacity='0.15'"),
        "dead units are drawn faded"
    );
    assert!(text.contains("combat/MMM step 0"));
}
