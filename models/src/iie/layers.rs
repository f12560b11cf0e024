//! Small building blocks: a linear layer whose weight and bias sit in different optimiser
//! groups (so AdamW decays weights only, as minGPT does), and LayerNorm in the no-decay group.

use tch::nn::{self, Module};
use tch::Tensor;

use crate::iie::host::HostLinear;

/// Optimiser group of decayed parameters.
pub const DECAY: usize = 0;
/// Optimiser group of parameters without weight decay.
pub const NO_DECAY: usize = 1;
/// Every LayerNorm's eps (torch's default); the host inference path (`iie::host`) uses it too.
pub const LAYER_NORM_EPS: f64 = 1e-5;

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

impl Linear {
    /// A host copy for the plain-Rust inference path.
    pub(crate) fn to_host(&self) -> Option<HostLinear> {
        HostLinear::new(&self.weight, Some(&self.bias))
    }
}

impl Module for Linear {
    fn forward(&self, xs: &Tensor) -> Tensor {
        xs.linear(&self.weight, Some(&self.bias))
    }
}

pub fn layer_norm(p: &nn::Path, dim: usize) -> nn::LayerNorm {
    let config = nn::LayerNormConfig {
        eps: LAYER_NORM_EPS,
        ..Default::default()
    };
    nn::layer_norm(p.set_group(NO_DECAY), vec![dim as i64], config)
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
