//! Algorithm 1 (prompt sampling) as a pure function of the generator's logits and an RNG.
//!
//! Each categorical's log-probability is tilted towards high values,
//! `log P*(v) = log p(v) + kappa * (v - low) / (high - low)`, with `low = 0` and `high` the
//! largest class (10 for I, E_max for T, 20 for R), and sampled in the order I, then T given I,
//! then R given (I, T). The timestep's `high` can be lowered (Algorithm 1's `T_max = E_t^M`,
//! the longest segment in memory): classes above it are never drawn.

use rand::Rng;

use crate::iie::prompt::Prompt;

/// The paper's preference for high values.
pub const KAPPA: f32 = 10.0;

/// `log_softmax(logits)[v] + kappa * v / (len - 1)` for each class `v`.
pub fn tilt(logits: &[f32], kappa: f32) -> Vec<f32> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let log_z = max + logits.iter().map(|&l| (l - max).exp()).sum::<f32>().ln();
    let span = logits.len().saturating_sub(1).max(1) as f32;
    logits
        .iter()
        .enumerate()
        .map(|(v, &l)| l - log_z + kappa * v as f32 / span)
        .collect()
}

/// [`tilt`] over the classes `0..=high` only: the tilt spans `0..=high` and classes above
/// `high` get -inf, so a class the data never reached cannot win on the tilt alone.
pub fn tilt_below(logits: &[f32], kappa: f32, high: usize) -> Vec<f32> {
    if logits.is_empty() {
        return Vec::new();
    }
    let high = high.min(logits.len() - 1);
    let mut t = tilt(&logits[..=high], kappa);
    t.resize(logits.len(), f32::NEG_INFINITY);
    t
}

/// Samples a class from unnormalised log-probabilities (NaN and -inf entries are never drawn;
/// class 0 if nothing is drawable).
pub fn sample_categorical<R: Rng + ?Sized>(log_probs: &[f32], rng: &mut R) -> usize {
    let max = log_probs
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .fold(f32::NEG_INFINITY, f32::max);
    if !max.is_finite() {
        return 0;
    }
    let weights: Vec<f64> = log_probs
        .iter()
        .map(|&l| {
            if l.is_nan() {
                0.0
            } else {
                f64::from(l - max).exp()
            }
        })
        .collect();
    let total: f64 = weights.iter().sum();
    let mut x = rng.random::<f64>() * total;
    for (i, &w) in weights.iter().enumerate() {
        if x < w {
            return i;
        }
        x -= w;
    }
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
}

/// Algorithm 1. `timestep_logits(i)` gives p(T | s0, I = i)'s logits; `return_logits(i, t)`
/// gives p(R | s0, I = i, T = t)'s logits.
pub fn sample_prompt<R, FT, FR>(
    influence_logits: &[f32],
    timestep_logits: FT,
    return_logits: FR,
    kappa: f32,
    rng: &mut R,
) -> Prompt
where
    R: Rng + ?Sized,
    FT: FnOnce(usize) -> Vec<f32>,
    FR: FnOnce(usize, usize) -> Vec<f32>,
{
    sample_prompt_below(
        influence_logits,
        timestep_logits,
        return_logits,
        kappa,
        usize::MAX,
        rng,
    )
}

/// [`sample_prompt`] with T drawn from `0..=timestep_high` (see [`tilt_below`]).
pub fn sample_prompt_below<R, FT, FR>(
    influence_logits: &[f32],
    timestep_logits: FT,
    return_logits: FR,
    kappa: f32,
    timestep_high: usize,
    rng: &mut R,
) -> Prompt
where
    R: Rng + ?Sized,
    FT: FnOnce(usize) -> Vec<f32>,
    FR: FnOnce(usize, usize) -> Vec<f32>,
{
    let influence = sample_categorical(&tilt(influence_logits, kappa), rng);
    let timestep_to_go = sample_categorical(
        &tilt_below(&timestep_logits(influence), kappa, timestep_high),
        rng,
    );
    let return_to_go =
        sample_categorical(&tilt(&return_logits(influence, timestep_to_go), kappa), rng);
    Prompt {
        timestep_to_go,
        return_to_go,
        influence,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn tilt_adds_kappa_times_normalised_value_to_log_probs() {
        let uniform = vec![0.3f32; 11];
        let t = tilt(&uniform, 10.0);
        let log_p = -(11f32).ln();
        for (v, &x) in t.iter().enumerate() {
            assert!((x - (log_p + v as f32)).abs() < 1e-5, "{v}: {x}");
        }
        // the top class is e^10 times likelier than the bottom one
        assert!(((t[10] - t[0]) - 10.0).abs() < 1e-5);
        // kappa = 0 leaves the distribution unchanged
        let t0 = tilt(&[0.0, (3f32).ln()], 0.0);
        assert!((t0[0].exp() - 0.25).abs() < 1e-6 && (t0[1].exp() - 0.75).abs() < 1e-6);
    }

    #[test]
    fn tilt_shifts_mass_towards_high_values() {
        // p strongly prefers 0 (log-odds 8 against every other class); the tilt with
        // kappa = 10 still moves most mass to the top.
        let mut logits = vec![0.0f32; 11];
        logits[0] = 8.0;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let draws: Vec<usize> = (0..2000)
            .map(|_| sample_categorical(&tilt(&logits, KAPPA), &mut rng))
            .collect();
        let top = draws.iter().filter(|&&v| v == 10).count() as f64 / 2000.0;
        let bottom = draws.iter().filter(|&&v| v == 0).count() as f64 / 2000.0;
        // P*(10) ∝ e^10, P*(0) ∝ e^8, P*(9) ∝ e^9 ...
        let z: f64 = (0..11)
            .map(|v| if v == 0 { 8f64.exp() } else { (v as f64).exp() })
            .sum();
        assert!((top - 10f64.exp() / z).abs() < 0.04, "top {top}");
        assert!((bottom - 8f64.exp() / z).abs() < 0.03, "bottom {bottom}");
        let untilted = (0..2000)
            .filter(|_| sample_categorical(&tilt(&logits, 0.0), &mut rng) == 0)
            .count();
        assert!(untilted > 1800, "without the tilt class 0 dominates");
    }

    #[test]
    fn sampling_order_is_i_then_t_given_i_then_r_given_i_t() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut seen = Vec::new();
        // a hugely peaked I makes the draw deterministic; T and R peak where the condition says
        let mut i_logits = vec![-100.0f32; 11];
        i_logits[4] = 100.0;
        let p = sample_prompt(
            &i_logits,
            |i| {
                seen.push(("T", i, 0));
                let mut l = vec![-100.0f32; 61];
                l[i * 3] = 100.0;
                l
            },
            |i, t| {
                let mut l = vec![-100.0f32; 21];
                l[(i + t) % 21] = 100.0;
                l
            },
            KAPPA,
            &mut rng,
        );
        assert_eq!(seen, vec![("T", 4, 0)]);
        assert_eq!(
            p,
            Prompt {
                influence: 4,
                timestep_to_go: 12,
                return_to_go: 16
            }
        );
    }

    #[test]
    fn tilt_below_spans_the_allowed_classes_and_excludes_the_rest() {
        let uniform = vec![0.0f32; 61];
        let t = tilt_below(&uniform, KAPPA, 20);
        assert_eq!(t.len(), 61);
        assert!(t[21..].iter().all(|&x| x == f32::NEG_INFINITY));
        // the full kappa spans 0..=20: class 20 is e^10 times likelier than class 0
        assert!(((t[20] - t[0]) - KAPPA).abs() < 1e-5);
        assert!(((t[10] - t[0]) - KAPPA / 2.0).abs() < 1e-5);
        // a high beyond the classes is the plain tilt
        assert_eq!(tilt_below(&uniform, KAPPA, 1000), tilt(&uniform, KAPPA));
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let draws: Vec<usize> = (0..2000)
            .map(|_| sample_categorical(&tilt_below(&uniform, KAPPA, 20), &mut rng))
            .collect();
        assert!(draws.iter().all(|&v| v <= 20));
        // untilted-by-the-cap sampling would put ~90% above 20 (the tilt's mass near 60)
        let top = draws.iter().filter(|&&v| v >= 15).count() as f64 / 2000.0;
        assert!(
            top > 0.8,
            "mass moves to the top of the allowed range: {top}"
        );
    }

    #[test]
    fn sample_prompt_below_never_draws_t_above_the_cap() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..300 {
            let p = sample_prompt_below(
                &[0.0; 11],
                |_| vec![0.0; 61],
                |_, _| vec![0.0; 21],
                KAPPA,
                12,
                &mut rng,
            );
            assert!(p.timestep_to_go <= 12, "{p:?}");
        }
    }

    #[test]
    fn sampling_ignores_nan_and_neg_infinity() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..100 {
            let v = sample_categorical(&[f32::NAN, f32::NEG_INFINITY, 0.0], &mut rng);
            assert_eq!(v, 2);
        }
        assert_eq!(sample_categorical(&[f32::NAN], &mut rng), 0);
    }
}
