//! Prints the combat benchmark table: `cargo run --release -p iie-combat --example bench`
//! (`-- --quick` for a short run, `-- --json` for one JSON object per line, `-- --map 8m` for
//! one long run of one map, e.g. under a profiler; `--steps N` sets its length).

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--map") {
        let map = args.get(i + 1).map_or("3m", String::as_str);
        let steps = match args.iter().position(|a| a == "--steps") {
            Some(k) => args.get(k + 1).map_or(Ok(200_000), |s| s.parse())?,
            None => 200_000,
        };
        let rate = iie_combat::bench::steps_per_second(map, steps)?;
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
