//! Prints the `pettingzoo` bench rows: `cargo run --release -p iie-pettingzoo --example bench [-- --quick] [--json]`.

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let rows = iie_pettingzoo::bench_rows(quick)?;
    if args.iter().any(|a| a == "--json") {
        for row in &rows {
            println!("{}", row.to_json());
        }
    } else {
        print!("{}", iie_framework::bench::table(&rows));
    }
    Ok(())
}
