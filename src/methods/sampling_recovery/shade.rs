//! Step 8, shading (methods.md §2.8): each untraced entry's visibility is its recovered
//! luminance over its unshadowed luminance, V̂_ij = L̂_ij / U_ij, or where the slice is not
//! recovered its prediction, 1 or 0; traced entries are exact; a gather point's radiance is
//! Σ_j V̂_ij · U_ij (RGB), summed in f64 in column order.

use glam::{DVec3, Vec3};

use super::matrix::{Entry, Reduced};
use super::prediction::Guesses;
use super::recovery::recovered;
use super::separation::Separated;
use crate::color::luminance;
use crate::shading::ShadingPoint;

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

/// The radiance of each gather point that row `i` of `matrix` stands for (a merged row, see
/// [`merge`](super::merge)), or `None` where the row's own radiance stands: the point's own
/// unshadowed values over the slice's columns, with the row's visibility, plus what the row's
/// refinement added to its own sum over the columns (`row_radiance` less that sum). So a row's
/// points share its shadow rays but not their distances, angles and BRDF: where those change
/// across a pixel (near a light, on a curved surface) each point is shaded at its own place.
///
/// A point is shaded on its own only where its [`PROBE_COLUMNS`] largest columns of the row
/// differ from the row's by more than [`OWN_SHARE`] of their sum; columns giving less than
/// [`SMALL_SHARE`] of the row's radiance keep the row's value. Never below zero.
#[allow(clippy::too_many_arguments)]
pub fn members(
    matrix: &Reduced,
    guesses: &Guesses,
    recovery: Option<&Separated>,
    i: usize,
    row_radiance: Vec3,
    points: &[ShadingPoint],
    d_min2: f32,
    out: &mut Vec<Option<Vec3>>,
) {
    // The row's lit entries: (its luminance V̂ · U, column, V̂).
    let mut lit: Vec<(f32, u32, f64)> = Vec::new();
    let mut own = DVec3::ZERO;
    for j in 0..matrix.n {
        let k = matrix.at(i, j);
        if matrix.state[k] == Entry::Zero {
            continue;
        }
        let v = visibility(matrix, guesses, recovery, k);
        if v == 0.0 {
            continue;
        }
        own += matrix.u_rgb[k].as_dvec3() * v;
        lit.push((matrix.u[k] * v as f32, j as u32, v));
    }
    // The largest first (ties by column: deterministic).
    let probes = PROBE_COLUMNS.min(lit.len());
    if probes > 0 && probes < lit.len() {
        lit.select_nth_unstable_by(probes - 1, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    }
    let (top, rest) = lit.split_at(probes);
    let top_row: f64 = top.iter().map(|&(c, _, _)| c as f64).sum();
    let small = SMALL_SHARE * luminance(row_radiance);
    let refined = row_radiance.as_dvec3() - own;
    for p in points {
        let column = |j: u32| &matrix.columns[j as usize];
        let top_own: f64 = top
            .iter()
            .map(|&(_, j, v)| luminance(p.unshadowed(column(j), d_min2)) as f64 * v)
            .sum();
        if (top_own - top_row).abs() <= OWN_SHARE as f64 * top_row {
            out.push(None);
            continue;
        }
        let mut sum = DVec3::ZERO;
        for &(c, j, v) in top.iter().chain(rest) {
            let u = if c < small {
                matrix.u_rgb[matrix.at(i, j as usize)]
            } else {
                p.unshadowed(column(j), d_min2)
            };
            sum += u.as_dvec3() * v;
        }
        out.push(Some((sum + refined).max(DVec3::ZERO).as_vec3()));
    }
}

/// Columns on which a merged row's point is compared with the row ([`members`]).
pub const PROBE_COLUMNS: usize = 8;

/// How far a point's largest columns may differ from its row's, as a share of their sum,
/// before the point is shaded on its own ([`members`]).
pub const OWN_SHARE: f32 = 0.02;

/// Columns below this share of a row's radiance keep the row's value for its points
/// ([`members`]).
pub const SMALL_SHARE: f32 = 1e-3;

/// The columns of row `i` with the largest unshadowed luminance (at most `count`, U > 0), the
/// largest first; ties by column.
pub fn largest_columns(matrix: &Reduced, i: usize, count: usize) -> Vec<u32> {
    let mut lit: Vec<(f32, u32)> = (0..matrix.n)
        .map(|j| (matrix.u[matrix.at(i, j)], j as u32))
        .filter(|&(u, _)| u > 0.0)
        .collect();
    let order = |a: &(f32, u32), b: &(f32, u32)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
    if count < lit.len() {
        lit.select_nth_unstable_by(count, order);
        lit.truncate(count);
    }
    lit.sort_unstable_by(order);
    lit.into_iter().map(|(_, j)| j).collect()
}
