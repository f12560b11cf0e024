//! Acting with a stochastic policy: a categorical draw from the softmax of the actor's logits
//! over the available actions only (unavailable ones have probability exactly 0).

/// The action whose cumulative probability first exceeds `u` (in `[0, 1)`), over the softmax
/// of `logits` restricted to `mask`. Falls back to the last available action when rounding
/// leaves `u` above the total, and to 0 when nothing is available (the env refuses that).
pub fn sample_masked(logits: &[f32], mask: &[bool], u: f64) -> usize {
    let max = logits
        .iter()
        .zip(mask)
        .filter(|(_, &ok)| ok)
        .map(|(&l, _)| f64::from(l))
        .fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return 0;
    }
    // exp(l - max) keeps every term in (0, 1] whatever the logits' scale.
    let weight = |l: f32| (f64::from(l) - max).exp();
    let total: f64 = logits
        .iter()
        .zip(mask)
        .filter(|(_, &ok)| ok)
        .map(|(&l, _)| weight(l))
        .sum();
    let target = u * total;
    let mut acc = 0.0;
    let mut last = 0;
    for (a, (&l, &ok)) in logits.iter().zip(mask).enumerate() {
        if !ok {
            continue;
        }
        acc += weight(l);
        last = a;
        if target < acc {
            return a;
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn never_picks_an_unavailable_action() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // The unavailable actions have by far the largest logits.
        let logits = [50.0, 0.0, 80.0, 0.5, 1e9];
        let mask = [false, true, false, true, false];
        let mut counts = [0usize; 5];
        for _ in 0..5000 {
            counts[sample_masked(&logits, &mask, rng.random::<f64>())] += 1;
        }
        assert_eq!((counts[0], counts[2], counts[4]), (0, 0, 0), "{counts:?}");
        // softmax(0, 0.5): p(3) = 0.6225
        let p3 = counts[3] as f64 / 5000.0;
        assert!((p3 - 0.6225).abs() < 0.03, "{p3}");
        assert_eq!(sample_masked(&logits, &mask, 0.999_999_999_9), 3);
        assert_eq!(sample_masked(&logits, &mask, 0.0), 1);
        assert_eq!(sample_masked(&[1.0, 2.0], &[false, false], 0.5), 0);
        assert_eq!(
            sample_masked(&[f32::NEG_INFINITY, 3.0], &[true, true], 0.0),
            1
        );
    }
}
