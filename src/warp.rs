//! Warps of uniform random numbers to directions.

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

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
