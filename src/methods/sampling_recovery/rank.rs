//! Step 6, rank estimation: the singular values of D decide the rank r of the low-rank part,
//! the smallest r keeping a share `energy` of Σσ² (methods.md §2.6), and the first r right
//! singular vectors start the separation (Y₀ = first r rows of Vᵀ, supplement §2).
//!
//! [choice] The singular values and vectors come from a randomised SVD (Halko, Martinsson &
//! Tropp 2011): the range of D sampled with `max_rank + 8` Gaussian vectors and one power
//! iteration, then an exact SVD of the small projected matrix — only the leading `max_rank`
//! values are needed, and the total energy Σσ² is ‖D‖²_F exactly.
//!
//! [choice] The energy kept adapts to the prediction: the entries predicted wrongly are noise of
//! known size (their whole unshadowed value), so a caller that knows the expected noise energy
//! passes `energy = 1 − noise / ‖D‖²` (capped at the configured share): a rank that kept the
//! noise would carry the wrong predictions into the low-rank part.

use nalgebra::DMatrix;

use crate::rng::Rng;

/// The estimated rank and the separation's start.
#[derive(Clone, Debug)]
pub struct RankEstimate {
    /// r (0 for a zero matrix).
    pub rank: usize,
    /// Y₀: r × n, orthonormal rows.
    pub y0: DMatrix<f64>,
    /// The leading singular values, descending.
    pub singular_values: Vec<f64>,
}

impl RankEstimate {
    /// No estimate (a slice that is not separated): rank 0 over `n` columns.
    pub fn none(n: usize) -> Self {
        Self {
            rank: 0,
            y0: DMatrix::zeros(0, n),
            singular_values: Vec::new(),
        }
    }
}

/// A standard normal number (Box–Muller).
fn gaussian(rng: &mut Rng) -> f64 {
    let u1 = (rng.next_f32() as f64).max(1e-12);
    let u2 = rng.next_f32() as f64;
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Estimate the rank of `d` (m × n): the smallest r whose leading singular values keep a share
/// `energy` of ‖D‖²_F, at most `max_rank`.
pub fn estimate(d: &DMatrix<f64>, energy: f64, max_rank: usize, rng: &mut Rng) -> RankEstimate {
    let (m, n) = d.shape();
    let total = d.norm_squared();
    if m == 0 || n == 0 || total == 0.0 {
        return RankEstimate {
            rank: 0,
            y0: DMatrix::zeros(0, n),
            singular_values: Vec::new(),
        };
    }
    let k = (max_rank.max(1) + 8).min(m).min(n);
    // Range finder with one power iteration.
    let omega = DMatrix::from_fn(n, k, |_, _| gaussian(rng));
    let q = (d * omega).qr().q();
    let w = d.tr_mul(&q).qr().q();
    let q = (d * w).qr().q();
    let b = q.tr_mul(d);
    let svd = b.svd(false, true);
    let vt = svd.v_t.expect("asked for V");
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let sigma: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
    let mut rank = 0;
    let mut kept = 0.0;
    while rank < sigma.len() && kept < energy * total {
        kept += sigma[rank] * sigma[rank];
        rank += 1;
    }
    let rank = rank.clamp(1, max_rank.max(1)).min(sigma.len());
    let mut y0 = DMatrix::zeros(rank, n);
    for (r, &i) in order.iter().take(rank).enumerate() {
        y0.row_mut(r).copy_from(&vt.row(i));
    }
    RankEstimate {
        rank,
        y0,
        singular_values: sigma,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_of_known_matrices() {
        // Rank 3, 60 × 40 and its transpose.
        let a = DMatrix::from_fn(60, 3, |i, k| ((i * 7 + k * 13) % 11) as f64 - 5.0);
        let b = DMatrix::from_fn(3, 40, |k, j| ((j * 5 + k * 3) % 7) as f64 + 1.0);
        let d = &a * &b;
        let mut rng = Rng::new(0, crate::rng::Domain::Method, 0);
        for m in [d.clone(), d.transpose()] {
            let r = estimate(&m, 0.999_999, 32, &mut rng);
            assert_eq!(r.rank, 3, "{:?}", r.singular_values);
            // Y₀'s rows are orthonormal and span D's row space: D Y₀ᵀ Y₀ = D.
            let y = &r.y0;
            let eye = y * y.transpose();
            assert!((eye - DMatrix::identity(3, 3)).norm() < 1e-9);
            assert!((&m * y.transpose() * y - &m).norm() < 1e-8 * m.norm());
        }
        assert_eq!(estimate(&DMatrix::zeros(5, 4), 0.99, 8, &mut rng).rank, 0);
        assert_eq!(
            estimate(&DMatrix::from_element(1, 6, 2.0), 0.99, 8, &mut rng).rank,
            1
        );
        // The leading singular values match a full SVD's.
        let a = DMatrix::from_fn(120, 70, |i, j| {
            ((i * j) % 13) as f64 / 13.0 + (i as f64 * 0.1).sin()
        });
        let full = a.clone().svd(false, false).singular_values;
        let mut full: Vec<f64> = full.iter().copied().collect();
        full.sort_by(|x, y| y.total_cmp(x));
        let r = estimate(&a, 0.999, 10, &mut rng);
        for k in 0..3 {
            assert!(
                (r.singular_values[k] - full[k]).abs() < 1e-6 * full[0],
                "{k}: {} vs {}",
                r.singular_values[k],
                full[k]
            );
        }
    }
}
