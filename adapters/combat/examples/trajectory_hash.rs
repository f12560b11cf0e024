//! Fingerprints of random-play trajectories on every map (obs, state, masks, rewards), to check
//! that a speed change keeps behaviour bit for bit:
//! `cargo run --release -p iie-combat --example trajectory_hash -- [steps]`.
//! `tests/trajectories.rs` pins the 500-step fingerprints.

fn main() -> anyhow::Result<()> {
    let steps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(3_000);
    for map in iie_combat::map_names() {
        let (h, episodes) = iie_combat::bench::trajectory_hash(&map, steps)?;
        println!("{map} {h:016x} episodes {episodes}");
    }
    Ok(())
}
