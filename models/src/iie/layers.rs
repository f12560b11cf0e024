//! Small building blocks: a linear layer whose weight and bias sit in different optimiser
//! groups (so AdamW decays weights only, as minGPT does), and LayerNorm in the no-decay group.

use tch::nn::{self, Module};
use tch::Tensor;

/// Optimiser group of decayed parameters.
pub const DECAY: usize = 0;
/// Optimiser group of parameters without weight decay.
pub const NO_DECAY: usize = 1;

#[derive(Debug)]
pub struct Linear {
    weight: Tensor,
    bias: Tensor,
}

impl Linear {
    pub fn new(p: &nn::Path, input: usize, output: usize) -> Self {
        let (i, o) = (input as i64, output as i64);
        let bound = 1.0 / (input.max(1) as f64).sqrt();
        let weight = p.set_group(DECAY).var(
            "weight",
            &[o, i],
            nn::Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        let bias = p.set_group(NO_DECAY).var(
            "bias",
            &[o],
            nn::Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        Self { weight, bias }
    }
}

impl Module for Linear {
    fn forward(&self, xs: &Tensor) -> Tensor {
        xs.linear(&self.weight, Some(&self.bias))
    }
}

pub fn layer_norm(p: &nn::Path, dim: usize) -> nn::LayerNorm {
    nn::layer_norm(p.set_group(NO_DECAY), vec![dim as i64], Default::default())
}

/// Linear followed by LayerNorm: how every modality is embedded.
#[derive(Debug)]
pub struct Embed {
    linear: Linear,
    norm: nn::LayerNorm,
}

impl Embed {
    pub fn new(p: &nn::Path, input: usize, embed: usize) -> Self {
        Self {
            linear: Linear::new(&(p / "linear"), input, embed),
            norm: layer_norm(&(p / "norm"), embed),
        }
    }
}

impl Module for Embed {
    fn forward(&self, xs: &Tensor) -> Tensor {
        self.norm.forward(&self.linear.forward(xs))
    }
}
