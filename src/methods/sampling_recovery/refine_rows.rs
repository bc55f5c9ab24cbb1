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
//! A row's bounds start loose: per block of [`BLOCK`] consecutive rows of the slice, each
//! node's bound over the block's box of points, cone of normals and BRDF peak
//! ([`GatherCluster`], Multidimensional Lightcuts' bound), an 8th of the evaluations (blocks
//! of 16 rows left 15.6 M exact bounds to evaluate at the rows on the Cornell box at 256², 10k
//! VPLs, defaults; blocks of 8, 10.8 M). A row whose largest loose bound is within ε_row of
//! its total is left as the matrix shaded it (that total is the shading's sum, which differs
//! from the cut's own sum by rounding: a row within rounding of the threshold may be left
//! where the cut would split, so the block size can change such a row).
//! Otherwise the nodes whose loose bound is above ε_row × the total get their own bound at
//! the row, and a row none of whose own bounds is above it is left too. The others start their
//! cut from these keys, the nodes with keys below the threshold held out of the heap
//! ([`BoundedCut::hold`]), and a loose key left is tightened only when it is the largest
//! ([`BoundedCut::refine_lazy`]), so that the splits are those of the exact bounds.

use glam::{DVec3, Vec3};

use crate::color::luminance;

use super::matrix::{Entry, Reduced};
use super::separation::Separated;
use super::shade::visibility;
use crate::light_tree::LightTree;
use crate::light_tree::bounds::GatherCluster;
use crate::light_tree::cone::Cone;
use crate::methods::Context;
use crate::methods::lightcuts::CutPoint;
use crate::methods::refine::{BoundedCut, Estimate, Ranked};
use crate::shading::brdf_peak;

/// Rows per block of the loose bounds.
pub const BLOCK: usize = 8;

/// Rows per copy of the matrix's entries into row order ([`Block`]): longer runs of each
/// column than the bounds' blocks, for the memory's prefetching.
const COPY: usize = 64;

/// Margin of a loose bound over the exact ones it bounds, for the rounding of their different
/// formulas.
const LOOSE_MARGIN: f32 = 1.0 + 1e-4;

/// Per block of [`BLOCK`] rows, per column: the node's bound over the block's points (0 for
/// a leaf), row-major by block.
fn block_bounds(ctx: &Context, tree: &LightTree, nodes: &[u32], matrix: &Reduced) -> Vec<f32> {
    let mut out = Vec::with_capacity(matrix.m.div_ceil(BLOCK) * nodes.len());
    for block in matrix.points.chunks(BLOCK) {
        let mut cluster = GatherCluster {
            lo: Vec3::INFINITY,
            hi: Vec3::NEG_INFINITY,
            cone: Cone::direction(block[0].normal),
            brdf_max: Vec3::ZERO,
        };
        for gp in block {
            cluster.lo = cluster.lo.min(gp.position);
            cluster.hi = cluster.hi.max(gp.position);
            cluster.cone = Cone::union(cluster.cone, Cone::direction(gp.normal));
            let m = &ctx.scene.materials[gp.material as usize];
            cluster.brdf_max = cluster.brdf_max.max(brdf_peak(m));
        }
        out.extend(nodes.iter().map(|&id| {
            let node = tree.node(id);
            if node.is_leaf() {
                0.0
            } else {
                cluster.bound(node, ctx.shading.d_min2) * LOOSE_MARGIN
            }
        }));
    }
    out
}

/// The entries of up to [`COPY`] rows of a matrix, row by row.
#[derive(Default)]
struct Block {
    state: Vec<Entry>,
    u: Vec<f32>,
    rgb: Vec<Vec3>,
    vis: Vec<f64>,
}

impl Block {
    /// The rows from `first` (at most [`COPY`] of them).
    fn fill(&mut self, matrix: &Reduced, d: &[f64], recovery: Option<&Separated>, first: usize) {
        let (n, rows) = (matrix.n, COPY.min(matrix.m - first));
        self.state.resize(rows * n, Entry::Zero);
        self.u.resize(rows * n, 0.0);
        self.rgb.resize(rows * n, Vec3::ZERO);
        self.vis.resize(rows * n, 0.0);
        for j in 0..n {
            for r in 0..rows {
                let (k, b) = (matrix.at(first + r, j), r * n + j);
                self.state[b] = matrix.state[k];
                self.u[b] = matrix.u[k];
                self.rgb[b] = matrix.u_rgb[k];
                self.vis[b] = visibility(matrix, d, recovery, k);
            }
        }
    }
}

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
    let loose = block_bounds(ctx, tree, nodes, matrix);
    // The slice's nodes by id, for the lazy bounds: (id, column).
    let mut by_id: Vec<(u32, u32)> = nodes
        .iter()
        .enumerate()
        .map(|(j, &id)| (id, j as u32))
        .collect();
    by_id.sort_unstable();
    // The column of a node of the slice's cut (none for a split node's child).
    let column_of = |id: u32| {
        by_id
            .binary_search_by_key(&id, |&(id, _)| id)
            .ok()
            .map(|k| by_id[k].1 as usize)
    };
    let mut exact = vec![false; matrix.n];
    let (mut values, mut keys): (Vec<Vec3>, Vec<f32>) = (Vec::new(), Vec::new());
    let mut check: Vec<(u32, u32)> = Vec::new();
    // The block's entries row by row (the matrix is stored column by column, and a row's
    // walk across its columns missed the cache on every entry): state, U, RGB U, visibility.
    let n = matrix.n;
    let mut block = Block::default();
    for (i, row_radiance) in radiance.iter_mut().enumerate() {
        if i % COPY == 0 {
            block.fill(matrix, d, recovery, i);
        }
        let row = (i % COPY) * n;
        let gp = matrix.points[i];
        let point = CutPoint::new(ctx, tree, &gp);
        // Loose bounds first: most rows need no split, and no heap.
        let bounds = &loose[(i / BLOCK) * n..][..n];
        let largest = bounds.iter().fold(0.0f32, |a, &b| a.max(b));
        // A guessed visibility is a cluster's error too: up to its whole U. The row's untraced
        // entries with U > ε_row × its total are traced, and the row's radiance corrected.
        let mut total = luminance(*row_radiance);
        check.clear();
        check.extend(
            (0..n as u32)
                .filter(|&j| {
                    let b = row + j as usize;
                    block.state[b] == Entry::Unknown && block.u[b] > epsilon * total
                })
                .map(|j| (i as u32, j)),
        );
        if !check.is_empty() {
            let rays_before = matrix.rays[i];
            matrix.trace(&check);
            out.verify_rays += (matrix.rays[i] - rays_before) as u64;
            let mut r = row_radiance.as_dvec3();
            for &(_, j) in &check {
                let (k, b) = (matrix.at(i, j as usize), row + j as usize);
                let v1 = visibility(matrix, d, recovery, k);
                r += block.rgb[b].as_dvec3() * (v1 - block.vis[b]);
                block.state[b] = matrix.state[k];
                block.vis[b] = v1;
            }
            *row_radiance = r.as_vec3();
            total = luminance(*row_radiance);
        }
        if largest <= epsilon * total || largest <= 0.0 {
            continue;
        }
        // The row's estimates, and the threshold as the cut will sum it (in column order).
        values.clear();
        values.extend((0..n).map(|j| {
            let b = row + j;
            (block.rgb[b].as_dvec3() * block.vis[b]).as_vec3()
        }));
        let sum: DVec3 = values.iter().map(|v| v.as_dvec3()).sum();
        let bar = epsilon * luminance(sum.as_vec3());
        // The nodes whose loose bound is above it get their exact bound now: where none is
        // above it either, the refinement would only tighten them and stop, so no heap.
        keys.clear();
        keys.extend_from_slice(bounds);
        exact.fill(false);
        let mut split_any = false;
        for (j, key) in keys.iter_mut().enumerate() {
            if *key > bar {
                *key = point.bound(nodes[j]);
                exact[j] = true;
                split_any |= *key > bar && *key > 0.0;
            }
        }
        if !split_any {
            continue;
        }
        cut.clear();
        for (j, &id) in nodes.iter().enumerate() {
            let b = row + j;
            let entry = Ranked {
                key: keys[j],
                id,
                item: Estimate {
                    value: values[j],
                    visible: block.state[b] == Entry::Visible,
                },
            };
            // Most of a row's nodes are fine at its radiance: no heap for them.
            if entry.key > bar {
                cut.push(entry);
            } else {
                cut.hold(entry);
            }
        }
        let mut rays = 0u32;
        let mut splits = 0usize;
        cut.refine_lazy(
            nodes.len() + max_splits,
            |top| {
                // A node of the slice's cut not yet bounded at this row (split nodes' children
                // are evaluated exactly).
                let j = column_of(top.id)?;
                (!std::mem::replace(&mut exact[j], true)).then(|| point.bound(top.id))
            },
            |top| {
                splits += 1;
                // Whether the node's visibility at this row was traced: split nodes' children
                // always are; a node of the slice's cut unless its entry is a guess (an entry
                // with U = 0 counts as traced: its representative gives nothing here).
                let traced =
                    column_of(top.id).is_none_or(|j| block.state[row + j] != Entry::Unknown);
                point.split(top, traced, &mut rays)
            },
        );
        if splits == 0 {
            continue;
        }
        out.refined_rows += 1;
        if splits >= max_splits {
            out.capped_rows += 1;
        }
        out.rays += rays as u64;
        matrix.rays[i] += rays;
        // The running total, in f64: no sort of the row's few hundred clusters. Subtracted
        // parents can leave a rounding residue below zero where everything is blocked.
        *row_radiance = cut.total().max(Vec3::ZERO);
    }
    out
}
