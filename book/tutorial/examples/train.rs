//! `cargo run --release -p iie-book-tutorial --example train -- <recipe.toml> [--set key=value]...`
//!
//! The `iie` binary only knows the env kinds linked into it. A new env crate gets the same
//! training runner with a few lines: link the crate (so its `kind` is registered), then load
//! the recipe and run it exactly as `iie train` does.

// ANCHOR: train_main
use std::path::PathBuf;

use anyhow::{bail, Context};
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

fn main() -> anyhow::Result<()> {
    // Referencing the crate keeps its object code, and with it the `rendezvous` registration.
    std::hint::black_box(iie_book_tutorial::RendezvousConfig::default());
    let mut args = std::env::args().skip(1);
    let Some(recipe) = args.next().map(PathBuf::from) else {
        bail!("usage: train <recipe.toml> [--set key=value]...");
    };
    let mut set = Vec::new();
    while let Some(a) = args.next() {
        match (a.as_str(), args.next()) {
            ("--set", Some(kv)) => set.push(kv),
            _ => {
                bail!("unexpected argument `{a}`; usage: train <recipe.toml> [--set key=value]...")
            }
        }
    }
    let (recipe, resolved) = Recipe::load(&recipe, &set)?;
    let trainer = Trainer::create(recipe, &resolved).context("building the run")?;
    eprintln!("run directory: {}", trainer.dir.display());
    let dir = trainer.run(&TrainOptions::default())?;
    println!("{}", dir.display());
    Ok(())
}
// ANCHOR_END: train_main
