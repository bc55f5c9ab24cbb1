//! Step 8, shading (methods.md §2.8): each untraced entry's visibility is its recovered (or
//! predicted) luminance over its unshadowed luminance, V̂_ij = L̂_ij / U_ij; traced entries are
//! exact; a gather point's radiance is Σ_j V̂_ij · U_ij (RGB), summed in f64 in column order.

use glam::{DVec3, Vec3};

use super::matrix::{Entry, Reduced};
use super::recovery::recovered;
use super::separation::Separated;

/// V̂ of entry `k`: 1 or 0 where traced, else its recovered (from `recovery`, when given) or
/// predicted (`d`) luminance over its unshadowed luminance; 0 where `U = 0`.
pub fn visibility(matrix: &Reduced, d: &[f64], recovery: Option<&Separated>, k: usize) -> f64 {
    match matrix.state[k] {
        Entry::Zero | Entry::Blocked => 0.0,
        Entry::Visible => 1.0,
        Entry::Unknown => {
            let l = match recovery {
                Some(s) => recovered(s, matrix, k),
                None => d[k],
            };
            l / matrix.u[k] as f64
        }
    }
}

/// The radiance of every row of `matrix`, from the recovered matrix where `recovery` is given,
/// else from the prediction `d`.
pub fn shade(matrix: &Reduced, d: &[f64], recovery: Option<&Separated>) -> Vec<Vec3> {
    let mut radiance = vec![DVec3::ZERO; matrix.m];
    for j in 0..matrix.n {
        for (i, row) in radiance.iter_mut().enumerate() {
            let k = matrix.at(i, j);
            if matrix.state[k] == Entry::Zero {
                continue;
            }
            let v = visibility(matrix, d, recovery, k);
            if v != 0.0 {
                *row += matrix.u_rgb[k].as_dvec3() * v;
            }
        }
    }
    radiance.into_iter().map(|r| r.as_vec3()).collect()
}
