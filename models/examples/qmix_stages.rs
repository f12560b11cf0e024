//! CPU time per stage of a QMIX update on the `iie bench qmix` shapes, to see what dominates.
//!
//! `cargo run -p iie-models --example qmix_stages -- [3m|8m] [reps]`

use tch::nn;
use tch::{Device, Kind, Tensor};

use iie_framework::episode::EpisodeBatch;
use iie_models::bench::case_episodes;
use iie_models::prelude::*;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn thread_cpu_s() -> Result<f64> {
    Ok(iie_models::bench::thread_cpu_s().ok_or("no /proc/thread-self/schedstat")?)
}

fn time(label: &str, reps: usize, mut f: impl FnMut()) -> Result<()> {
    f();
    let c0 = thread_cpu_s()?;
    for _ in 0..reps {
        f();
    }
    println!(
        "{label:40} {:8.3} ms",
        (thread_cpu_s()? - c0) * 1e3 / reps as f64
    );
    Ok(())
}

fn zero(vs: &nn::VarStore) {
    for mut p in vs.trainable_variables() {
        p.zero_grad();
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let map = args.first().map_or("3m", String::as_str);
    let reps: usize = args.get(1).map_or(Ok(10), |s| s.parse())?;
    iie_models::init_torch_threads();
    let (shape, episodes) = case_episodes(map).ok_or("unknown map")?;
    let refs: Vec<_> = episodes.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    let vs = nn::VarStore::new(Device::Cpu);
    let agent = RnnAgent::new(vs.root() / "agent", shape, 64);
    let n = shape.n_agents as i64;
    let mixer = QmixMixer::new(vs.root() / "mixer", n, shape.state_dim as i64, 32, 64);
    let (b, t) = (batch.batch_size as i64, batch.max_t as i64);
    let inputs = agent.batch_inputs(&batch);
    time("batch_inputs", reps, || {
        let _ = agent.batch_inputs(&batch);
    })?;
    time("agent fwd no_grad fused", reps, || {
        tch::no_grad(|| {
            let _ = agent.forward_seq(&inputs, true);
        })
    })?;
    time("agent fwd grad fused", reps, || {
        let _ = agent.forward_seq(&inputs, true);
    })?;
    time("agent fwd+bwd fused", reps, || {
        let q = agent.forward_seq(&inputs, true);
        zero(&vs);
        q.sum(Kind::Float).backward();
    })?;
    time("agent forward_train + tape backward", reps, || {
        let (q, tape) = agent.forward_train(&inputs);
        zero(&vs);
        q.sum(Kind::Float).backward();
        tape.backward();
    })?;
    time("agent fwd+bwd per-step", reps, || {
        let q = agent.forward_seq(&inputs, false);
        zero(&vs);
        q.sum(Kind::Float).backward();
    })?;
    let states = Tensor::from_slice(&batch.state).view([b, t, shape.state_dim as i64]);
    let qs = Tensor::randn([b, t - 1, n], (Kind::Float, Device::Cpu));
    let st = states.narrow(1, 0, t - 1);
    time("mixer fwd no_grad", reps, || {
        tch::no_grad(|| {
            let _ = mixer.forward(&qs, &states.narrow(1, 1, t - 1));
        })
    })?;
    time("mixer fwd+bwd", reps, || {
        let q = qs.set_requires_grad(true);
        zero(&vs);
        mixer.forward(&q, &st).sum(Kind::Float).backward();
    })?;
    let params: Vec<Tensor> = vs.trainable_variables();
    time("grad sq norm (per-param double_value)", reps, || {
        let mut sq = 0.0;
        for p in &params {
            let g = p.grad();
            if g.defined() {
                sq += g.square().sum(Kind::Double).double_value(&[]);
            }
        }
        std::hint::black_box(sq);
    })?;
    let bufs: Vec<Tensor> = params.iter().map(|p| p.zeros_like()).collect();
    time("rmsprop step", reps, || {
        tch::no_grad(|| {
            for (p, m) in params.iter().zip(&bufs) {
                let g = p.grad();
                let mut m = m.shallow_clone();
                let _ = m.g_mul_scalar_(0.99).g_add_(&(g.square() * 0.01));
                let denom = m.sqrt() + 1e-5;
                let mut p = p.shallow_clone();
                let _ = p.g_sub_(&(g / denom * 1e-9));
            }
        })
    })?;
    // Raw pieces: fc-like matmuls over all rows.
    let x = Tensor::randn([b * n * t, 64], (Kind::Float, Device::Cpu));
    let w = Tensor::randn([192, 64], (Kind::Float, Device::Cpu));
    time("matmul [BNT,64]x[64,192]", reps, || {
        let _ = x.matmul(&w.tr());
    })?;
    let h = Tensor::randn([b * n, 64], (Kind::Float, Device::Cpu));
    time("T x matmul [BN,64]x[64,192]", reps, || {
        for _ in 0..t {
            let _ = h.matmul(&w.tr());
        }
    })?;
    Ok(())
}
