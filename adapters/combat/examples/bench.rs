//! Prints the combat benchmark table: `cargo run --release -p iie-combat --example bench`
//! (`-- --quick` for a short run, `-- --json` for one JSON object per line, `-- --map 8m` for
//! one long run of one map, e.g. under a profiler).

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--map") {
        let map = args.get(i + 1).map_or("3m", String::as_str);
        let rate = iie_combat::bench::steps_per_second(map, 200_000)?;
        println!("{map}: {rate:.0} steps/s");
        return Ok(());
    }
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
