//! RMSProp, Adam and AdamW written out over a VarStore's variables, so their state can be
//! checkpointed (tch's optimizers keep theirs inside libtorch). Formulas follow `torch.optim`
//! (AdamW: decoupled weight decay, bias-corrected moments). One state file format for every
//! rule and every network: `step`, then `m{i}` / `v{i}` per parameter (indices, not names:
//! libtorch's archive format mangles dotted names; RMSProp's unused `v` is written as zeros).

use std::collections::BTreeMap;
use std::path::Path;

use tch::{nn, Kind, Tensor};

use crate::error::{ModelError, Result};

/// The update rule and its constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// `torch.optim.RMSprop` without momentum or centering (pymarl's optimiser).
    Rmsprop { alpha: f64, eps: f64 },
    /// `torch.optim.AdamW`; `weight_decay = 0` is plain Adam. Decay applies to the parameters in
    /// group [`DECAY`](crate::iie::layers::DECAY) only (minGPT's split).
    Adam {
        beta1: f64,
        beta2: f64,
        eps: f64,
        weight_decay: f64,
    },
}

impl Rule {
    /// Plain Adam with torch's defaults.
    pub const ADAM: Rule = Rule::Adam {
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-8,
        weight_decay: 0.0,
    };
}

/// Which variables, in which order. The order fixes the state file's indices and the order of
/// the gradient-norm sum, so it is part of a run's reproducibility.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Params {
    /// Every variable, sorted by name (the QMIX / VDN learner's networks).
    ByName,
    /// Trainable variables in creation order, with their groups (the IIE networks).
    InCreationOrder,
}

struct Slot {
    param: Tensor,
    m: Tensor,
    v: Tensor,
    decay: bool,
}

pub struct Optimizer {
    rule: Rule,
    lr: f64,
    slots: Vec<Slot>,
    step: i64,
}

impl std::fmt::Debug for Optimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Optimizer")
            .field("rule", &self.rule)
            .field("lr", &self.lr)
            .field("params", &self.slots.len())
            .field("step", &self.step)
            .finish()
    }
}

fn slot(param: &Tensor, decay: bool) -> Slot {
    Slot {
        param: param.shallow_clone(),
        m: param.zeros_like(),
        v: param.zeros_like(),
        decay,
    }
}

impl Optimizer {
    pub fn new(vs: &nn::VarStore, params: Params, rule: Rule, lr: f64) -> Self {
        let slots = match params {
            Params::ByName => vs
                .variables()
                .into_iter()
                .collect::<BTreeMap<String, Tensor>>()
                .values()
                .map(|p| slot(p, true))
                .collect(),
            Params::InCreationOrder => {
                let vars = vs
                    .variables_
                    .lock()
                    .unwrap_or_else(|poisoned| poisoned.into_inner());
                vars.trainable_variables
                    .iter()
                    .map(|var| slot(&var.tensor, var.group == crate::iie::layers::DECAY))
                    .collect()
            }
        };
        Self {
            rule,
            lr,
            slots,
            step: 0,
        }
    }

    /// Optimizer steps taken.
    pub fn steps(&self) -> i64 {
        self.step
    }

    pub fn zero_grad(&mut self) {
        for s in &mut self.slots {
            s.param.zero_grad();
        }
    }

    /// Scales gradients so their global norm is at most `max` (torch's `clip_grad_norm_`);
    /// returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max: f64) -> f64 {
        tch::no_grad(|| {
            let mut sq = 0.0;
            for s in &self.slots {
                let g = s.param.grad();
                if g.defined() {
                    sq += g.square().sum(Kind::Double).double_value(&[]);
                }
            }
            let norm = sq.sqrt();
            let coef = max / (norm + 1e-6);
            if coef < 1.0 {
                for s in &self.slots {
                    let mut g = s.param.grad();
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
        let (lr, step) = (self.lr, self.step);
        let rule = self.rule;
        tch::no_grad(|| {
            for s in &mut self.slots {
                let g = s.param.grad();
                if !g.defined() {
                    continue;
                }
                match rule {
                    Rule::Rmsprop { alpha, eps } => {
                        let _ =
                            s.m.g_mul_scalar_(alpha)
                                .g_add_(&(g.square() * (1.0 - alpha)));
                        let denom = s.m.sqrt() + eps;
                        let _ = s.param.g_sub_(&(g / denom * lr));
                    }
                    Rule::Adam {
                        beta1,
                        beta2,
                        eps,
                        weight_decay,
                    } => {
                        if s.decay && weight_decay != 0.0 {
                            let _ = s.param.g_mul_scalar_(1.0 - lr * weight_decay);
                        }
                        let _ = s.m.g_mul_scalar_(beta1).g_add_(&(&g * (1.0 - beta1)));
                        let _ =
                            s.v.g_mul_scalar_(beta2)
                                .g_add_(&(g.square() * (1.0 - beta2)));
                        let c1 = 1.0 - beta1.powi(step as i32);
                        let c2 = 1.0 - beta2.powi(step as i32);
                        let denom = (&s.v / c2).sqrt() + eps;
                        let _ = s.param.g_sub_(&(&s.m / denom * (lr / c1)));
                    }
                }
            }
        });
    }

    /// Zeroes gradients, backpropagates `loss`, optionally clips, steps.
    pub fn backward_step(&mut self, loss: &Tensor, clip: Option<f64>) {
        self.zero_grad();
        loss.backward();
        if let Some(max) = clip {
            self.clip_grad_norm(max);
        }
        self.step();
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = vec![("step".into(), Tensor::from(self.step))];
        for (i, s) in self.slots.iter().enumerate() {
            named.push((format!("m{i}"), s.m.shallow_clone()));
            named.push((format!("v{i}"), s.v.shallow_clone()));
        }
        Tensor::save_multi(&named, path)?;
        Ok(())
    }

    /// Restores what [`save`](Self::save) wrote, refusing a file of another model (entry count
    /// or shapes differ) before changing anything.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let bad = |reason: String| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        let loaded: BTreeMap<String, Tensor> = Tensor::load_multi(path)?.into_iter().collect();
        let step = loaded
            .get("step")
            .ok_or_else(|| bad("no `step` entry".into()))?;
        if step.numel() != 1 {
            return Err(bad(format!(
                "`step` has shape {:?}, not a scalar",
                step.size()
            )));
        }
        let step = step
            .f_int64_value(&[])
            .map_err(|e| bad(format!("`step`: {e}")))?;
        if step < 0 {
            return Err(bad(format!("`step` is {step}")));
        }
        let expected = 2 * self.slots.len() + 1;
        if loaded.len() != expected {
            return Err(bad(format!(
                "{} entries, this model's optimizer has {expected}",
                loaded.len()
            )));
        }
        let mut sources = Vec::with_capacity(2 * self.slots.len());
        for (i, s) in self.slots.iter().enumerate() {
            for (prefix, buf) in [("m", &s.m), ("v", &s.v)] {
                let src = loaded
                    .get(&format!("{prefix}{i}"))
                    .ok_or_else(|| bad(format!("missing `{prefix}{i}`")))?;
                if src.size() != buf.size() {
                    return Err(bad(format!(
                        "`{prefix}{i}` has shape {:?}, expected {:?}",
                        src.size(),
                        buf.size()
                    )));
                }
                if !bool::try_from(src.isfinite().all()).unwrap_or(false) {
                    return Err(bad(format!("`{prefix}{i}` holds non-finite values")));
                }
                sources.push(src);
            }
        }
        tch::no_grad(|| {
            let bufs = self.slots.iter_mut().flat_map(|s| [&mut s.m, &mut s.v]);
            for (buf, src) in bufs.zip(sources) {
                buf.copy_(src);
            }
        });
        self.step = step;
        Ok(())
    }
}

/// Writes a network's weights (`<name>.ot`) and its optimizer state (`<name>_opt.ot`) into `dir`.
pub fn save_network(vs: &nn::VarStore, opt: &Optimizer, dir: &Path, name: &str) -> Result<()> {
    vs.save(dir.join(format!("{name}.ot")))?;
    opt.save(&dir.join(format!("{name}_opt.ot")))
}

/// Restores what [`save_network`] wrote.
pub fn load_network(
    vs: &mut nn::VarStore,
    opt: &mut Optimizer,
    dir: &Path,
    name: &str,
) -> Result<()> {
    crate::tensors::load_var_store(vs, &dir.join(format!("{name}.ot")))?;
    opt.load(&dir.join(format!("{name}_opt.ot")))
}

#[cfg(test)]
#[path = "optim_tests.rs"]
mod tests;
