//! Acting in plain Rust on host copies of the agent network's weights.
//!
//! Why (issue 22): one acting step on 3m is a [3, 42] x [42, 64] layer, a GRU cell and a
//! [3, 64] x [64, 9] layer, about 85k multiply-adds, but through libtorch it cost 84-97 us per
//! env step: some 15 dispatched ops, each with its allocation, for matrices this small. These
//! loops do the same maths (PyTorch's GRU equations, as `RnnAgent::step`); they agree with `RnnAgent::step` to 1e-5 (test below). The copy
//! is refreshed whenever the weights can have changed (each episode start and each update).

use tch::Tensor;

use crate::agent::RnnAgent;
use crate::tensors::host_values;

/// `y = W x + b` with `W` stored transposed (`[in, out]`), computed as a sum of scaled columns:
/// the inner loop runs over outputs, so it vectorises without a horizontal sum per output (the
/// row-dot form spent most of its time in those on these 64-wide layers), and zero inputs (the
/// one-hot action and agent id, ReLU's zeros) are skipped.
#[derive(Debug, Clone)]
struct ColumnLinear {
    weight_t: Vec<f32>,
    bias: Vec<f32>,
}

impl ColumnLinear {
    fn new(weight: &Tensor, bias: Option<&Tensor>) -> Option<Self> {
        let size = weight.size();
        let [output, _] = size[..] else {
            return None;
        };
        let weight_t = host_values(&weight.tr())?;
        let bias = match bias {
            Some(b) => host_values(b)?,
            None => vec![0.0; usize::try_from(output).ok()?],
        };
        (weight_t.len() % bias.len().max(1) == 0).then_some(Self { weight_t, bias })
    }

    fn output(&self) -> usize {
        self.bias.len()
    }

    #[inline(always)]
    fn apply(&self, x: &[f32], y: &mut [f32]) {
        let out = self.bias.len();
        y.copy_from_slice(&self.bias);
        for (column, &xk) in self.weight_t.chunks_exact(out).zip(x) {
            if xk != 0.0 {
                for (yj, &w) in y.iter_mut().zip(column) {
                    *yj += xk * w;
                }
            }
        }
    }
}

#[derive(Debug, Clone)]
pub struct HostAgent {
    fc1: ColumnLinear,
    w_ih: ColumnLinear,
    w_hh: ColumnLinear,
    fc2: ColumnLinear,
    hidden: usize,
    x: Vec<f32>,
    gi: Vec<f32>,
    gh: Vec<f32>,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl HostAgent {
    /// Host copies of `agent`'s weights (`None` if a tensor cannot be read back as f32).
    pub fn of(agent: &RnnAgent) -> Option<Self> {
        let layer = |(w, b): &(Tensor, Option<Tensor>)| ColumnLinear::new(w, b.as_ref());
        let [fc1, w_ih, w_hh, fc2] = agent.linear_layers();
        let hidden = usize::try_from(agent.hidden).ok()?;
        Some(Self {
            fc1: layer(&fc1)?,
            w_ih: layer(&w_ih)?,
            w_hh: layer(&w_hh)?,
            fc2: layer(&fc2)?,
            hidden,
            x: vec![0.0; hidden],
            gi: vec![0.0; 3 * hidden],
            gh: vec![0.0; 3 * hidden],
        })
    }

    /// One step for every agent row: `inputs` `[rows, in]`, `h` `[rows, H]` (updated in place),
    /// Qs into `q` `[rows, A]`.
    pub fn step(&mut self, inputs: &[f32], h: &mut [f32], q: &mut [f32]) {
        let hd = self.hidden;
        let rows = h.len() / hd;
        let (n_in, n_out) = (inputs.len() / rows.max(1), self.fc2.output());
        for row in 0..rows {
            let x_in = &inputs[row * n_in..(row + 1) * n_in];
            let h_row = &mut h[row * hd..(row + 1) * hd];
            self.fc1.apply(x_in, &mut self.x);
            self.x.iter_mut().for_each(|v| *v = v.max(0.0));
            self.w_ih.apply(&self.x, &mut self.gi);
            self.w_hh.apply(h_row, &mut self.gh);
            for j in 0..hd {
                let r = sigmoid(self.gi[j] + self.gh[j]);
                let z = sigmoid(self.gi[hd + j] + self.gh[hd + j]);
                let n = (self.gi[2 * hd + j] + r * self.gh[2 * hd + j]).tanh();
                h_row[j] = n + z * (h_row[j] - n);
            }
            self.fc2
                .apply(h_row, &mut q[row * n_out..(row + 1) * n_out]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::tests::shape;
    use crate::tensors::to_vec;
    use tch::{nn, Device, Kind};

    #[test]
    fn host_steps_match_the_libtorch_step_to_1e_5() {
        tch::manual_seed(4);
        let vs = nn::VarStore::new(Device::Cpu);
        let agent = RnnAgent::new(vs.root() / "agent", shape(), 16);
        let mut host = HostAgent::of(&agent).expect("host copy");
        let s = shape();
        let rows = s.n_agents as i64;
        let input = RnnAgent::input_dim(&s);
        let mut hidden = agent.zero_hidden(rows);
        let mut h = vec![0.0f32; (rows * 16) as usize];
        let mut q = vec![0.0f32; s.n_agents * s.n_actions];
        for step in 0..5 {
            let x = Tensor::randn([rows, input], (Kind::Float, Device::Cpu)) * (step + 1) as f64;
            let (q_ref, h_ref) = tch::no_grad(|| agent.step(&x, &hidden));
            host.step(&to_vec(&x), &mut h, &mut q);
            for (a, b) in to_vec(&q_ref).iter().zip(&q) {
                assert!((a - b).abs() < 1e-5, "step {step}: q {a} vs {b}");
            }
            for (a, b) in to_vec(&h_ref).iter().zip(&h) {
                assert!((a - b).abs() < 1e-5, "step {step}: h {a} vs {b}");
            }
            hidden = h_ref;
        }
    }
}
