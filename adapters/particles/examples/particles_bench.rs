//! Prints the particles benchmark rows (what `iie bench particles` shows): `--quick` for a
//! tenth of the steps, `--json` for one JSON object per line.

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let rows = iie_particles::bench::bench_rows(quick)?;
    if args.iter().any(|a| a == "--json") {
        for r in &rows {
            println!("{}", r.to_json());
        }
    } else {
        print!("{}", iie_framework::bench::table(&rows));
    }
    Ok(())
}
