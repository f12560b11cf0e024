//! Prints the combat benchmark table: `cargo run --release -p iie-combat --example bench`
//! (`-- --quick` for a short run, `-- --json` for one JSON object per line).

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let rows = iie_combat::bench::bench_rows(args.iter().any(|a| a == "--quick"))?;
    if args.iter().any(|a| a == "--json") {
        for row in &rows {
            println!("{}", row.to_json());
        }
    } else {
        print!("{}", iie_framework::bench::table(&rows));
    }
    Ok(())
}
