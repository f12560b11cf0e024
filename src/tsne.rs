//! A seeded 2-D t-SNE of points (issue 16's Fig. 4h) through the maintained `bhtsne` crate.
//!
//! Why the wrapping: the crate draws its random start from the thread RNG and sums in parallel
//! with rayon's work stealing, so two runs differ. Here the start is drawn from a seed and the
//! fit runs on a one-thread pool, so the same points and seed give the same picture. Features
//! are standardized first (z-scores), so a feature with a wide raw range does not decide every
//! distance alone.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{IieError, Result};

/// t-SNE settings (van der Maaten's defaults but the perplexity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TsneSettings {
    pub perplexity: f32,
    pub epochs: usize,
    /// Barnes-Hut accuracy (> 0; smaller is more exact and slower).
    pub theta: f32,
    pub seed: u64,
}

impl Default for TsneSettings {
    fn default() -> Self {
        Self {
            perplexity: 30.0,
            epochs: 1000,
            theta: 0.5,
            seed: 0,
        }
    }
}

/// Whether `settings` can embed `n` points: perplexity at least 1 (bhtsne needs
/// `3 x perplexity` neighbours per point, and `n - 1` of them), theta above 0.
pub fn check(settings: &TsneSettings, n: usize) -> Result<()> {
    let bad = |why: String| Err(IieError::Run(format!("t-SNE: {why}")));
    let TsneSettings {
        perplexity, theta, ..
    } = *settings;
    if !(perplexity.is_finite() && perplexity >= 1.0) {
        return bad(format!(
            "perplexity {perplexity} must be a number of at least 1"
        ));
    }
    if !(theta.is_finite() && theta > 0.0) {
        return bad(format!("theta {theta} must be a number above 0"));
    }
    // In f64, so a huge perplexity cannot overflow.
    let neighbours = (3.0 * f64::from(perplexity)).floor();
    if (n as f64) - 1.0 < neighbours {
        return bad(format!(
            "perplexity {perplexity} needs at least {} points, got {n}: play more episodes or \
             lower the perplexity",
            neighbours + 1.0
        ));
    }
    Ok(())
}

/// Each feature as z-scores over the points (a constant feature becomes 0).
fn standardized(points: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let d = points[0].len();
    let n = points.len() as f64;
    let mut mean = vec![0.0f64; d];
    for p in points {
        for (m, &v) in mean.iter_mut().zip(p) {
            *m += f64::from(v) / n;
        }
    }
    let mut var = vec![0.0f64; d];
    for p in points {
        for ((s, &m), &v) in var.iter_mut().zip(&mean).zip(p) {
            *s += (f64::from(v) - m).powi(2) / n;
        }
    }
    points
        .iter()
        .map(|p| {
            p.iter()
                .zip(mean.iter().zip(&var))
                .map(|(&v, (&m, &s))| {
                    if s > 1e-12 {
                        ((f64::from(v) - m) / s.sqrt()) as f32
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// Each point's `k` nearest others by Euclidean distance, nearest first, ties by index.
/// Why not the crate's own search: its vantage-point tree picks vantage points with the thread
/// RNG, so equal states (common: many episodes return to the same state) get other neighbours
/// on every run. Brute force is exact and fast enough for the few thousand points plotted.
fn nearest(data: &[Vec<f32>], k: usize) -> Vec<Vec<bhtsne::Neighbor<f32>>> {
    let k = k.min(data.len() - 1);
    data.iter()
        .enumerate()
        .map(|(i, a)| {
            let mut all: Vec<bhtsne::Neighbor<f32>> = data
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, b)| bhtsne::Neighbor {
                    index: j,
                    distance: a
                        .iter()
                        .zip(b)
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum::<f32>()
                        .sqrt(),
                })
                .collect();
            all.sort_by(|p, q| {
                p.distance
                    .total_cmp(&q.distance)
                    .then(p.index.cmp(&q.index))
            });
            all.truncate(k);
            all
        })
        .collect()
}

/// The 2-D embedding of `points` (all of one length, finite), one `[x, y]` per point.
pub fn embed(points: &[Vec<f32>], settings: &TsneSettings) -> Result<Vec<[f32; 2]>> {
    let bad = |why: String| Err(IieError::Run(format!("t-SNE: {why}")));
    check(settings, points.len())?;
    let TsneSettings {
        perplexity,
        epochs,
        theta,
        seed,
    } = *settings;
    let d = points[0].len();
    for (i, p) in points.iter().enumerate() {
        if p.len() != d {
            return bad(format!(
                "point {i} has {} features, point 0 has {d}",
                p.len()
            ));
        }
        if let Some(k) = p.iter().position(|v| !v.is_finite()) {
            return bad(format!("point {i}'s feature {k} is {}", p[k]));
        }
    }
    let data = standardized(points);
    let rows: Vec<&[f32]> = data.iter().map(Vec::as_slice).collect();
    // `check` made this at least 3 and at most n - 1.
    let neighbors = nearest(&data, (3.0 * f64::from(perplexity)).floor() as usize);
    // The original implementation's start: normal, mean 0 and standard deviation 1e-4.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start: Vec<f32> = (0..rows.len() * 2)
        .map(|_| {
            // Box-Muller
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            ((-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos() * 1e-4) as f32
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| IieError::Run(format!("t-SNE: thread pool: {e}")))?;
    let flat = pool.install(|| {
        let mut tsne: bhtsne::tSNE<f32, &[f32]> = bhtsne::tSNE::new(&rows);
        tsne.perplexity(perplexity)
            .epochs(epochs)
            .initial_embedding(start)
            .barnes_hut_with_neighbors(theta, &neighbors);
        tsne.embedding()
    });
    if flat.len() != rows.len() * 2 {
        return bad(format!(
            "the embedding has {} coordinates for {} points",
            flat.len(),
            rows.len()
        ));
    }
    if let Some(i) = flat.iter().position(|v| !v.is_finite()) {
        return bad(format!("coordinate {i} of the embedding is {}", flat[i]));
    }
    Ok(flat.chunks(2).map(|c| [c[0], c[1]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `per` points around each of `centres` in 6-D, with a little noise.
    fn clusters(centres: &[f32], per: usize, seed: u64) -> (Vec<Vec<f32>>, Vec<usize>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::new();
        let mut labels = Vec::new();
        for (c, &centre) in centres.iter().enumerate() {
            for _ in 0..per {
                points.push(
                    (0..6)
                        .map(|k| if k % 2 == c % 2 { centre } else { 0.0 } + rng.random::<f32>() * 0.3)
                        .collect(),
                );
                labels.push(c);
            }
        }
        (points, labels)
    }

    fn fast() -> TsneSettings {
        TsneSettings {
            perplexity: 10.0,
            epochs: 400,
            ..TsneSettings::default()
        }
    }

    #[test]
    fn separate_clusters_stay_apart_in_the_plane() {
        let (points, labels) = clusters(&[0.0, 3.0, -3.0], 40, 1);
        let y = embed(&points, &fast()).expect("embeds");
        assert_eq!(y.len(), points.len());
        // Each point's nearest neighbour in the plane is from its own cluster.
        let mut agree = 0;
        for i in 0..y.len() {
            let nearest = (0..y.len())
                .filter(|&j| j != i)
                .min_by(|&a, &b| {
                    let d = |j: usize| (y[i][0] - y[j][0]).powi(2) + (y[i][1] - y[j][1]).powi(2);
                    d(a).total_cmp(&d(b))
                })
                .expect("other points");
            agree += usize::from(labels[nearest] == labels[i]);
        }
        assert!(
            agree as f64 >= 0.95 * y.len() as f64,
            "{agree} of {}",
            y.len()
        );
    }

    #[test]
    fn the_same_points_and_seed_give_the_same_embedding_and_another_seed_does_not() {
        let (points, _) = clusters(&[0.0, 2.0], 30, 2);
        let a = embed(&points, &fast()).expect("embeds");
        let b = embed(&points, &fast()).expect("embeds");
        assert_eq!(a, b);
        let c = embed(&points, &TsneSettings { seed: 9, ..fast() }).expect("embeds");
        assert_ne!(a, c);
    }

    #[test]
    fn repeated_points_embed_the_same_way_every_time() {
        // Many episodes return to the same state: ties among neighbours must not make the
        // embedding vary.
        let (base, _) = clusters(&[0.0, 2.0], 12, 4);
        let points: Vec<Vec<f32>> = base
            .iter()
            .flat_map(|p| [p.clone(), p.clone(), p.clone()])
            .collect();
        let a = embed(&points, &fast()).expect("embeds");
        assert_eq!(a, embed(&points, &fast()).expect("embeds"));
    }

    #[test]
    fn neighbours_are_the_nearest_by_distance_then_index() {
        let data = vec![vec![0.0], vec![1.0], vec![-1.0], vec![3.0]];
        let n = nearest(&data, 2);
        let idx: Vec<Vec<usize>> = n
            .iter()
            .map(|r| r.iter().map(|m| m.index).collect())
            .collect();
        assert_eq!(idx, vec![vec![1, 2], vec![0, 2], vec![0, 1], vec![1, 0]]);
        assert_eq!(n[3][0].distance, 2.0);
    }

    #[test]
    fn too_few_ragged_or_non_finite_points_are_refused_with_the_reason() {
        let (points, _) = clusters(&[0.0], 20, 3);
        let err = embed(&points, &TsneSettings::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("at least 91 points, got 20"), "{err}");
        let mut ragged = clusters(&[0.0], 40, 3).0;
        ragged[5].pop();
        let err = embed(&ragged, &fast()).unwrap_err().to_string();
        assert!(err.contains("point 5 has 5 features"), "{err}");
        let mut nan = clusters(&[0.0], 40, 3).0;
        nan[7][2] = f32::NAN;
        let err = embed(&nan, &fast()).unwrap_err().to_string();
        assert!(err.contains("point 7's feature 2 is NaN"), "{err}");
        for (perplexity, expected) in [
            (0.0, "perplexity 0 must be"),
            (0.2, "perplexity 0.2 must be"),
            (1e20, "points, got 40"),
            (f32::NAN, "perplexity NaN must be"),
        ] {
            let settings = TsneSettings {
                perplexity,
                ..fast()
            };
            let err = embed(&clusters(&[0.0], 40, 3).0, &settings)
                .unwrap_err()
                .to_string();
            assert!(err.contains(expected), "{perplexity}: {err}");
        }
        // The smallest allowed perplexity embeds.
        let one = TsneSettings {
            perplexity: 1.0,
            ..fast()
        };
        assert_eq!(
            embed(&clusters(&[0.0], 4, 3).0, &one)
                .expect("4 points")
                .len(),
            4
        );
    }

    #[test]
    fn standardizing_gives_zero_mean_unit_spread_and_zeroes_constant_features() {
        let points = vec![vec![1.0, 5.0], vec![3.0, 5.0]];
        assert_eq!(standardized(&points), vec![vec![-1.0, 0.0], vec![1.0, 0.0]]);
    }
}
