//! Hyperparameters of the IIE networks, defaults from the paper's appendix tables.

use serde::{Deserialize, Serialize};

/// How imagined actions are chosen from the action head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionChoice {
    /// Sample from the softmax over the actions the availability head allows.
    Sample,
    /// The most likely allowed action.
    Greedy,
}

/// The GPT imagination model (paper Tab. "Hyper-parameters in the transformer-based
/// imagination model": 6 layers, 8 heads, 64 dims, AdamW lr 6e-4, betas (0.9, 0.95), weight
/// decay 0.1, grad-norm clip 1.0; dropout 0.1 as in Decision Transformer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImaginationConfig {
    pub layers: usize,
    pub heads: usize,
    pub embed: usize,
    /// Dropout on embeddings-free residual and MLP outputs (Decision Transformer's 0.1).
    pub dropout: f64,
    /// Dropout on attention weights. Default 0: on CPU any attention dropout makes libtorch's
    /// scaled_dot_product_attention fall back to its unfused math kernel, 6x slower for a
    /// 531-token batch of 4 (see `iie::bench`); the residual dropout still regularises.
    pub attention_dropout: f64,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Applied to linear weights only (biases, LayerNorm and embeddings are not decayed).
    pub weight_decay: f64,
    pub grad_clip: f64,
    /// Hidden width of the observation/availability model q(o^a, avail^a | s_t, a).
    pub obs_hidden: usize,
    pub action_choice: ActionChoice,
}

impl Default for ImaginationConfig {
    fn default() -> Self {
        Self {
            layers: 6,
            heads: 8,
            embed: 64,
            dropout: 0.1,
            attention_dropout: 0.0,
            lr: 6e-4,
            beta1: 0.9,
            beta2: 0.95,
            weight_decay: 0.1,
            grad_clip: 1.0,
            obs_hidden: 128,
            action_choice: ActionChoice::Sample,
        }
    }
}

impl ImaginationConfig {
    pub fn validate(&self) -> Result<(), String> {
        if self.layers == 0 || self.heads == 0 || self.embed == 0 {
            return Err("layers, heads and embed must be positive".into());
        }
        if self.embed % self.heads != 0 {
            return Err(format!(
                "embed ({}) must be divisible by heads ({})",
                self.embed, self.heads
            ));
        }
        for (name, p) in [
            ("dropout", self.dropout),
            ("attention_dropout", self.attention_dropout),
        ] {
            if !(0.0..1.0).contains(&p) {
                return Err(format!("{name} {p} must be in [0, 1)"));
            }
        }
        Ok(())
    }
}

/// The prompt generator: an MLP on s0 with hidden sizes {64, 32} and categorical heads. The
/// paper gives no optimiser; Adam with lr 1e-3 is this implementation's choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PromptGeneratorConfig {
    pub hidden: Vec<usize>,
    pub lr: f64,
    /// Algorithm 1's kappa.
    pub kappa: f32,
}

impl Default for PromptGeneratorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 32],
            lr: 1e-3,
            kappa: iie_framework::iie::KAPPA,
        }
    }
}
