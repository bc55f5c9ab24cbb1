//! Warps of uniform random numbers to directions, and to indices of a discrete distribution.

use std::f32::consts::PI;

use glam::Vec3;

/// Uniform sampling of the hemisphere around `n` weighted by cosine (pdf cos θ / π).
pub fn sample_cosine(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    let z = (1.0 - u1).max(0.0).sqrt();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

/// Uniform sampling of the unit sphere (pdf 1 / 4π).
pub fn sample_sphere(u1: f32, u2: f32) -> Vec3 {
    let z = 1.0 - 2.0 * u1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// A discrete distribution over `0..n`, each index with probability ∝ its weight; sampled by
/// inverting its cumulative distribution.
#[derive(Clone, Debug, Default)]
pub struct Discrete {
    cdf: Vec<f64>,
    pdf: Vec<f32>,
}

impl Discrete {
    /// The distribution ∝ `weights` (non-negative, with a positive sum unless empty).
    pub fn new(weights: &[f64]) -> Self {
        let total: f64 = weights.iter().sum();
        let mut acc = 0.0;
        let cdf = weights
            .iter()
            .map(|w| {
                acc += w / total;
                acc
            })
            .collect();
        let pdf = weights.iter().map(|w| (w / total) as f32).collect();
        Self { cdf, pdf }
    }

    /// Whether there is no index to choose.
    pub fn is_empty(&self) -> bool {
        self.cdf.is_empty()
    }

    /// The probability of index `i`.
    pub fn pdf(&self, i: usize) -> f32 {
        self.pdf[i]
    }

    /// The index that the uniform number `u` in [0, 1) chooses (not empty).
    pub fn sample(&self, u: f32) -> usize {
        self.cdf
            .partition_point(|&c| c <= u as f64)
            .min(self.cdf.len() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    #[test]
    fn discrete_samples_follow_the_weights() {
        let d = Discrete::new(&[1.0, 0.0, 3.0]);
        assert_eq!((d.pdf(0), d.pdf(1), d.pdf(2)), (0.25, 0.0, 0.75));
        assert_eq!(d.sample(0.0), 0);
        assert_eq!(d.sample(0.2499), 0);
        assert_eq!(d.sample(0.25), 2);
        assert_eq!(d.sample(0.9999999), 2);
        assert!(Discrete::new(&[]).is_empty());
    }

    #[test]
    fn cosine_samples_have_the_right_mean() {
        let mut rng = Rng::new(0, Domain::Method, 1);
        let n = Vec3::new(1.0, 1.0, 0.0).normalize();
        let mut mean_cos = 0.0;
        for _ in 0..100_000 {
            let d = sample_cosine(n, rng.next_f32(), rng.next_f32());
            assert!(d.dot(n) >= -1e-6);
            mean_cos += d.dot(n) as f64;
        }
        // E[cos θ] under pdf cos θ / π is 2/3.
        assert!((mean_cos / 100_000.0 - 2.0 / 3.0).abs() < 0.005);
    }
}
