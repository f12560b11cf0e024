//! Statistics over seeds, shared by `iie report` (its table) and `iie plot` (its bands) so the
//! numbers in a table and the band in a figure always agree: the mean and the half-width of a
//! 95% confidence interval from Student's t, which matters at the 3 to 5 seeds a paper runs
//! (t = 4.303 at 3 seeds, against 1.96 for a normal approximation).

/// Arithmetic mean (NaN for no values).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.iter().sum::<f64>() / values.len() as f64
}

/// Sample standard deviation, with Bessel's correction (n - 1); NaN for fewer than two values.
pub fn sample_sd(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return f64::NAN;
    }
    let m = mean(values);
    (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
}

/// The 97.5% quantile of Student's t with `dof` degrees of freedom (tabulated to 3 decimals for
/// 1..=30; beyond, the normal's 1.960). `dof` 0 has no interval: NaN.
pub fn t_975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::NAN,
        d => TABLE.get(d - 1).copied().unwrap_or(1.960),
    }
}

/// Mean and half-width of the 95% confidence interval of the mean, `t_975(n - 1) * sd /
/// sqrt(n)`; the half-width is 0 for one value (no spread to estimate), both NaN for none.
pub fn mean_ci95(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    match n {
        0 => (f64::NAN, f64::NAN),
        1 => (values[0], 0.0),
        _ => (
            mean(values),
            t_975(n - 1) * sample_sd(values) / (n as f64).sqrt(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() < tol
    }

    #[test]
    fn three_seeds_by_hand() {
        // [0.2, 0.4, 0.9]: mean 0.5; squared deviations 0.09 + 0.01 + 0.16 = 0.26, / 2 = 0.13,
        // sd = 0.360555; se = sd / sqrt(3) = 0.208167; t(0.975, 2) = 4.303; ci = 0.895741.
        let v = [0.2, 0.4, 0.9];
        assert!(close(mean(&v), 0.5, 1e-12));
        assert!(close(sample_sd(&v), 0.360_555, 1e-6), "{}", sample_sd(&v));
        let (m, ci) = mean_ci95(&v);
        assert!(close(m, 0.5, 1e-12));
        assert!(close(ci, 0.895_741, 1e-6), "{ci}");
    }

    #[test]
    fn two_seeds_and_the_report_numbers_it_always_had() {
        // [0, 1]: sd = 0.7071, se = 0.5, t(1) = 12.706.
        let (m, ci) = mean_ci95(&[0.0, 1.0]);
        assert_eq!(m, 0.5);
        assert!(close(ci, 6.353, 1e-9), "{ci}");
        // [0.9, 0.7]: mean 0.8, sd 0.141421, se 0.1, ci 1.2706 (`iie report`'s "80.0 +- 127.1").
        let (m, ci) = mean_ci95(&[0.9, 0.7]);
        assert!(close(m, 0.8, 1e-12) && close(ci, 1.2706, 1e-9), "{m} {ci}");
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(mean_ci95(&[0.3]), (0.3, 0.0));
        assert_eq!(mean_ci95(&[1.0, 1.0, 1.0]), (1.0, 0.0));
        let (m, ci) = mean_ci95(&[]);
        assert!(m.is_nan() && ci.is_nan());
        assert!(sample_sd(&[0.5]).is_nan());
    }

    #[test]
    fn t_quantiles_from_the_table_then_the_normal() {
        assert!(t_975(0).is_nan());
        assert_eq!(t_975(1), 12.706);
        assert_eq!(t_975(2), 4.303);
        assert_eq!(t_975(4), 2.776);
        assert_eq!(t_975(30), 2.042);
        assert_eq!(t_975(31), 1.960);
        assert_eq!(t_975(1000), 1.960);
    }
}
