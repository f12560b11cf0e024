//! PyTorch's default initialisation for the layers pymarl uses.
//!
//! tch's defaults differ: `nn::linear` draws weights Kaiming-uniform with the ReLU gain
//! (bound `sqrt(6 / fan_in)`, 2.45x PyTorch's `1 / sqrt(fan_in)`), and `nn::gru` uses the same
//! for weights with zero biases. In QMIX the hypernetworks multiply two such layers into each
//! mixing weight, so Q_tot starts ~36x too steep in the agent Qs and the learner diverges
//! (Q_tot far above any achievable return). pymarl's hyper-parameters assume PyTorch's init.

use tch::nn::{self, Init};

fn uniform(fan_in: i64) -> Init {
    let bound = 1.0 / (fan_in as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// `torch.nn.Linear(in_dim, out_dim)`: weights and biases uniform in `±1/sqrt(in_dim)`.
pub fn linear<'a>(
    path: impl std::borrow::Borrow<nn::Path<'a>>,
    in_dim: i64,
    out_dim: i64,
) -> nn::Linear {
    let init = uniform(in_dim);
    nn::linear(
        path,
        in_dim,
        out_dim,
        nn::LinearConfig {
            ws_init: init,
            bs_init: Some(init),
            bias: true,
        },
    )
}

/// `torch.nn.GRU(in, hidden, batch_first=True)`: every weight and bias uniform in
/// `±1/sqrt(hidden)`.
pub fn gru<'a>(path: impl std::borrow::Borrow<nn::Path<'a>>, in_dim: i64, hidden: i64) -> nn::GRU {
    let init = uniform(hidden);
    let config = nn::RNNConfig {
        batch_first: true,
        w_ih_init: init,
        w_hh_init: init,
        b_ih_init: Some(init),
        b_hh_init: Some(init),
        ..Default::default()
    };
    nn::gru(path.borrow(), in_dim, hidden, config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn max_abs(vs: &nn::VarStore, name: &str) -> f64 {
        vs.variables()[name].abs().max().double_value(&[])
    }

    #[test]
    fn bounds_match_pytorch_defaults() {
        let vs = nn::VarStore::new(Device::Cpu);
        let _l = linear(vs.root() / "l", 100, 50);
        let _g = gru(vs.root() / "g", 16, 64);
        // 1/sqrt(100) = 0.1; tch's default would reach ~0.245.
        assert!(max_abs(&vs, "l.weight") <= 0.1 && max_abs(&vs, "l.weight") > 0.09);
        assert!(max_abs(&vs, "l.bias") <= 0.1);
        // 1/sqrt(64) = 0.125 for every GRU tensor, biases included (tch: zero biases).
        for (name, t) in vs.variables() {
            if name.starts_with("g.") {
                let m = t.abs().max().double_value(&[]);
                assert!(m <= 0.125 && m > 0.1, "{name}: {m}");
            }
        }
    }
}
