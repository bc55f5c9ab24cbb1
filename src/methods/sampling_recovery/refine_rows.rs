//! Step 9, the per-row refinement of the slice cut ([choice], not in the paper).
//!
//! The slice's cut is one for all its rows, chosen on a few probe rows (step 2): a row lit by a
//! node that the probes saw dimly keeps that node's representative for all its lights, the
//! clustering error that with every entry traced still left worst pixels up to 8× Lightcuts'
//! (thicket 3.2 against 0.40 at `--sample-rate 1`). Each row therefore refines its own cut,
//! Lightcuts-style, with the same evaluation of a node ([`CutPoint`]) and the same loop
//! ([`BoundedCut`]): the row's cut starts as the slice's nodes, each with the matrix's estimate
//! V̂_ij · U_ij (its traced or recovered visibility: no new ray) and its error bound as key, and
//! the node with the largest bound is split while that bound exceeds ε_row × the row's total,
//! up to `row_max_splits` splits. The children are evaluated with a shadow ray each, except
//! the child sharing its parent's representative where the parent's visibility was traced (a
//! predicted one is not reused: it is traced). The row's radiance is the refined cut's sum.
//!
//! Only the bounds are evaluated for every entry (as U was, in step 3); a row whose largest
//! bound is already within ε_row of its total is left as the matrix shaded it.

use glam::Vec3;

use crate::color::luminance;

use super::matrix::{Entry, Reduced};
use super::separation::Separated;
use super::shade::visibility;
use crate::light_tree::LightTree;
use crate::methods::Context;
use crate::methods::lightcuts::CutPoint;
use crate::methods::refine::{BoundedCut, Estimate, Ranked};

/// What the refinement did to a slice.
#[derive(Clone, Copy, Debug, Default)]
pub struct RowRefinement {
    /// Rows whose cut was refined (at least one split).
    pub refined_rows: usize,
    /// Rows that stopped at the split cap with a bound still above ε_row.
    pub capped_rows: usize,
    /// Shadow rays traced for the split nodes.
    pub rays: u64,
    /// Shadow rays traced to check guessed visibilities with U > ε_row × the row's total.
    pub verify_rays: u64,
}

/// Refine every row's cut of `matrix` (whose columns are the cut `nodes`), replacing its
/// radiance in `radiance` where it splits; rays are added to the matrix's per-row count.
#[allow(clippy::too_many_arguments)]
pub fn refine_rows(
    ctx: &Context,
    tree: &LightTree,
    nodes: &[u32],
    matrix: &mut Reduced,
    d: &[f64],
    recovery: Option<&Separated>,
    epsilon: f32,
    max_splits: usize,
    radiance: &mut [Vec3],
) -> RowRefinement {
    let mut out = RowRefinement::default();
    let mut cut = BoundedCut::new(epsilon);
    let mut bounds = vec![0.0f32; matrix.n];
    let mut guessed: Vec<u32> = Vec::new();
    let mut check: Vec<(u32, u32)> = Vec::new();
    for (i, row_radiance) in radiance.iter_mut().enumerate() {
        let gp = matrix.points[i];
        let point = CutPoint::new(ctx, tree, &gp);
        // Bounds first: most rows need no split, and no heap.
        let mut largest = 0.0f32;
        for (j, b) in bounds.iter_mut().enumerate() {
            *b = point.bound(nodes[j]);
            largest = largest.max(*b);
        }
        // A guessed visibility is a cluster's error too: up to its whole U. The row's untraced
        // entries with U > ε_row × its total are traced, and the row's radiance corrected.
        let mut total = luminance(*row_radiance);
        check.clear();
        check.extend(
            (0..matrix.n as u32)
                .filter(|&j| {
                    let k = matrix.at(i, j as usize);
                    matrix.state[k] == Entry::Unknown && matrix.u[k] > epsilon * total
                })
                .map(|j| (i as u32, j)),
        );
        if !check.is_empty() {
            let before: Vec<f64> = check
                .iter()
                .map(|&(_, j)| visibility(matrix, d, recovery, matrix.at(i, j as usize)))
                .collect();
            let rays_before = matrix.rays[i];
            matrix.trace(&check);
            out.verify_rays += (matrix.rays[i] - rays_before) as u64;
            let mut r = row_radiance.as_dvec3();
            for (&(_, j), v0) in check.iter().zip(before) {
                let k = matrix.at(i, j as usize);
                let v1 = visibility(matrix, d, recovery, k);
                r += matrix.u_rgb[k].as_dvec3() * (v1 - v0);
            }
            *row_radiance = r.as_vec3();
            total = luminance(*row_radiance);
        }
        if largest <= epsilon * total || largest <= 0.0 {
            continue;
        }
        cut.clear();
        guessed.clear();
        for (j, &id) in nodes.iter().enumerate() {
            let k = matrix.at(i, j);
            let v = visibility(matrix, d, recovery, k);
            if matrix.state[k] == Entry::Unknown {
                guessed.push(id);
            }
            cut.push(Ranked {
                key: bounds[j],
                id,
                item: Estimate {
                    value: (matrix.u_rgb[k].as_dvec3() * v).as_vec3(),
                    visible: matrix.state[k] == Entry::Visible,
                },
            });
        }
        guessed.sort_unstable();
        let mut rays = 0u32;
        let mut splits = 0usize;
        cut.refine(nodes.len() + max_splits, |top| {
            splits += 1;
            let traced = guessed.binary_search(&top.id).is_err();
            point.split(top, traced, &mut rays)
        });
        if splits == 0 {
            continue;
        }
        out.refined_rows += 1;
        if splits >= max_splits {
            out.capped_rows += 1;
        }
        out.rays += rays as u64;
        matrix.rays[i] += rays;
        *row_radiance = cut.sum_in_order(|&id| id);
    }
    out
}
