//! CPU time of the `iie bench qmix` work, for measuring on a loaded machine: wall-clock is
//! unreliable there, but the calling thread's CPU time is nearly load-independent (libtorch runs
//! inline on it with one intra-op thread).
//!
//! `cargo run -p iie-models --example qmix_cpu -- [3m|8m] [fused|step] [updates] [act_rounds]`,
//! or `-- bench` for the `iie bench qmix --quick` rows.

use std::time::Instant;

use tch::Device;

use iie_framework::episode::EpisodeBatch;
use iie_framework::runner::Policy;
use iie_models::bench::case_episodes;
use iie_models::prelude::*;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// This thread's CPU time in seconds (`sum_exec_runtime` from schedstat, nanoseconds).
fn thread_cpu_s() -> Result<f64> {
    Ok(iie_models::bench::thread_cpu_s().ok_or("no /proc/thread-self/schedstat")?)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let map = args.first().map_or("3m", String::as_str);
    if map == "bench" {
        // The `iie bench qmix --quick` rows, without building the CLI.
        let rows = iie_models::bench::qmix_rows(true, Device::Cpu)?;
        print!("{}", iie_framework::bench::table(&rows));
        return Ok(());
    }
    let fused = args.get(1).map_or("fused", String::as_str) != "step";
    let updates: usize = args.get(2).map_or(Ok(20), |s| s.parse())?;
    let act_rounds: usize = args.get(3).map_or(Ok(20), |s| s.parse())?;
    iie_models::init_torch_threads();
    let (shape, episodes) = case_episodes(map).ok_or(format!("unknown map {map}"))?;
    let refs: Vec<_> = episodes.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    let mut config = LearnerConfig::new(AlgorithmKind::Qmix);
    config.model.fused_gru = fused;
    let mut learner = Learner::new(config, shape, Device::Cpu, 0)?;
    let mut last = TrainStats::default();
    for _ in 0..2 {
        last = learner.train(&batch)?;
    }
    let (cpu0, wall0) = (thread_cpu_s()?, Instant::now());
    for _ in 0..updates {
        last = learner.train(&batch)?;
    }
    let (cpu, wall) = (thread_cpu_s()? - cpu0, wall0.elapsed().as_secs_f64());
    println!(
        "{map} {} updates={updates} cpu_ms/update={:.2} wall_ms/update={:.2} loss={:.6} grad_norm={:.6}",
        if fused { "fused" } else { "per-step" },
        cpu * 1e3 / updates as f64,
        wall * 1e3 / updates as f64,
        last.loss,
        last.grad_norm,
    );
    if act_rounds > 0 {
        let n = shape.n_agents;
        let avail = vec![true; n * shape.n_actions];
        let mut actions = vec![0usize; n];
        let policy = &mut learner.policy;
        let mut steps = 0usize;
        let (cpu0, wall0) = (thread_cpu_s()?, Instant::now());
        for _ in 0..act_rounds {
            let e = &episodes[0];
            policy.begin_episode(n);
            for t in 0..e.len() {
                policy.act(e.obs_at(t), &avail, t % 2 == 0, &mut actions);
            }
            steps += e.len();
        }
        let (cpu, wall) = (thread_cpu_s()? - cpu0, wall0.elapsed().as_secs_f64());
        println!(
            "{map} act steps={steps} cpu_us/act={:.2} wall_us/act={:.2}",
            cpu * 1e6 / steps as f64,
            wall * 1e6 / steps as f64
        );
    }
    Ok(())
}
