//! CPU time of an imagination rollout on the `iie::bench` 3m-like case, and of the pieces of
//! one imagined step, to see where a rollout spends its time.
//!
//! `cargo run --release -p iie-models --example rollout_profile -- [context] [reps]`

use iie_models::iie::bench::{bench_iie, rollout_op_profile, IieBenchCase};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let context: usize = args.first().map_or(Ok(400), |s| s.parse())?;
    let reps: usize = args.get(1).map_or(Ok(50), |s| s.parse())?;
    iie_models::init_torch_threads();
    let case = IieBenchCase::three_m();
    let mut rows = bench_iie(case);
    rows.extend(rollout_op_profile(case, context, reps));
    print!("{}", iie_framework::bench::table(&rows));
    Ok(())
}
