//! Step 8, shading (methods.md §2.8): each untraced entry's visibility is its recovered
//! luminance over its unshadowed luminance, V̂_ij = L̂_ij / U_ij, or where the slice is not
//! recovered its prediction, 1 or 0; traced entries are exact; a gather point's radiance is
//! Σ_j V̂_ij · U_ij (RGB), summed in f64 in column order.

use glam::{DVec3, Vec3};

use super::matrix::{Entry, Reduced};
use super::prediction::Guesses;
use super::recovery::recovered;
use super::separation::Separated;

/// V̂ of entry `k`: 1 or 0 where traced, else its recovered luminance (from `recovery`, when
/// given) over its unshadowed luminance, or its prediction in `guesses`, 1 or 0; 0 where
/// `U = 0`.
#[inline]
pub fn visibility(
    matrix: &Reduced,
    guesses: &Guesses,
    recovery: Option<&Separated>,
    k: usize,
) -> f64 {
    match matrix.state[k] {
        Entry::Zero | Entry::Blocked => 0.0,
        Entry::Visible => 1.0,
        Entry::Unknown => match recovery {
            Some(s) => recovered(s, matrix, k) / matrix.u[k] as f64,
            None if guesses.visible(k) => 1.0,
            None => 0.0,
        },
    }
}

/// The radiance of every row of `matrix`, from the recovered matrix where `recovery` is given,
/// else from the predictions `guesses`.
pub fn shade(matrix: &Reduced, guesses: &Guesses, recovery: Option<&Separated>) -> Vec<Vec3> {
    let mut radiance = vec![DVec3::ZERO; matrix.m];
    for j in 0..matrix.n {
        for (i, row) in radiance.iter_mut().enumerate() {
            let k = matrix.at(i, j);
            if matrix.state[k] == Entry::Zero {
                continue;
            }
            let v = visibility(matrix, guesses, recovery, k);
            if v != 0.0 {
                *row += matrix.u_rgb[k].as_dvec3() * v;
            }
        }
    }
    radiance.into_iter().map(|r| r.as_vec3()).collect()
}
