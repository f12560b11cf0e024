//! Adam / AdamW over a VarStore's trainable variables, written out so its state can be
//! checkpointed (tch's optimizers keep theirs inside libtorch). Formulas follow
//! `torch.optim.AdamW` (decoupled weight decay, bias-corrected moments); weight decay is per
//! optimiser group, as `set_weight_decay_group` did.

use std::path::Path;

use tch::{nn, Kind, Tensor};

use crate::error::{ModelError, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamWConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Decoupled weight decay of parameters in group 0 ([`DECAY`](crate::iie::layers::DECAY)).
    pub weight_decay: f64,
}

impl AdamWConfig {
    /// Plain Adam (torch defaults) at `lr`.
    pub fn adam(lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

struct Slot {
    param: Tensor,
    m: Tensor,
    v: Tensor,
    decay: bool,
}

pub struct AdamW {
    config: AdamWConfig,
    slots: Vec<Slot>,
    step: i64,
}

impl std::fmt::Debug for AdamW {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AdamW")
            .field("config", &self.config)
            .field("params", &self.slots.len())
            .field("step", &self.step)
            .finish()
    }
}

impl AdamW {
    /// Over `vs`'s trainable variables in creation order (deterministic for a given model);
    /// group 0 is decayed, every other group is not.
    pub fn new(vs: &nn::VarStore, config: AdamWConfig) -> Self {
        let vars = vs
            .variables_
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let slots = vars
            .trainable_variables
            .iter()
            .map(|var| Slot {
                param: var.tensor.shallow_clone(),
                m: var.tensor.zeros_like(),
                v: var.tensor.zeros_like(),
                decay: var.group == crate::iie::layers::DECAY,
            })
            .collect();
        Self {
            config,
            slots,
            step: 0,
        }
    }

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
        let c = self.config;
        let c1 = 1.0 - c.beta1.powi(self.step as i32);
        let c2 = 1.0 - c.beta2.powi(self.step as i32);
        tch::no_grad(|| {
            for s in &mut self.slots {
                let g = s.param.grad();
                if !g.defined() {
                    continue;
                }
                if s.decay && c.weight_decay != 0.0 {
                    let _ = s.param.g_mul_scalar_(1.0 - c.lr * c.weight_decay);
                }
                let _ = s.m.g_mul_scalar_(c.beta1).g_add_(&(&g * (1.0 - c.beta1)));
                let _ =
                    s.v.g_mul_scalar_(c.beta2)
                        .g_add_(&(g.square() * (1.0 - c.beta2)));
                let denom = (&s.v / c2).sqrt() + c.eps;
                let _ = s.param.g_sub_(&(&s.m / denom * (c.lr / c1)));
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

    /// Moments and step count (indices, not names: libtorch's archive mangles dotted names).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = vec![("step".into(), Tensor::from(self.step))];
        for (i, s) in self.slots.iter().enumerate() {
            named.push((format!("m{i}"), s.m.shallow_clone()));
            named.push((format!("v{i}"), s.v.shallow_clone()));
        }
        Tensor::save_multi(&named, path)?;
        Ok(())
    }

    pub fn load(&mut self, path: &Path) -> Result<()> {
        let bad = |reason: String| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        let loaded: std::collections::BTreeMap<String, Tensor> =
            Tensor::load_multi(path)?.into_iter().collect();
        let step = loaded
            .get("step")
            .ok_or_else(|| bad("no `step` entry".into()))?
            .int64_value(&[]);
        let expected = 2 * self.slots.len() + 1;
        if loaded.len() != expected {
            return Err(bad(format!(
                "{} entries, this model's optimizer has {expected}",
                loaded.len()
            )));
        }
        tch::no_grad(|| {
            for (i, s) in self.slots.iter_mut().enumerate() {
                for (prefix, buf) in [("m", &mut s.m), ("v", &mut s.v)] {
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
                    buf.copy_(src);
                }
            }
            Ok(())
        })?;
        self.step = step;
        Ok(())
    }
}

/// Writes a network's weights (`<name>.ot`) and its optimiser state (`<name>_opt.ot`) into `dir`.
pub fn save_network(vs: &nn::VarStore, opt: &AdamW, dir: &Path, name: &str) -> Result<()> {
    vs.save(dir.join(format!("{name}.ot")))?;
    opt.save(&dir.join(format!("{name}_opt.ot")))
}

/// Restores what [`save_network`] wrote.
pub fn load_network(vs: &mut nn::VarStore, opt: &mut AdamW, dir: &Path, name: &str) -> Result<()> {
    load_var_store(vs, &dir.join(format!("{name}.ot")))?;
    opt.load(&dir.join(format!("{name}_opt.ot")))
}

/// Loads `path` into `vs`, naming the file in the error.
fn load_var_store(vs: &mut nn::VarStore, path: &Path) -> Result<()> {
    vs.load(path).map_err(|e| ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: crate::error::torch_message(&e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn quadratic() -> (nn::VarStore, Tensor) {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var("w", &[3], nn::Init::Const(1.0));
        (vs, w)
    }

    #[test]
    fn first_step_moves_each_weight_by_lr_and_decays_it() {
        let (vs, w) = quadratic();
        let mut opt = AdamW::new(
            &vs,
            AdamWConfig {
                weight_decay: 0.1,
                ..AdamWConfig::adam(0.01)
            },
        );
        let loss = (&w * &w).sum(Kind::Float);
        opt.backward_step(&loss, None);
        // torch AdamW step 1: w * (1 - lr wd) - lr * sign(g)
        let expected = 1.0 * (1.0 - 0.01 * 0.1) - 0.01;
        let got = w.double_value(&[0]);
        assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
    }

    #[test]
    fn saved_state_restores_the_same_trajectory() {
        let dir = std::env::temp_dir().join(format!("iie-adamw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("opt.ot");
        let run = |opt: &mut AdamW, w: &Tensor, steps: usize| {
            for _ in 0..steps {
                let loss = (w * w * Tensor::from_slice(&[1.0f32, 2.0, 3.0])).sum(Kind::Float);
                opt.backward_step(&loss, Some(1.0));
            }
        };
        let (vs, w) = quadratic();
        let mut opt = AdamW::new(&vs, AdamWConfig::adam(0.05));
        run(&mut opt, &w, 3);
        opt.save(&path).expect("save");
        let (vs2, w2) = quadratic();
        tch::no_grad(|| w2.shallow_clone().copy_(&w));
        let mut opt2 = AdamW::new(&vs2, AdamWConfig::adam(0.05));
        opt2.load(&path).expect("load");
        assert_eq!(opt2.steps(), 3);
        run(&mut opt, &w, 4);
        run(&mut opt2, &w2, 4);
        assert_eq!(
            Vec::<f32>::try_from(&w).ok(),
            Vec::<f32>::try_from(&w2).ok()
        );
        let (vs3, _) = {
            let vs = nn::VarStore::new(Device::Cpu);
            let w = vs.root().var("w", &[4], nn::Init::Const(1.0));
            (vs, w)
        };
        let err = AdamW::new(&vs3, AdamWConfig::adam(0.05))
            .load(&path)
            .expect_err("shape mismatch is refused");
        assert!(err.to_string().contains("shape"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
