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
        if !self.embed.is_multiple_of(self.heads) {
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
        // Wider or deeper than this cannot train on one machine; refusing here avoids an
        // allocation failure (an abort) deep in libtorch.
        for (name, v, max) in [
            ("layers", self.layers, 64),
            ("embed", self.embed, 8192),
            ("obs_hidden", self.obs_hidden, 65_536),
        ] {
            if v > max {
                return Err(format!("{name} {v} must be at most {max}"));
            }
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("lr {} must be a finite number > 0", self.lr));
        }
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return Err(format!("{name} {b} must be in [0, 1)"));
            }
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(format!(
                "weight_decay {} must be finite and >= 0",
                self.weight_decay
            ));
        }
        if !(self.grad_clip.is_finite() && self.grad_clip > 0.0) {
            return Err(format!(
                "grad_clip {} must be a finite number > 0",
                self.grad_clip
            ));
        }
        Ok(())
    }
}

impl PromptGeneratorConfig {
    pub fn validate(&self) -> Result<(), String> {
        if let Some(h) = self.hidden.iter().find(|&&h| !(1..=65_536).contains(&h)) {
            return Err(format!("hidden size {h} must be in 1..=65536"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("lr {} must be a finite number > 0", self.lr));
        }
        if !(self.kappa.is_finite() && self.kappa >= 0.0) {
            return Err(format!("kappa {} must be finite and >= 0", self.kappa));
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
