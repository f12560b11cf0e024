//! CVAE-GAN, the paper's generative returning baseline (`[iie] returning = "cvae_gan"`, appendix
//! "For CVAE-GAN"): a generator G(s' | z, c) proposes the state to initialize at, conditioned
//! on c = (s0, P(s0)), the initial state and a prompt. G encodes 64-d noise with a 64-d layer,
//! produces the state with another, and squashes it with a sigmoid scaled to each feature's
//! range from the env's state layout; batch norm on every hidden layer. The classifier
//! C(P | s') is the prompt generator's architecture trained the same way (on segment end
//! states); the discriminator D has hidden layers {128, 64}. Losses follow Bao et al. (2017):
//! the encoder's KL, reconstruction, the generator's mean feature matching on D's last hidden
//! layer, and C's cross-entropy on generated states against the prompt asked for.
//!
//! All sampling noise (reparameterisation and prior draws) comes from the caller's RNG, so a
//! run is the same under a seed whichever thread touched torch's generator meanwhile.

use std::path::Path;

use rand::RngCore;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, ModuleT};
use tch::{Device, Kind, Tensor};

use iie_framework::iie::{Prompt, PromptSpace, Segment, INFLUENCE_LEVELS, RETURN_LEVELS};

use crate::error::{ModelError, Result};
use crate::iie::config::PromptGeneratorConfig;
use crate::iie::prompt_generator::PromptGenerator;
use crate::iie::state_generator::{
    checked_widths, end_states, load_json, normals, save_json, EndStates, StateGenerator,
};
use crate::optim::{load_network, save_network, Optimizer, Params, Rule};
use crate::validate::{invalid, Validate};

/// `[iie.cvae_gan]`: sizes from the appendix; the loss weights are ours (the appendix defers
/// to Bao et al.'s objective without weights for this task).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CvaeGanConfig {
    pub noise_dim: usize,
    /// The generator's (and encoder's) hidden width.
    pub hidden: usize,
    pub discriminator_hidden: Vec<usize>,
    pub lr: f64,
    /// Weight of the encoder's KL term against the reconstruction error.
    pub kl_weight: f64,
}

impl Default for CvaeGanConfig {
    fn default() -> Self {
        Self {
            noise_dim: 64,
            hidden: 64,
            discriminator_hidden: vec![128, 64],
            lr: 5e-4,
            kl_weight: 0.01,
        }
    }
}

impl Validate for CvaeGanConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| invalid(&format!("iie.cvae_gan.{field}"), reason);
        if self.noise_dim == 0 || self.hidden == 0 {
            return bad("noise_dim", "noise_dim and hidden must be at least 1");
        }
        if self.discriminator_hidden.is_empty() || self.discriminator_hidden.contains(&0) {
            return bad(
                "discriminator_hidden",
                "must be non-empty sizes of at least 1",
            );
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", "must be finite and > 0");
        }
        if !(self.kl_weight.is_finite() && self.kl_weight >= 0.0) {
            return bad("kl_weight", "must be finite and >= 0");
        }
        Ok(())
    }
}

/// Mean losses of one training step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CvaeGanLosses {
    pub reconstruction: f64,
    pub kl: f64,
    pub discriminator: f64,
    pub feature_matching: f64,
    pub classifier: f64,
}

/// The metric columns a `cvae_gan` run adds: each loss's mean over the logging interval.
pub const CVAE_GAN_COLUMNS: [&str; 5] = [
    "iie_cvae_reconstruction",
    "iie_cvae_kl",
    "iie_cvae_discriminator",
    "iie_cvae_feature_matching",
    "iie_cvae_classifier",
];

/// Loss sums since the last logged row (checkpointed with the networks, so a resumed run logs
/// the same rows).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct LossWindow {
    steps: u64,
    sums: CvaeGanLosses,
}

struct Dense {
    linear: nn::Linear,
    norm: Option<nn::BatchNorm>,
}

impl Dense {
    fn new(p: nn::Path, input: i64, output: i64, norm: bool) -> Self {
        Self {
            linear: crate::init::linear(&p / "linear", input, output),
            norm: norm.then(|| nn::batch_norm1d(&p / "norm", output, Default::default())),
        }
    }

    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let h = self.linear.forward(x);
        match &self.norm {
            Some(n) => n.forward_t(&h, train),
            None => h,
        }
        .relu()
    }
}

pub struct CvaeGan {
    pub config: CvaeGanConfig,
    space: PromptSpace,
    state_dim: usize,
    /// Each feature's lower bound and width (the env's state layout).
    low: Tensor,
    width: Tensor,
    vs: nn::VarStore,
    opt: Optimizer,
    encoder: Dense,
    mu: nn::Linear,
    log_var: nn::Linear,
    generator: Dense,
    output: nn::Linear,
    d_vs: nn::VarStore,
    d_opt: Optimizer,
    discriminator: Vec<Dense>,
    score: nn::Linear,
    pub classifier: PromptGenerator,
    window: LossWindow,
}

impl std::fmt::Debug for CvaeGan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CvaeGan")
            .field("config", &self.config)
            .field("state_dim", &self.state_dim)
            .finish_non_exhaustive()
    }
}

impl CvaeGan {
    /// `bounds`: each state feature's (low, high), e.g. `EnvSpec::state_layout.bounds()`.
    pub fn new(
        state_dim: usize,
        space: PromptSpace,
        bounds: (Vec<f32>, Vec<f32>),
        config: CvaeGanConfig,
        classifier: PromptGeneratorConfig,
        device: Device,
    ) -> std::result::Result<Self, String> {
        config.validate().map_err(|e| e.to_string())?;
        let width = checked_widths(state_dim, &bounds, "CVAE-GAN")?;
        let low = bounds.0;
        let cond = (state_dim + INFLUENCE_LEVELS + space.timestep_classes() + RETURN_LEVELS) as i64;
        let (s, h, z) = (
            state_dim as i64,
            config.hidden as i64,
            config.noise_dim as i64,
        );
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let encoder = Dense::new(&root / "encoder", s + cond, h, true);
        let mu = crate::init::linear(&root / "mu", h, z);
        let log_var = crate::init::linear(&root / "log_var", h, z);
        let generator = Dense::new(&root / "generator", z + cond, h, true);
        let output = crate::init::linear(&root / "output", h, s);
        let opt = Optimizer::new(&vs, Params::InCreationOrder, Rule::ADAM, config.lr);
        let d_vs = nn::VarStore::new(device);
        let mut width_in = s;
        let mut discriminator = Vec::new();
        for (i, &d) in config.discriminator_hidden.iter().enumerate() {
            let p = d_vs.root() / format!("hidden{i}");
            discriminator.push(Dense::new(p, width_in, d as i64, false));
            width_in = d as i64;
        }
        let score = crate::init::linear(d_vs.root() / "score", width_in, 1);
        let d_opt = Optimizer::new(&d_vs, Params::InCreationOrder, Rule::ADAM, config.lr);
        let classifier = PromptGenerator::new(state_dim, space, classifier, device)?;
        let tensor = |v: &[f32]| Tensor::from_slice(v).to_device(device).view([1, s]);
        Ok(Self {
            config,
            space,
            state_dim,
            low: tensor(&low),
            width: tensor(&width),
            vs,
            opt,
            encoder,
            mu,
            log_var,
            generator,
            output,
            d_vs,
            d_opt,
            discriminator,
            score,
            classifier,
            window: LossWindow::default(),
        })
    }

    fn device(&self) -> Device {
        self.vs.device()
    }

    /// The condition c = (s0, one-hot I, T, R) of each prompt, `[B, cond]`.
    fn condition(&self, s0: &[f32], prompts: &[Prompt]) -> Tensor {
        let dev = self.device();
        let b = prompts.len() as i64;
        let long = |f: &dyn Fn(&Prompt) -> usize, k: usize| {
            let v: Vec<i64> = prompts.iter().map(|p| f(p).min(k - 1) as i64).collect();
            Tensor::from_slice(&v)
                .to_device(dev)
                .one_hot(k as i64)
                .to_kind(Kind::Float)
        };
        let s = Tensor::from_slice(s0)
            .to_device(dev)
            .view([b, self.state_dim as i64]);
        Tensor::cat(
            &[
                s,
                long(&|p| p.influence, INFLUENCE_LEVELS),
                long(&|p| p.timestep_to_go, self.space.timestep_classes()),
                long(&|p| p.return_to_go, RETURN_LEVELS),
            ],
            -1,
        )
    }

    fn generate(&self, z: &Tensor, c: &Tensor, train: bool) -> Tensor {
        let h = self.generator.forward(&Tensor::cat(&[z, c], -1), train);
        self.output.forward(&h).sigmoid() * &self.width + &self.low
    }

    /// D's last hidden features and its logit.
    fn discriminate(&self, x: &Tensor) -> (Tensor, Tensor) {
        let mut h = x.shallow_clone();
        for layer in &self.discriminator {
            h = layer.forward(&h, true);
        }
        let logit = self.score.forward(&h);
        (h, logit)
    }

    fn noise(&self, rng: &mut dyn RngCore, rows: usize) -> Tensor {
        let n = self.config.noise_dim;
        Tensor::from_slice(&normals(rng, rows * n))
            .to_device(self.device())
            .view([rows as i64, n as i64])
    }

    /// One step of C, D and (E, G) on `segments` (their initial states, prompts and end
    /// states); the losses before the step. Segments without transitions are skipped.
    pub fn step(&mut self, segments: &[&Segment], rng: &mut dyn RngCore) -> CvaeGanLosses {
        let EndStates {
            segments: segs,
            s0,
            end,
        } = end_states(segments, self.state_dim);
        // Batch norm needs two rows to have a variance.
        if segs.len() < 2 {
            return CvaeGanLosses::default();
        }
        let dev = self.device();
        let b = segs.len();
        let prompts: Vec<Prompt> = segs.iter().map(|g| g.prompt).collect();
        let c = self.condition(&s0, &prompts);
        let x = Tensor::from_slice(&end)
            .to_device(dev)
            .view([b as i64, self.state_dim as i64]);
        let classifier = self.classifier.train_step_at(&x, &segs);

        let eps = self.noise(rng, b);
        let z_prior = self.noise(rng, b);
        let h = self.encoder.forward(&Tensor::cat(&[&x, &c], -1), true);
        let (mu, log_var) = (
            self.mu.forward(&h),
            self.log_var.forward(&h).clamp(-10.0, 10.0),
        );
        let z = &mu + (&log_var * 0.5).exp() * eps;
        let x_rec = self.generate(&z, &c, true);
        let x_prior = self.generate(&z_prior, &c, true);

        // D: real end states against both kinds of generated ones.
        let ones = Tensor::ones([b as i64, 1], (Kind::Float, dev));
        let zeros = ones.zeros_like();
        let bce = |logit: &Tensor, target: &Tensor| {
            logit.binary_cross_entropy_with_logits::<Tensor>(
                target,
                None,
                None,
                tch::Reduction::Mean,
            )
        };
        let (_, real) = self.discriminate(&x);
        let (_, fake_rec) = self.discriminate(&x_rec.detach());
        let (_, fake_prior) = self.discriminate(&x_prior.detach());
        let d_loss = bce(&real, &ones) + (bce(&fake_rec, &zeros) + bce(&fake_prior, &zeros)) * 0.5;
        self.d_opt.backward_step(&d_loss, None);

        // E and G: KL, reconstruction, mean feature matching on D, and C on generated states.
        let kl =
            ((&mu * &mu + log_var.exp() - &log_var - 1.0).sum_dim_intlist(-1, false, Kind::Float)
                * 0.5)
                .mean(Kind::Float);
        let rec = (&x_rec - &x).square().mean(Kind::Float);
        let (f_real, _) = self.discriminate(&x);
        let (f_fake, _) = self.discriminate(&x_prior);
        let fm = (f_real.detach().mean_dim(0, false, Kind::Float)
            - f_fake.mean_dim(0, false, Kind::Float))
        .square()
        .mean(Kind::Float);
        let gc = self.classifier.loss_at(&x_prior, &segs);
        let g_loss = &rec + &kl * self.config.kl_weight + &fm + &gc;
        self.opt.backward_step(&g_loss, None);
        let value = |t: &Tensor| f64::try_from(t).unwrap_or(f64::NAN);
        let losses = CvaeGanLosses {
            reconstruction: value(&rec),
            kl: value(&kl),
            discriminator: value(&d_loss),
            feature_matching: value(&fm),
            classifier,
        };
        let w = &mut self.window;
        w.steps += 1;
        w.sums.reconstruction += losses.reconstruction;
        w.sums.kl += losses.kl;
        w.sums.discriminator += losses.discriminator;
        w.sums.feature_matching += losses.feature_matching;
        w.sums.classifier += losses.classifier;
        losses
    }

    /// Whether any loss of `l` is not finite (the run must stop, as for the GPT's).
    pub fn non_finite(l: &CvaeGanLosses) -> bool {
        ![
            l.reconstruction,
            l.kl,
            l.discriminator,
            l.feature_matching,
            l.classifier,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

impl StateGenerator for CvaeGan {
    fn train_step(&mut self, segments: &[&Segment], rng: &mut dyn RngCore) -> Result<()> {
        let losses = self.step(segments, rng);
        if Self::non_finite(&losses) {
            return Err(ModelError::NonFiniteIie(format!(
                "the CVAE-GAN's losses ({losses:?})"
            )));
        }
        Ok(())
    }

    /// G at a prior draw, batch norm in inference mode.
    fn propose(&self, s0: &[f32], prompt: &Prompt, rng: &mut dyn RngCore) -> Vec<f32> {
        tch::no_grad(|| {
            let c = self.condition(s0, std::slice::from_ref(prompt));
            let z = self.noise(rng, 1);
            crate::tensors::to_vec(&self.generate(&z, &c, false).view([-1]))
        })
    }

    fn columns(&self) -> &'static [&'static str] {
        &CVAE_GAN_COLUMNS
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
        let l = w.sums;
        [
            l.reconstruction,
            l.kl,
            l.discriminator,
            l.feature_matching,
            l.classifier,
        ]
        .map(mean)
        .to_vec()
    }

    fn save(&self, dir: &Path, name: &str) -> Result<()> {
        save_network(&self.vs, &self.opt, dir, &format!("{name}_gen"))?;
        save_network(&self.d_vs, &self.d_opt, dir, &format!("{name}_disc"))?;
        self.classifier.save(dir, &format!("{name}_classifier"))?;
        save_json(&self.window, dir, name)
    }

    fn load(&mut self, dir: &Path, name: &str) -> Result<()> {
        load_network(&mut self.vs, &mut self.opt, dir, &format!("{name}_gen"))?;
        load_network(
            &mut self.d_vs,
            &mut self.d_opt,
            dir,
            &format!("{name}_disc"),
        )?;
        self.classifier.load(dir, &format!("{name}_classifier"))?;
        self.window = load_json(dir, name)?;
        Ok(())
    }
}

#[cfg(test)]
#[path = "cvae_gan_tests.rs"]
mod tests;
