//! RMSProp and Adam written out over named parameters, so their state can be checkpointed
//! (tch's optimizers do not expose theirs). Formulas follow `torch.optim`.

use std::collections::BTreeMap;
use std::path::Path;

use tch::{nn, Tensor};

use crate::config::{LearnerConfig, OptimizerKind};
use crate::error::{ModelError, Result};

#[derive(Debug)]
pub struct Optimizer {
    kind: OptimizerKind,
    lr: f64,
    alpha: f64,
    eps: f64,
    /// Parameter name -> (parameter, first buffer, second buffer); RMSProp uses only the first.
    params: BTreeMap<String, (Tensor, Tensor, Tensor)>,
    step: i64,
}

impl Optimizer {
    pub fn new(vs: &nn::VarStore, config: &LearnerConfig) -> Self {
        let params = vs
            .variables()
            .into_iter()
            .map(|(name, p)| {
                let (a, b) = (p.zeros_like(), p.zeros_like());
                (name, (p, a, b))
            })
            .collect();
        Self {
            kind: config.algorithm.optimizer,
            lr: config.algorithm.lr,
            alpha: config.algorithm.rms_alpha,
            eps: config.algorithm.rms_eps,
            params,
            step: 0,
        }
    }

    pub fn zero_grad(&mut self) {
        for (p, _, _) in self.params.values_mut() {
            p.zero_grad();
        }
    }

    /// Scales gradients so their global norm is at most `max`; returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max: f64) -> f64 {
        tch::no_grad(|| {
            let mut sq = 0.0;
            for (p, _, _) in self.params.values() {
                let g = p.grad();
                if g.defined() {
                    sq += g.square().sum(tch::Kind::Double).double_value(&[]);
                }
            }
            let norm = sq.sqrt();
            let coef = max / (norm + 1e-6);
            if coef < 1.0 {
                for (p, _, _) in self.params.values() {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(coef);
                    }
                }
            }
            norm
        })
    }

    pub fn step(&mut self) {
        self.step += 1;
        let (lr, alpha, eps, step) = (self.lr, self.alpha, self.eps, self.step);
        let kind = self.kind;
        tch::no_grad(|| {
            for (p, m, v) in self.params.values_mut() {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                match kind {
                    OptimizerKind::Rmsprop => {
                        let _ = m.g_mul_scalar_(alpha).g_add_(&(g.square() * (1.0 - alpha)));
                        let denom = m.sqrt() + eps;
                        let _ = p.g_sub_(&(g / denom * lr));
                    }
                    OptimizerKind::Adam => {
                        let (b1, b2) = (0.9, 0.999);
                        let _ = m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
                        let _ = v.g_mul_scalar_(b2).g_add_(&(g.square() * (1.0 - b2)));
                        let c1 = 1.0 - b1.powi(step as i32);
                        let c2 = 1.0 - b2.powi(step as i32);
                        let denom = (&*v / c2).sqrt() + 1e-8;
                        let _ = p.g_sub_(&(&*m / denom * (lr / c1)));
                    }
                }
            }
        });
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = vec![("step".into(), Tensor::from(self.step))];
        // Indices, not names: libtorch's archive format mangles dotted names.
        for (i, (_, m, v)) in self.params.values().enumerate() {
            named.push((format!("m{i}"), m.shallow_clone()));
            named.push((format!("v{i}"), v.shallow_clone()));
        }
        Tensor::save_multi(&named, path)?;
        Ok(())
    }

    pub fn load(&mut self, path: &Path) -> Result<()> {
        let bad = |reason: String| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        let loaded: BTreeMap<String, Tensor> = Tensor::load_multi(path)?.into_iter().collect();
        self.step = loaded
            .get("step")
            .ok_or_else(|| bad("no `step` entry".into()))?
            .int64_value(&[]);
        tch::no_grad(|| {
            for (i, (name, (_, m, v))) in self.params.iter_mut().enumerate() {
                for (prefix, buf) in [("m", m), ("v", v)] {
                    let src = loaded
                        .get(&format!("{prefix}{i}"))
                        .ok_or_else(|| bad(format!("missing optimizer state for `{name}`")))?;
                    buf.copy_(src);
                }
            }
            Ok(())
        })
    }
}
