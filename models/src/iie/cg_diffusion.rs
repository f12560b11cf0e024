//! CG-diffusion, the paper's diffusion returning baseline (`[iie] returning = "cg_diffusion"`,
//! appendix: "based on Diffuser", N = 100 diffusion steps): a DDPM over the state to start at,
//! conditioned on s0, with Diffuser's cosine schedule and epsilon prediction, guided at each
//! reverse step by the gradient of a noise-aware prompt classifier's log P(prompt | x_t, t)
//! towards the prompt Algorithm 1 sampled. Diffuser denoises whole trajectories with a
//! temporal U-Net; here the sample is one state, so the denoiser is an MLP (Mish, as
//! Diffuser's blocks) on (x_t, s0, a sinusoidal embedding of t). States are scaled to [-1, 1]
//! by the env's state-layout bounds and clamped back into them.
//!
//! All noise comes from the caller's RNG (see [`crate::iie::state_generator`]).

use std::path::Path;

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use iie_framework::iie::{Prompt, PromptSpace, Segment};

use crate::error::{ModelError, Result};
use crate::iie::config::PromptGeneratorConfig;
use crate::iie::prompt_generator::PromptGenerator;
use crate::iie::state_generator::{
    checked_widths, end_states, load_json, normals, save_json, EndStates, StateGenerator,
};
use crate::optim::{load_network, save_network, Optimizer, Params, Rule};
use crate::validate::{invalid, Validate};

/// `[iie.cg_diffusion]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CgDiffusionConfig {
    /// Diffusion steps N (the appendix: 100).
    pub steps: usize,
    pub hidden: Vec<usize>,
    /// Width of the sinusoidal timestep embedding.
    pub time_embed: usize,
    /// Adam step size of the denoiser and the classifier (Diffuser's 2e-4).
    pub lr: f64,
    /// Scale of the classifier's gradient in each reverse step's mean.
    pub guidance_scale: f64,
}

impl Default for CgDiffusionConfig {
    fn default() -> Self {
        Self {
            steps: 100,
            hidden: vec![256, 256],
            time_embed: 32,
            lr: 2e-4,
            guidance_scale: 1.0,
        }
    }
}

impl Validate for CgDiffusionConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| invalid(&format!("iie.cg_diffusion.{field}"), reason);
        if !(1..=1000).contains(&self.steps) {
            return bad("steps", "must be in 1..=1000");
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "must be non-empty sizes of at least 1");
        }
        if self.time_embed < 2 || !self.time_embed.is_multiple_of(2) {
            return bad("time_embed", "must be an even number of at least 2");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", "must be finite and > 0");
        }
        if !(self.guidance_scale.is_finite() && self.guidance_scale >= 0.0) {
            return bad("guidance_scale", "must be finite and >= 0 (0: unguided)");
        }
        Ok(())
    }
}

/// The metric columns a `cg_diffusion` run adds (means over the logging interval).
pub const CG_DIFFUSION_COLUMNS: [&str; 2] = ["iie_diffusion_loss", "iie_diffusion_classifier"];

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct LossWindow {
    steps: u64,
    denoise: f64,
    classifier: f64,
}

/// Diffuser's cosine schedule (Nichol & Dhariwal, s = 0.008): betas, and the cumulative
/// products of the alphas.
fn cosine_schedule(n: usize) -> (Vec<f64>, Vec<f64>) {
    let f = |t: f64| {
        (((t / n as f64) + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
            .cos()
            .powi(2)
    };
    let betas: Vec<f64> = (0..n)
        .map(|t| (1.0 - f(t as f64 + 1.0) / f(t as f64)).clamp(0.0, 0.999))
        .collect();
    let mut cum = Vec::with_capacity(n);
    let mut acc = 1.0;
    for b in &betas {
        acc *= 1.0 - b;
        cum.push(acc);
    }
    (betas, cum)
}

pub struct CgDiffusion {
    pub config: CgDiffusionConfig,
    state_dim: usize,
    low: Tensor,
    width: Tensor,
    betas: Vec<f64>,
    alphas_cumprod: Vec<f64>,
    vs: nn::VarStore,
    opt: Optimizer,
    denoiser: nn::Sequential,
    /// log P(prompt | x_t, t): the prompt generator's architecture on (x_t, embedding of t).
    pub classifier: PromptGenerator,
    window: LossWindow,
}

impl std::fmt::Debug for CgDiffusion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CgDiffusion")
            .field("config", &self.config)
            .field("state_dim", &self.state_dim)
            .finish_non_exhaustive()
    }
}

impl CgDiffusion {
    /// `bounds`: each state feature's (low, high), e.g. `EnvSpec::state_layout.bounds()`.
    pub fn new(
        state_dim: usize,
        space: PromptSpace,
        bounds: (Vec<f32>, Vec<f32>),
        config: CgDiffusionConfig,
        classifier: PromptGeneratorConfig,
        device: Device,
    ) -> std::result::Result<Self, String> {
        config.validate().map_err(|e| e.to_string())?;
        // A constant feature (width 0) is generated at its bound.
        let width: Vec<f32> = checked_widths(state_dim, &bounds, "CG-diffusion")?
            .into_iter()
            .map(|w| w.max(1e-6))
            .collect();
        let (s, e) = (state_dim as i64, config.time_embed as i64);
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let mut denoiser = nn::seq();
        let mut input = 2 * s + e;
        for (i, &h) in config.hidden.iter().enumerate() {
            denoiser = denoiser
                .add(crate::init::linear(
                    &root / format!("hidden{i}"),
                    input,
                    h as i64,
                ))
                .add_fn(|x| x.mish());
            input = h as i64;
        }
        denoiser = denoiser.add(crate::init::linear(&root / "eps", input, s));
        let opt = Optimizer::new(&vs, Params::InCreationOrder, Rule::ADAM, config.lr);
        let classifier = PromptGeneratorConfig {
            lr: config.lr,
            ..classifier
        };
        let classifier =
            PromptGenerator::new(state_dim + config.time_embed, space, classifier, device)?;
        let (betas, alphas_cumprod) = cosine_schedule(config.steps);
        let tensor = |v: &[f32]| Tensor::from_slice(v).to_device(device).view([1, s]);
        Ok(Self {
            state_dim,
            low: tensor(&bounds.0),
            width: tensor(&width),
            betas,
            alphas_cumprod,
            vs,
            opt,
            denoiser,
            classifier,
            window: LossWindow::default(),
            config,
        })
    }

    fn device(&self) -> Device {
        self.vs.device()
    }

    fn rows(&self, v: &[f32], b: usize) -> Tensor {
        Tensor::from_slice(v)
            .to_device(self.device())
            .view([b as i64, self.state_dim as i64])
    }

    /// States to [-1, 1] by the layout bounds, and back.
    fn scale(&self, x: &Tensor) -> Tensor {
        (x - &self.low) / &self.width * 2.0 - 1.0
    }

    fn unscale(&self, x: &Tensor) -> Tensor {
        (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * &self.width + &self.low
    }

    /// Sinusoidal embeddings of the steps `t` (`[B, time_embed]`).
    fn embed(&self, t: &[usize]) -> Tensor {
        let half = self.config.time_embed / 2;
        let scale = (10_000f64).ln() / (half.max(2) - 1) as f64;
        let mut out = Vec::with_capacity(t.len() * 2 * half);
        for &step in t {
            let freqs = (0..half).map(|k| step as f64 * (-(k as f64) * scale).exp());
            let (sin, cos): (Vec<f32>, Vec<f32>) =
                freqs.map(|a| (a.sin() as f32, a.cos() as f32)).unzip();
            out.extend(sin);
            out.extend(cos);
        }
        Tensor::from_slice(&out)
            .to_device(self.device())
            .view([t.len() as i64, 2 * half as i64])
    }

    fn predict_noise(&self, x_t: &Tensor, s0: &Tensor, temb: &Tensor) -> Tensor {
        self.denoiser.forward(&Tensor::cat(&[x_t, s0, temb], -1))
    }

    /// One step of the denoiser (epsilon MSE) and the classifier (prompt cross-entropy on the
    /// same noised states); the losses before the step. Segments without transitions are
    /// skipped.
    pub fn step(&mut self, segments: &[&Segment], rng: &mut dyn RngCore) -> (f64, f64) {
        let EndStates {
            segments: segs,
            s0,
            end,
        } = end_states(segments, self.state_dim);
        if segs.is_empty() {
            return (0.0, 0.0);
        }
        let b = segs.len();
        let n = self.config.steps;
        let t: Vec<usize> = (0..b).map(|_| rng.random_range(0..n)).collect();
        let eps = self.rows(&normals(rng, b * self.state_dim), b);
        let x0 = self.scale(&self.rows(&end, b));
        let s0 = self.scale(&self.rows(&s0, b));
        let (a, s): (Vec<f32>, Vec<f32>) = t
            .iter()
            .map(|&k| {
                let c = self.alphas_cumprod[k];
                (c.sqrt() as f32, (1.0 - c).sqrt() as f32)
            })
            .unzip();
        let column = |v: &[f32]| {
            Tensor::from_slice(v)
                .to_device(self.device())
                .view([b as i64, 1])
        };
        let x_t = &x0 * column(&a) + &eps * column(&s);
        let temb = self.embed(&t);
        let loss = (self.predict_noise(&x_t, &s0, &temb) - &eps)
            .square()
            .mean(Kind::Float);
        self.opt.backward_step(&loss, None);
        let classifier = self
            .classifier
            .train_step_at(&Tensor::cat(&[&x_t, &temb], -1), &segs);
        let denoise = f64::try_from(&loss).unwrap_or(f64::NAN);
        let w = &mut self.window;
        w.steps += 1;
        w.denoise += denoise;
        w.classifier += classifier;
        (denoise, classifier)
    }

    /// The reverse process from noise (DDPM posterior mean from the clipped x0 estimate, shifted by
    /// `guidance_scale * sigma_t^2 * grad log P(prompt | x_t, t)`), unscaled into the bounds.
    fn sample(&self, s0: &[f32], prompt: &Prompt, rng: &mut dyn RngCore) -> Tensor {
        let s0 = tch::no_grad(|| self.scale(&self.rows(s0, 1)));
        let mut x = self.rows(&normals(rng, self.state_dim), 1);
        for t in (0..self.config.steps).rev() {
            let beta = self.betas[t];
            let cum = self.alphas_cumprod[t];
            let prev = if t == 0 {
                1.0
            } else {
                self.alphas_cumprod[t - 1]
            };
            let temb = self.embed(&[t]);
            let grad = if self.config.guidance_scale > 0.0 {
                let xg = x.detach().set_requires_grad(true);
                let nll = self
                    .classifier
                    .loss_for(&Tensor::cat(&[&xg, &temb], -1), std::iter::once(prompt));
                let g = Tensor::run_backward(&[nll], &[&xg], false, false);
                g.into_iter().next().map(|g| -g)
            } else {
                None
            };
            x = tch::no_grad(|| {
                // Diffuser's `clip_denoised`: the x0 the noise prediction implies, clipped to
                // the scaled range, then the posterior mean q(x_{t-1} | x_t, x0). Without the
                // clip, early reverse steps overshoot and samples pile up at the bounds.
                let eps = self.predict_noise(&x, &s0, &temb);
                let x0 = ((&x - eps * (1.0 - cum).sqrt()) / cum.sqrt()).clamp(-1.0, 1.0);
                let mean = x0 * (beta * prev.sqrt() / (1.0 - cum))
                    + &x * ((1.0 - prev) * (1.0 - beta).sqrt() / (1.0 - cum));
                // The posterior variance of DDPM, beta_t (1 - cum_{t-1}) / (1 - cum_t).
                let var = beta * (1.0 - prev) / (1.0 - cum);
                let mean = match &grad {
                    Some(g) => mean + g * (self.config.guidance_scale * var),
                    None => mean,
                };
                if t == 0 {
                    mean
                } else {
                    mean + self.rows(&normals(rng, self.state_dim), 1) * var.sqrt()
                }
            });
        }
        tch::no_grad(|| self.unscale(&x))
    }
}

impl StateGenerator for CgDiffusion {
    fn train_step(&mut self, segments: &[&Segment], rng: &mut dyn RngCore) -> Result<()> {
        let (denoise, classifier) = self.step(segments, rng);
        if !(denoise.is_finite() && classifier.is_finite()) {
            return Err(ModelError::NonFiniteIie(format!(
                "CG-diffusion's losses (denoiser {denoise}, classifier {classifier})"
            )));
        }
        Ok(())
    }

    fn propose(&self, s0: &[f32], prompt: &Prompt, rng: &mut dyn RngCore) -> Vec<f32> {
        crate::tensors::to_vec(&self.sample(s0, prompt, rng).view([-1]))
    }

    fn columns(&self) -> &'static [&'static str] {
        &CG_DIFFUSION_COLUMNS
    }

    fn take_row(&mut self) -> Vec<f64> {
        let w = std::mem::take(&mut self.window);
        let mean = |v: f64| {
            if w.steps == 0 {
                f64::NAN
            } else {
                v / w.steps as f64
            }
        };
        vec![mean(w.denoise), mean(w.classifier)]
    }

    fn save(&self, dir: &Path, name: &str) -> Result<()> {
        save_network(&self.vs, &self.opt, dir, &format!("{name}_denoiser"))?;
        self.classifier.save(dir, &format!("{name}_classifier"))?;
        save_json(&self.window, dir, name)
    }

    fn load(&mut self, dir: &Path, name: &str) -> Result<()> {
        load_network(
            &mut self.vs,
            &mut self.opt,
            dir,
            &format!("{name}_denoiser"),
        )?;
        self.classifier.load(dir, &format!("{name}_classifier"))?;
        self.window = load_json(dir, name)?;
        Ok(())
    }
}

#[cfg(test)]
#[path = "cg_diffusion_tests.rs"]
mod tests;
