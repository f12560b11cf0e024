//! Every shipped recipe parses, and its env kind is registered in this binary.

use std::path::Path;

use iie::recipe::{env_kinds, Recipe};

#[test]
fn every_recipe_parses_and_its_kinds_resolve() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    let mut seen = 0;
    let mut failures = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("recipes/ exists") {
        let path = entry.expect("readable entry").path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        seen += 1;
        match Recipe::load(&path, &[]) {
            Ok((recipe, resolved)) => {
                // The resolved form must load back to the same settings.
                let (again, _) =
                    Recipe::parse("resolved", &resolved, &[]).expect("resolved recipe parses");
                assert_eq!(again.algorithm, recipe.algorithm);
                assert_eq!(again.model, recipe.model);
                assert_eq!(again.replay, recipe.replay);
                assert_eq!(again.iie, recipe.iie);
                assert_eq!(again.run, recipe.run);
            }
            Err(e) => failures.push(e.to_string()),
        }
    }
    assert!(seen >= 4, "expected recipes under {}", dir.display());
    assert!(
        failures.is_empty(),
        "registered env kinds: {:?}\n{}",
        env_kinds(),
        failures.join("\n")
    );
}
