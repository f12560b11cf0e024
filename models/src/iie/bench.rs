//! `iie bench iie` rows: one imagination-model training step and one imagination rollout at
//! the paper's sizes, on synthetic segments shaped like a combat map (defaults: 3m-like).

use std::time::Instant;

use iie_framework::bench::BenchRow;
use iie_framework::episode::{Episode, EpisodeShape};
use iie_framework::iie::{Prompt, PromptAblation, PromptSpace, Segment};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bench::thread_cpu_s;
use crate::iie::config::ImaginationConfig;
use crate::iie::imagination::ImaginationModel;
use crate::iie::rollout::{RolloutEngine, RolloutStart};

/// Sizes of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IieBenchCase {
    pub name: &'static str,
    pub shape: EpisodeShape,
    /// Segment length (transitions) of every training segment and of the rollout.
    pub steps: usize,
    pub batch: usize,
    pub repeats: usize,
    pub config: ImaginationConfig,
}

impl IieBenchCase {
    /// 3 agents, 30-dim observations, 48-dim state, 9 actions, E_max 60 (the paper's 3m).
    pub fn three_m() -> Self {
        Self {
            name: "3m-like",
            shape: EpisodeShape {
                n_agents: 3,
                obs_dim: 30,
                state_dim: 48,
                n_actions: 9,
                max_len: 61,
            },
            steps: 59,
            batch: 16,
            repeats: 3,
            config: ImaginationConfig::default(),
        }
    }
}

/// A segment of uniform random observations and states with fixed actions, zero rewards.
pub fn synthetic_segment(shape: EpisodeShape, steps: usize, rng: &mut ChaCha8Rng) -> Segment {
    let mut v = |n: usize| (0..n).map(|_| rng.random::<f32>()).collect::<Vec<f32>>();
    let avail = vec![true; shape.n_agents * shape.n_actions];
    let mut e = Episode::new(
        shape,
        &v(shape.n_agents * shape.obs_dim),
        &v(shape.state_dim),
        &avail,
    );
    for _ in 0..steps {
        let obs = v(shape.n_agents * shape.obs_dim);
        let state = v(shape.state_dim);
        let actions: Vec<usize> = (0..shape.n_agents)
            .map(|a| (a * 7 + steps) % shape.n_actions)
            .collect();
        e.push(&actions, 0.0, false, false, &obs, &state, &avail);
    }
    Segment {
        episode: e,
        prompt: Prompt {
            timestep_to_go: steps,
            return_to_go: 10,
            influence: 8,
        },
        end_influence: 1.0,
    }
}

/// Median wall-clock of a training step and of a rollout (with a prepended demonstration of
/// half the length), and CPU time per imagined step, for both rollout engines (`_libtorch`
/// rows: the tch reference path). Call `tch::set_num_threads(1)` first for the documented
/// numbers.
pub fn bench_iie(case: IieBenchCase) -> Vec<BenchRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = PromptSpace {
        max_timestep: case.shape.max_len - 1,
        return_low: 0.0,
        return_high: 20.0,
    };
    let segs: Vec<Segment> = (0..case.batch)
        .map(|_| synthetic_segment(case.shape, case.steps, &mut rng))
        .collect();
    let refs: Vec<&Segment> = segs.iter().collect();
    let Ok(mut model) = ImaginationModel::new(
        case.shape,
        space,
        PromptAblation::default(),
        case.config,
        tch::Device::Cpu,
    ) else {
        return Vec::new();
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    model.train_step(&refs); // warm-up
    let train: Vec<f64> = (0..case.repeats)
        .map(|_| {
            let t = Instant::now();
            model.train_step(&refs);
            t.elapsed().as_secs_f64()
        })
        .collect();
    let tokens = (2 * case.shape.n_agents + 3) * case.steps;
    let demo = synthetic_segment(case.shape, case.steps / 2, &mut rng);
    let s = &segs[0].episode;
    let avail = vec![true; case.shape.n_agents * case.shape.n_actions];
    let start = RolloutStart {
        s0: s.state_at(0),
        obs0: s.obs_at(0),
        avail0: &avail,
        prompt: &segs[0].prompt,
        demo: Some(&demo),
        reward_range: None,
    };
    let mut rows = vec![BenchRow::new(
        "iie",
        format!("{} B={} tokens={tokens}", case.name, case.batch),
        "gpt_train_step",
        median(train) * 1e3,
        "ms",
    )];
    rows.extend(time_attention(case, tokens, &median));
    let rollout_case = format!("{} T={} demo={}", case.name, case.steps, case.steps / 2);
    for (engine, suffix) in [
        (RolloutEngine::Host, ""),
        (RolloutEngine::Libtorch, "_libtorch"),
    ] {
        let (wall, cpu) = time_rollouts(&model, engine, start, case.repeats, &rng);
        let per_step = |v: f64| v * 1e3 / case.steps as f64;
        rows.push(BenchRow::new(
            "iie",
            &rollout_case,
            &format!("imagination_rollout{suffix}"),
            wall * 1e3,
            "ms",
        ));
        rows.push(BenchRow::new(
            "iie",
            &rollout_case,
            &format!("imagined_step_cpu{suffix}"),
            per_step(cpu),
            "ms",
        ));
    }
    rows
}

/// One layer's causal attention, forward and backward, at the training step's shape: this
/// crate's op (`attention_fwd_bwd`) and libtorch's flash kernel (`_libtorch`), side by side.
fn time_attention(
    case: IieBenchCase,
    tokens: usize,
    median: &dyn Fn(Vec<f64>) -> f64,
) -> Vec<BenchRow> {
    use crate::iie::causal_attention::causal_attention;
    use tch::{Kind, Tensor};
    let heads = case.config.heads as i64;
    let shape = [
        case.batch as i64,
        heads,
        tokens as i64,
        case.config.embed as i64 / heads.max(1),
    ];
    let make = || Tensor::randn(shape, (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
    let (q, k, v) = (make(), make(), make());
    let name = format!(
        "{} B={} H={} L={tokens} hd={}",
        case.name, shape[0], shape[1], shape[3]
    );
    let mut rows = Vec::new();
    for suffix in ["", "_libtorch"] {
        let run = || {
            let out = if suffix.is_empty() {
                causal_attention(&q, &k, &v)
            } else {
                Tensor::scaled_dot_product_attention::<Tensor>(
                    &q, &k, &v, None, 0.0, true, None, false,
                )
            };
            let _ = Tensor::run_backward(&[out.sum(Kind::Float)], &[&q, &k, &v], false, false);
        };
        run(); // warm-up
        let times = (0..case.repeats)
            .map(|_| {
                let t = Instant::now();
                run();
                t.elapsed().as_secs_f64()
            })
            .collect();
        rows.push(BenchRow::new(
            "iie",
            &name,
            &format!("attention_fwd_bwd{suffix}"),
            median(times) * 1e3,
            "ms",
        ));
    }
    rows
}

/// The generative returning baselines at their default sizes on the case's shape: median
/// wall-clock of one training step on `batch` segments and of one proposal (CG-diffusion's
/// runs its `steps` reverse steps, each with a classifier gradient).
pub fn bench_state_generators(case: IieBenchCase) -> Vec<BenchRow> {
    use crate::iie::cg_diffusion::{CgDiffusion, CgDiffusionConfig};
    use crate::iie::config::PromptGeneratorConfig;
    use crate::iie::cvae_gan::{CvaeGan, CvaeGanConfig};
    use crate::iie::state_generator::StateGenerator;

    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = PromptSpace {
        max_timestep: case.shape.max_len - 1,
        return_low: 0.0,
        return_high: 20.0,
    };
    let segs: Vec<Segment> = (0..case.batch)
        .map(|_| synthetic_segment(case.shape, case.steps, &mut rng))
        .collect();
    let refs: Vec<&Segment> = segs.iter().collect();
    let d = case.shape.state_dim;
    let bounds = || (vec![0.0; d], vec![1.0; d]);
    let dev = tch::Device::Cpu;
    let prompt = PromptGeneratorConfig::default();
    let mut generators: Vec<(&str, Box<dyn StateGenerator>)> = Vec::new();
    if let Ok(g) = CvaeGan::new(
        d,
        space,
        bounds(),
        CvaeGanConfig::default(),
        prompt.clone(),
        dev,
    ) {
        generators.push(("cvae_gan", Box::new(g)));
    }
    if let Ok(g) = CgDiffusion::new(
        d,
        space,
        bounds(),
        CgDiffusionConfig::default(),
        prompt,
        dev,
    ) {
        generators.push(("cg_diffusion", Box::new(g)));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let s0 = segs[0].episode.state_at(0).to_vec();
    let mut rows = Vec::new();
    for (name, mut g) in generators {
        let mut timed = |f: &mut dyn FnMut(&mut ChaCha8Rng)| {
            f(&mut rng); // warm-up
            let v = (0..case.repeats.max(1))
                .map(|_| {
                    let t = Instant::now();
                    f(&mut rng);
                    t.elapsed().as_secs_f64()
                })
                .collect();
            median(v) * 1e3
        };
        let train = timed(&mut |r| {
            let _ = g.train_step(&refs, r);
        });
        let propose = timed(&mut |r| {
            g.propose(&s0, &segs[0].prompt, r);
        });
        let case_name = format!("{} B={}", case.name, case.batch);
        rows.push(BenchRow::new(
            "iie",
            &case_name,
            &format!("{name}_train_step"),
            train,
            "ms",
        ));
        rows.push(BenchRow::new(
            "iie",
            &case_name,
            &format!("{name}_propose"),
            propose,
            "ms",
        ));
    }
    rows
}

/// GC-policy at its default sizes on the case's shape: median wall-clock of one gradient step
/// (256 transitions drawn from `batch` stored segments; a run takes one per env step) and of
/// one joint action of the walk.
pub fn bench_gc_policy(case: IieBenchCase) -> Vec<BenchRow> {
    use crate::iie::gc_policy::{sample_transitions, GcPolicy, GcPolicyConfig};
    use iie_framework::iie::{DemoStore, InfluenceScale, PromptCursor};

    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = PromptSpace {
        max_timestep: case.shape.max_len - 1,
        return_low: 0.0,
        return_high: 20.0,
    };
    let mut store = DemoStore::new(case.batch.max(1));
    for _ in 0..case.batch.max(1) {
        store.insert(synthetic_segment(case.shape, case.steps, &mut rng));
    }
    let ablation = PromptAblation::default();
    let Ok(mut gc) = GcPolicy::new(
        case.shape,
        space,
        ablation,
        GcPolicyConfig::default(),
        tch::Device::Cpu,
    ) else {
        return Vec::new();
    };
    let scale = InfluenceScale::default();
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2] * 1e3
    };
    let repeats = case.repeats.max(1);
    let mut train = Vec::new();
    for i in 0..=repeats {
        let t = Instant::now();
        let batch = gc.config.batch_size;
        if let Some(b) = sample_transitions(&store, &scale, &space, &ablation, batch, &mut rng) {
            gc.step(&b);
        }
        if i > 0 {
            train.push(t.elapsed().as_secs_f64());
        }
    }
    let seg = &store.segments()[0];
    let cursor = PromptCursor::new(&seg.prompt);
    let avail = vec![true; case.shape.n_agents * case.shape.n_actions];
    let mut actions = vec![0; case.shape.n_agents];
    let mut act = Vec::new();
    for i in 0..=repeats {
        let t = Instant::now();
        let _ = gc.act(
            &cursor,
            seg.episode.state_at(0),
            &avail,
            &mut rng,
            &mut actions,
        );
        if i > 0 {
            act.push(t.elapsed().as_secs_f64());
        }
    }
    let case_name = format!("{} B=256", case.name);
    vec![
        BenchRow::new(
            "iie",
            &case_name,
            "gc_policy_train_step",
            median(train),
            "ms",
        ),
        BenchRow::new("iie", &case_name, "gc_policy_act", median(act), "ms"),
    ]
}

/// Median wall seconds and mean CPU seconds of `repeats` rollouts (after one warm-up), each
/// with the same random draws.
fn time_rollouts(
    model: &ImaginationModel,
    engine: RolloutEngine,
    start: RolloutStart<'_>,
    repeats: usize,
    rng: &ChaCha8Rng,
) -> (f64, f64) {
    let run = || model.imagine_using(engine, start, &mut rng.clone());
    let _ = run();
    let mut cpu = 0.0;
    let mut wall: Vec<f64> = (0..repeats)
        .map(|_| {
            let c0 = thread_cpu_s().unwrap_or(0.0);
            let t = Instant::now();
            let r = run();
            debug_assert_eq!(r.episode.len(), start.prompt.timestep_to_go);
            cpu += thread_cpu_s().unwrap_or(0.0) - c0;
            t.elapsed().as_secs_f64()
        })
        .collect();
    wall.sort_by(|a, b| a.total_cmp(b));
    (wall[wall.len() / 2], cpu / repeats.max(1) as f64)
}

/// CPU microseconds per call of the pieces of one imagined step (profiling aid; the context
/// holds `context` tokens).
pub fn rollout_op_profile(case: IieBenchCase, context: usize, reps: usize) -> Vec<BenchRow> {
    use crate::iie::gpt::KvCache;
    use crate::iie::host_rollout::HostSteps;
    use tch::{Kind, Tensor};
    let space = PromptSpace {
        max_timestep: case.shape.max_len - 1,
        return_low: 0.0,
        return_high: 20.0,
    };
    let Ok(model) = ImaginationModel::new(
        case.shape,
        space,
        PromptAblation::default(),
        case.config,
        tch::Device::Cpu,
    ) else {
        return Vec::new();
    };
    let d = case.config.embed as i64;
    let mut rows = Vec::new();
    let mut time = |label: &str, f: &mut dyn FnMut()| {
        f();
        let c0 = thread_cpu_s().unwrap_or(0.0);
        for _ in 0..reps {
            f();
        }
        let us = (thread_cpu_s().unwrap_or(0.0) - c0) * 1e6 / reps as f64;
        rows.push(BenchRow::new(
            "iie_ops",
            format!("ctx={context}"),
            label,
            us,
            "us",
        ));
    };
    tch::no_grad(|| {
        let ctx = Tensor::randn([1, context as i64, d], (Kind::Float, tch::Device::Cpu));
        let tok = Tensor::randn([1, 1, d], (Kind::Float, tch::Device::Cpu));
        let head = Tensor::randn(
            [1, case.shape.n_agents as i64 + 2, d],
            (Kind::Float, tch::Device::Cpu),
        );
        let fresh = || {
            let mut c = KvCache::default();
            let _ = model.gpt().forward_cached(&ctx, &mut c);
            c
        };
        let mut cache = fresh();
        time("gpt forward_cached 1 token", &mut || {
            let _ = model.gpt().forward_cached(&tok, &mut cache);
        });
        let mut cache = fresh();
        time("gpt forward_cached n+2 tokens", &mut || {
            let _ = model.gpt().forward_cached(&head, &mut cache);
        });
        time("gpt prefill context", &mut || {
            let _ = fresh();
        });
        if let (Some(mut host), Some(mut hc)) = (model.gpt().to_host(), fresh().to_host()) {
            let x = vec![0.1f32; d as usize];
            let mut out = vec![0f32; d as usize];
            time("host gpt step 1 token", &mut || {
                host.step(&x, &mut hc, &mut out)
            });
        }
        let empty = KvCache::default();
        time("host copies of the weights (once per rollout)", &mut || {
            let _ = HostSteps::new(&model, &empty);
        });
        let (h, hd) = (case.config.heads as i64, d / case.config.heads as i64);
        let k = Tensor::randn([1, h, context as i64, hd], (Kind::Float, tch::Device::Cpu));
        let q = Tensor::randn([1, h, 1, hd], (Kind::Float, tch::Device::Cpu));
        time("cat kv (one of 2 per layer)", &mut || {
            let _ = Tensor::cat(&[&k, &q], 2);
        });
        time("sdpa 1 query (per layer)", &mut || {
            let _ = Tensor::scaled_dot_product_attention::<Tensor>(
                &q, &k, &k, None, 0.0, false, None, false,
            );
        });
        let w = Tensor::randn([3 * d, d], (Kind::Float, tch::Device::Cpu));
        time("linear 64->192 (per layer)", &mut || {
            let _ = tok.linear::<Tensor>(&w, None);
        });
        time("layer_norm (2 per layer)", &mut || {
            let _ = tok.layer_norm([d], None::<Tensor>, None::<Tensor>, 1e-5, false);
        });
        time("add (2 per layer)", &mut || {
            let _ = &tok + &tok;
        });
        let s = Tensor::zeros(
            [case.shape.state_dim as i64],
            (Kind::Float, tch::Device::Cpu),
        );
        let o = Tensor::zeros(
            [(case.shape.n_agents * case.shape.obs_dim) as i64],
            (Kind::Float, tch::Device::Cpu),
        );
        let p = Tensor::zeros([3], (Kind::Float, tch::Device::Cpu));
        time("head_tokens", &mut || {
            let _ = model.head_tokens(&s, &o, &p, 3);
        });
        time("single_action_token", &mut || {
            let _ = model.single_action_token(2, 1, 3);
        });
        time("single_reward_token", &mut || {
            let _ = model.single_reward_token(0.5, 3);
        });
        let hv = tok.select(1, -1);
        time("action_logits + copy out", &mut || {
            let l = model.action_logits(&hv);
            let mut out = vec![0f32; l.numel()];
            l.copy_data(&mut out, l.numel());
        });
        time("next_state_of", &mut || {
            let _ = model.next_state_of(&hv).reshape([-1]);
        });
        time("observe", &mut || {
            let _ = model.observe(&s.reshape([1, -1]));
        });
    });
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Prints the rows: `cargo test --release -p iie-models --lib print_iie_bench -- --ignored
    /// --nocapture`. Ignored by default because it takes seconds, not because it may fail.
    #[test]
    #[ignore]
    fn print_iie_bench() {
        tch::set_num_threads(1);
        let mut case = IieBenchCase::three_m();
        let var = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
        if let Some(b) = var("IIE_BENCH_BATCH") {
            case.batch = b as usize;
        }
        if let Some(d) = var("IIE_BENCH_DROPOUT") {
            case.config.dropout = d;
        }
        let rows = bench_iie(case);
        assert_eq!(rows.len(), 5);
        assert!(rows.iter().all(|r| r.value.is_finite() && r.value > 0.0));
        print!("{}", iie_framework::bench::table(&rows));
    }
}
