//! Prints `iie_mujoco::bench::bench_rows` (what `iie bench mujoco` shows):
//! `cargo run --release -p iie-mujoco --example bench [-- --quick]`.

fn main() -> anyhow::Result<()> {
    let quick = std::env::args().any(|a| a == "--quick");
    let rows = iie_mujoco::bench::bench_rows(quick)?;
    print!("{}", iie_framework::bench::table(&rows));
    Ok(())
}
