//! PPO's loss terms on tensors, as in the MAPPO reference (`r_mappo.py`): the clipped
//! surrogate, the masked-softmax policy's log-probabilities and entropy, and the (optionally
//! clipped) Huber or squared value loss. Every mean is over `mask`ed entries only.

use tch::{Kind, Tensor};

use super::config::{PpoSettings, ValueLoss};

/// Logits of unavailable actions are set to this before the softmax (exp underflows to 0).
const MASKED: f64 = -1e10;

/// Log-probabilities of `actions` (`[.., 1]` indices) and the policy's entropy, both `[..]`,
/// from logits `[.., A]` with `unavailable` (`[.., A]`, bool) actions removed.
pub fn log_prob_entropy(
    logits: &Tensor,
    unavailable: &Tensor,
    actions: &Tensor,
) -> (Tensor, Tensor) {
    let logp_all = logits
        .masked_fill(unavailable, MASKED)
        .log_softmax(-1, Kind::Float);
    let p = logp_all.exp();
    // 0 * (-1e10) is 0, so unavailable actions add nothing to the entropy.
    let entropy = -(&p * &logp_all).sum_dim_intlist(-1, false, Kind::Float);
    (logp_all.gather(-1, actions, false).squeeze_dim(-1), entropy)
}

/// `sum(x * mask) / max(sum(mask), 1)`.
pub fn masked_mean(x: &Tensor, mask: &Tensor) -> Tensor {
    (x * mask).sum(Kind::Float) / mask.sum(Kind::Float).clamp_min(1.0)
}

/// `-mean(min(ratio * adv, clamp(ratio, 1 - clip, 1 + clip) * adv))`, ratio = exp(logp - old).
pub fn clipped_surrogate(
    logp: &Tensor,
    old_logp: &Tensor,
    adv: &Tensor,
    mask: &Tensor,
    clip: f64,
) -> Tensor {
    let ratio = (logp - old_logp).exp();
    let surr1 = &ratio * adv;
    let surr2 = ratio.clamp(1.0 - clip, 1.0 + clip) * adv;
    -masked_mean(&surr1.min_other(&surr2), mask)
}

/// Huber: `e^2 / 2` within `delta`, `delta * (|e| - delta / 2)` beyond (on both sides; the
/// reference's version drops the `e < -delta` side, a bug not copied here).
pub fn huber(e: &Tensor, delta: f64) -> Tensor {
    let a = e.abs();
    let quadratic = e.square() * 0.5;
    let linear = (&a - delta / 2.0) * delta;
    quadratic.where_self(&a.le(delta), &linear)
}

/// The value loss of `values` against `targets` (both normalised when value norm is on),
/// with the reference's clipping around `old_values` when `value_clip`.
pub fn value_loss(
    values: &Tensor,
    old_values: &Tensor,
    targets: &Tensor,
    mask: &Tensor,
    s: &PpoSettings,
) -> Tensor {
    let score = |e: &Tensor| match s.value_loss {
        ValueLoss::Huber => huber(e, s.huber_delta),
        ValueLoss::Mse => e.square() * 0.5,
    };
    let original = score(&(targets - values));
    let per = if s.value_clip {
        let clipped = old_values + (values - old_values).clamp(-s.clip, s.clip);
        original.max_other(&score(&(targets - clipped)))
    } else {
        original
    };
    masked_mean(&per, mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    fn close(x: &Tensor, want: f64) {
        let got = x.double_value(&[]);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn the_clipped_surrogate_on_a_tiny_batch() {
        // ratios 1.5, 0.5, 1.1 and a masked-out 3.0; advantages 2, -1, -3, 100.
        let old = t(&[0.0, 0.0, 0.0, 0.0]);
        let logp = t(&[1.5f32.ln(), 0.5f32.ln(), 1.1f32.ln(), 3.0f32.ln()]);
        let adv = t(&[2.0, -1.0, -3.0, 100.0]);
        let mask = t(&[1.0, 1.0, 1.0, 0.0]);
        // min(1.5*2, 1.2*2) = 2.4; min(0.5*-1, 0.8*-1) = -0.8; min(1.1*-3, 1.1*-3) = -3.3
        // loss = -(2.4 - 0.8 - 3.3) / 3 = 1.7 / 3
        close(&clipped_surrogate(&logp, &old, &adv, &mask, 0.2), 1.7 / 3.0);
        // The gradient flows only where the min picks the unclipped term: the first two pick
        // the clipped one (1.2 * 2, 0.8 * -1), so 0; the third's is -(1.1 * -3) / 3.
        let logp = logp.set_requires_grad(true);
        clipped_surrogate(&logp, &old, &adv, &mask, 0.2).backward();
        let g: Vec<f32> = Vec::try_from(logp.grad()).expect("grad");
        let want = [0.0, 0.0, 3.3 / 3.0, 0.0];
        for (a, b) in g.iter().zip(want) {
            assert!((f64::from(*a) - b).abs() < 1e-5, "{g:?}");
        }
    }

    #[test]
    fn masked_log_probs_and_entropy() {
        // Two of three actions available with equal logits: p = 0.5 each.
        let logits = t(&[3.0, 3.0, 99.0]).view([1, 3]);
        let unavailable = t(&[0.0, 0.0, 1.0]).view([1, 3]).gt(0.5);
        let actions = Tensor::from_slice(&[1i64]).view([1, 1]);
        let (logp, ent) = log_prob_entropy(&logits, &unavailable, &actions);
        close(&logp.sum(Kind::Float), 0.5f64.ln());
        close(&ent.sum(Kind::Float), 2f64.ln());
    }

    #[test]
    fn huber_and_the_clipped_value_loss() {
        close(&huber(&t(&[3.0]), 2.0).sum(Kind::Float), 2.0 * (3.0 - 1.0));
        close(&huber(&t(&[-3.0]), 2.0).sum(Kind::Float), 4.0);
        close(&huber(&t(&[1.0]), 2.0).sum(Kind::Float), 0.5);
        let s = PpoSettings {
            huber_delta: 10.0,
            clip: 0.2,
            ..Default::default()
        };
        // values 1.0 (old 0.0), target 2.0: clipped value 0.2 -> error 1.8 beats 1.0.
        // values 0.1 (old 0.0), target -1.0: clipped is the value itself -> 1.1.
        let v = t(&[1.0, 0.1]);
        let old = t(&[0.0, 0.0]);
        let y = t(&[2.0, -1.0]);
        let mask = t(&[1.0, 1.0]);
        let want = (0.5 * 1.8f64.powi(2) + 0.5 * 1.1f64.powi(2)) / 2.0;
        close(&value_loss(&v, &old, &y, &mask, &s), want);
        let plain = PpoSettings {
            value_clip: false,
            ..s
        };
        close(
            &value_loss(&v, &old, &y, &mask, &plain),
            (0.5 + 0.5 * 1.21) / 2.0,
        );
    }
}
