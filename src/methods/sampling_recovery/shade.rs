//! Step 8, shading (methods.md §2.8): each untraced entry's visibility is its recovered (or
//! predicted) luminance over its unshadowed luminance, V̂_ij = L̂_ij / U_ij; traced entries are
//! exact; a gather point's radiance is Σ_j V̂_ij · U_ij (RGB), summed in f64 in column order.

use glam::{DVec3, Vec3};

use super::matrix::{Entry, Reduced};
use super::recovery::recovered;
use super::separation::Separated;

/// The radiance of every row of `matrix`, from the recovered matrix where `recovery` is given,
/// else from the prediction `d`.
pub fn shade(matrix: &Reduced, d: &[f64], recovery: Option<&Separated>) -> Vec<Vec3> {
    let mut radiance = vec![DVec3::ZERO; matrix.m];
    for j in 0..matrix.n {
        for (i, row) in radiance.iter_mut().enumerate() {
            let k = matrix.at(i, j);
            let v = match matrix.state[k] {
                Entry::Zero | Entry::Blocked => continue,
                Entry::Visible => 1.0,
                Entry::Unknown => {
                    let l = match recovery {
                        Some(s) => recovered(s, matrix, k),
                        None => d[k],
                    };
                    l / matrix.u[k] as f64
                }
            };
            *row += matrix.u_rgb[k].as_dvec3() * v;
        }
    }
    radiance.into_iter().map(|r| r.as_vec3()).collect()
}
