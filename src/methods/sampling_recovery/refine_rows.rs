//! Step 9, the per-row refinement of the slice cut ([choice], not in the paper).
//!
//! The slice's cut is one for all its rows, chosen on a few probe rows (step 2): a row lit by a
//! node that the probes saw dimly keeps that node's representative for all its lights, the
//! clustering error that with every entry traced still left worst pixels up to 8× Lightcuts'
//! (thicket 3.2 against 0.40 at `--sample-rate 1`). Each row therefore refines its own cut,
//! Lightcuts-style, with the same evaluation of a node ([`CutPoint`]) and the same loop
//! ([`BoundedCut`]): the row's cut starts as the slice's nodes, each with the matrix's estimate
//! V̂_ij · U_ij (its traced or recovered visibility: no new ray) and its error bound plus
//! ε_row × that estimate as key ([`row_key`]: the bound held to ε_row × the rest of the row,
//! not to a total that the node's own estimate inflates), and the node with the largest key is
//! split while that key exceeds ε_row × the row's total, up to `row_max_splits` splits. The
//! children are evaluated with a shadow ray each, except the child sharing its parent's
//! representative where the parent's visibility was traced (a predicted one is not reused: it
//! is traced). The row's radiance is the refined cut's sum.
//!
//! A row's bounds start loose: per block of [`BLOCK`] consecutive rows of the slice, each node's
//! bound over the block's box of points, cone of normals, BRDF parts and cone of mirror directions
//! ([`GatherCluster`], Multidimensional Lightcuts' bound), an 8th of the evaluations (blocks of 16
//! rows left 15.6 M exact bounds to evaluate at the rows on the Cornell box at 256², 10k VPLs,
//! defaults; blocks of 8, 10.8 M), found from a first pass over super-blocks of 64 rows
//! ([`block_bounds`]). First, though, the guessed entries are traced whose family's guessed U (the
//! columns that stand for one node of Eq. 2's cut, see [`SliceCut`](super::cut::SliceCut)) exceeds
//! ε_row × their row's total, found column by column and traced in one batch ([`verify`]): checked
//! by their own U alone, the columns that the cut split for the probe rows left worst pixels of
//! 0.29 and 0.54 on the many small lights (128², 10k VPLs, α 0.01, ε_row 0.02 and 0.03) where the
//! family's sum gives 0.11 and 0.16, and the cut of Eq. 2 alone 0.13 and 0.15. Then a row whose
//! largest loose bound is within its bar, ε_row × its total (the shading's sum, corrected for
//! those rays) over 1 + ε_row, is left as it is: no key of it could be above ε_row × the total.
//! Otherwise the nodes whose loose bound is above the bar get their own bound at the row, and a
//! row none of whose own bounds is above it is left too. The own bound is found in stages
//! ([`bound_against`](crate::light_tree::bounds::Receiver::bound_against)): the BRDF's peak
//! over the distance, then that times the angle at the row, then the rest; where a stage is not
//! above the bar it stands for the exact bound. The blocks' bounds are staged alike
//! against their rows' least bar. At 100k VPLs, α 0.02, ε_row 0.03 on the many small lights, of
//! the 1.64 M own bounds begun at the rows 1.21 M stopped at a stage (0.85 M with the peak alone),
//! and of the 0.66 M blocks' bounds 0.32 M. The others start their cut from these keys: the nodes
//! above the threshold in the heap, the others held out of it with the rest of the row's total
//! ([`BoundedCut::hold_deferred`]; their entries, a walk across the column-major matrix, are read
//! only as the total falls below their keys: 12 k entries made there, where admitting all of a
//! row's held nodes at once made 1.18 M), and a loose key left is tightened only when it is the
//! largest ([`BoundedCut::refine_deferred`]). A key tightened is the least of the block's own bound
//! and the row's: both bound every entry of the node at the row, and the block's can be the tighter
//! (see [`bounds`](crate::light_tree::bounds)). With the same images, the stages and the admission
//! took the row refinement from 0.316–0.320 s to 0.255–0.256 s there, 0.351–0.358 to 0.309–0.312
//! on the slats and 0.269–0.278 to 0.222–0.234 on the glossy floor (one thread, least and median
//! of six interleaved runs). The cone of mirror
//! directions (before it, a block bounded the Phong lobe by its peak) took the nodes bounded at the
//! rows on the glossy floor at 100k VPLs, α 0.02, ε_row 0.03 from 1.96 M to 1.39 M, and their own
//! bounds from 1.32 M to 0.83 M; the row refinement took 0.29–0.33 s on one thread against
//! 0.33–0.39 s (four interleaved pairs), with the same images there, on the many small lights and
//! the slats at 1 spp, and on the glossy floor at 8 spp. Copying every refined row's entries into
//! row order instead took 0.36 s of the Cornell box's 1.33 s at 256², 10k VPLs, α 0.006, ε_row 0.3;
//! this way, 0.20 of 1.17 s (three interleaved runs).

use glam::{DVec3, Vec3};

use crate::color::luminance;
use crate::gather::GatherPoint;

use super::matrix::{Entry, Reduced};
use super::prediction::Guesses;
use super::separation::Separated;
use super::shade::visibility;
use crate::light_tree::bounds::{GatherCluster, Staged};
use crate::light_tree::{LightTree, Node};
use crate::methods::Context;
use crate::methods::lightcuts::CutPoint;
use crate::methods::refine::{BoundedCut, Estimate, Ranked};
use crate::scene::Material;

/// Rows per block of the loose bounds.
pub const BLOCK: usize = 8;

/// Margin of a loose bound for its rounding: it stands for the rows' own bounds, computed by
/// other formulas.
const LOOSE_MARGIN: f32 = 1.0 + 1e-4;

/// Blocks per super-block: the loose bounds' first pass, over 64 rows.
const SUPER: usize = 8;

/// The bounds' cluster of the gather points `points`: their box, cone of normals, BRDF parts
/// and cone of mirror directions.
fn cluster_of(points: &[GatherPoint], materials: &[Material]) -> GatherCluster {
    let point = |gp: &GatherPoint| GatherCluster::point(gp, &materials[gp.material as usize]);
    points[1..].iter().fold(point(&points[0]), |c, gp| {
        GatherCluster::union(c, point(gp))
    })
}

/// Per block of [`BLOCK`] rows of `points`, per node of `nodes` (the columns): an upper bound
/// of the node's entries at each of the block's rows (0 for a leaf), row-major by block.
///
/// A node is first bounded over a super-block of [`SUPER`] blocks. Where that bound is within
/// the smallest of its rows' `bars` (ε_row × the row's total over 1 + ε_row, see [`row_key`]),
/// no row of it could split the node on that bound, and it stands for the node's bound in all
/// of them; only the others are bounded block by block. So a key above a row's bar is its
/// block's own bound, as with the blocks alone, at a fraction of the cost: on the dragons at
/// 256², 10k VPLs, α 0.004, ε_row 0.16, these bounds took 0.077 thread-seconds where the
/// blocks alone took 0.263, and the exact bounds evaluated at the rows stayed 1 281 264.
///
/// A block's own bound is staged in turn ([`GatherCluster::bound_against`]): where the
/// peaks over the distance, or that times the angle at the rows, is within the smallest bar of
/// the block's rows, that stands in (no row of the block would split the node on it either),
/// and the block's bound is found only if a row must tighten the key.
fn block_bounds(
    points: &[GatherPoint],
    materials: &[Material],
    tree: &LightTree,
    nodes: &[u32],
    d_min2: f32,
    bars: &[f32],
) -> Loose {
    let n = nodes.len();
    let mut keys = vec![0.0f32; points.len().div_ceil(BLOCK) * n];
    let mut staged = vec![false; keys.len()];
    let blocks: Vec<GatherCluster> = points
        .chunks(BLOCK)
        .map(|b| cluster_of(b, materials))
        .collect();
    // The least bar of each block's rows, and of each super-block's.
    let least = |rows: &[f32]| rows.iter().fold(f32::INFINITY, |a, &b| a.min(b));
    let block_bars: Vec<f32> = bars.chunks(BLOCK).map(least).collect();
    for (s, group) in blocks.chunks(SUPER).enumerate() {
        let whole = group[1..]
            .iter()
            .fold(group[0], |a, &b| GatherCluster::union(a, b));
        let bar = least(&block_bars[s * SUPER..][..group.len()]);
        let keys = &mut keys[s * SUPER * n..];
        let staged = &mut staged[s * SUPER * n..];
        for (j, &id) in nodes.iter().enumerate() {
            let node = tree.node(id);
            if node.is_leaf() {
                continue;
            }
            let wide = whole.bound(node, d_min2) * LOOSE_MARGIN;
            if wide <= bar {
                for b in 0..group.len() {
                    keys[b * n + j] = wide;
                }
                continue;
            }
            for (b, cluster) in group.iter().enumerate() {
                let bar = block_bars[s * SUPER + b];
                let key = match cluster.bound_against(node, d_min2, |k| k * LOOSE_MARGIN <= bar) {
                    Staged::Exact(k) => k,
                    Staged::Below(k) => {
                        staged[b * n + j] = true;
                        k
                    }
                };
                keys[b * n + j] = key * LOOSE_MARGIN;
            }
        }
    }
    Loose {
        keys,
        staged,
        blocks,
        n,
        d_min2,
    }
}

/// The loose keys of a slice's rows ([`block_bounds`]), row-major by block.
struct Loose {
    /// Per block, per node of the slice's cut: an upper bound of the node's entries at each
    /// of the block's rows.
    keys: Vec<f32>,
    /// Whether the key is a staged bound below the block's bar, not the block's own.
    staged: Vec<bool>,
    /// The blocks' clusters.
    blocks: Vec<GatherCluster>,
    /// Nodes of the slice's cut.
    n: usize,
    d_min2: f32,
}

impl Loose {
    /// The key of node `node`, column `j`, at block `b` as a row tightens it: the block's own
    /// bound where a staged one stood in, else the key.
    fn tight(&self, b: usize, j: usize, node: &Node) -> f32 {
        let k = b * self.n + j;
        if self.staged[k] {
            self.blocks[b].bound(node, self.d_min2) * LOOSE_MARGIN
        } else {
            self.keys[k]
        }
    }
}

/// The guessed entries of `matrix` to check, column by column: those whose family's guessed
/// U at their row (the sum over the family's columns, `families` being column ranges, see
/// [`SliceCut`](super::cut::SliceCut)) exceeds the row's bar. A family stands for one node of
/// Eq. 2's cut, whose entry would have been checked by its own U: the guessed visibilities of
/// its columns are that node's error too.
fn to_check(matrix: &Reduced, families: &[(u32, u32)], bars: &[f32]) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    let mut sums = vec![0.0f32; matrix.m];
    let mut over: Vec<u32> = Vec::new();
    for &(lo, hi) in families {
        let columns = lo as usize..hi as usize;
        sums.fill(0.0);
        for j in columns.clone() {
            let at = matrix.at(0, j);
            let (state, u) = (&matrix.state[at..][..matrix.m], &matrix.u[at..][..matrix.m]);
            // A select, not a branch, so that the loop vectorises (U ≥ 0: adding 0 to the sum
            // leaves it as it was).
            for ((sum, &e), &u) in sums.iter_mut().zip(state).zip(u) {
                *sum += if e == Entry::Unknown { u } else { 0.0 };
            }
        }
        // Most families have no row above its bar: their columns are not read again; the
        // others' are read at those rows only.
        over.clear();
        over.extend((0..matrix.m as u32).filter(|&i| sums[i as usize] > bars[i as usize]));
        if over.is_empty() {
            continue;
        }
        for j in columns {
            let state = matrix.column_states(j);
            for &i in &over {
                if state[i as usize] == Entry::Unknown {
                    out.push((i, j as u32));
                }
            }
        }
    }
    out
}

/// Trace the guessed entries of `matrix` whose family's guessed U exceeds ε_row × their row's
/// total ([`to_check`]: a guessed visibility is a cluster's error too, up to its whole U), and
/// correct the rows' radiance; returns the rays. Traced in one batch; each row's corrections
/// are added in column order.
fn verify(
    matrix: &mut Reduced,
    guesses: &Guesses,
    recovery: Option<&Separated>,
    families: &[(u32, u32)],
    epsilon: f32,
    radiance: &mut [Vec3],
) -> u64 {
    let bars: Vec<f32> = radiance.iter().map(|&r| epsilon * luminance(r)).collect();
    // (row, column, the guessed visibility).
    // In row order, then column order: counted into place by row, each row's few entries
    // then sorted (they come column by column, so in order already where the families are).
    let found = to_check(matrix, families, &bars);
    let mut start = vec![0usize; matrix.m + 1];
    for &(i, _) in &found {
        start[i as usize + 1] += 1;
    }
    for i in 0..matrix.m {
        start[i + 1] += start[i];
    }
    let mut check = vec![(0u32, 0u32, 0.0f64); found.len()];
    let mut next = start.clone();
    for (i, j) in found {
        let k = matrix.at(i as usize, j as usize);
        check[next[i as usize]] = (i, j, visibility(matrix, guesses, recovery, k));
        next[i as usize] += 1;
    }
    for row in start.windows(2) {
        check[row[0]..row[1]].sort_unstable_by_key(|&(_, j, _)| j);
    }
    let entries: Vec<(u32, u32)> = check.iter().map(|&(i, j, _)| (i, j)).collect();
    matrix.trace(&entries);
    for row in check.chunk_by(|a, b| a.0 == b.0) {
        let i = row[0].0 as usize;
        let mut r = radiance[i].as_dvec3();
        for &(_, j, v0) in row {
            let k = matrix.at(i, j as usize);
            let v1 = visibility(matrix, guesses, recovery, k);
            r += matrix.u_rgb[k].as_dvec3() * (v1 - v0);
        }
        radiance[i] = r.as_vec3();
    }
    entries.len() as u64
}

/// A node's key in a row's cut: its error bound plus ε_row × its own estimate (a leaf's bound,
/// 0, stays 0: it cannot be split). The cut stops when every key is within ε_row × the row's
/// total, so a node's bound is held to ε_row × the rest of the row, the total less the node's
/// own estimate, not to ε_row × a total it inflates itself: against the bound alone, a node
/// whose representative is visible where most of its VPLs are not could stay with an estimate
/// up to ε_row / (1 − ε_row) of the rest of its row (43 % at ε_row 0.3). The estimate is at
/// most the bound (the representative's contribution, which the bound bounds), so the key is
/// at most (1 + ε_row) × the bound. On the thin wall at 8 spp, 10k VPLs, α 0.01, ε_row 0.3 (the
/// dark side, lit through the doorway, had 7.6 % of its pixels 25 % off, nearly all too
/// bright), 3.9 % were with 3.7 % more shadow rays; ε_row 0.2 against the bound alone left 3.1 %
/// with 40 % more.
fn row_key(bound: f32, estimate: Vec3, epsilon: f32) -> f32 {
    if bound > 0.0 {
        bound + epsilon * luminance(estimate)
    } else {
        bound
    }
}

/// The largest of `keys` not above `bar` (−∞ if none; NaN keys are skipped, as
/// [`f32::max`] skips them). In [`LANES`] independent maxima: a single running maximum over
/// a row's few hundred keys is a chain of dependent steps, 4 % of a one-thread profile of the
/// many small lights at 100k VPLs when it ran inside the loop that fills the heap.
fn largest_not_above(keys: &[f32], bar: f32) -> f32 {
    let held = |k: f32| if k > bar { f32::NEG_INFINITY } else { k };
    let mut lanes = [f32::NEG_INFINITY; LANES];
    let mut chunks = keys.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (lane, &k) in lanes.iter_mut().zip(chunk) {
            *lane = lane.max(held(k));
        }
    }
    let rest = chunks
        .remainder()
        .iter()
        .fold(f32::NEG_INFINITY, |a, &k| a.max(held(k)));
    lanes.iter().fold(rest, |a, &b| a.max(b))
}

/// Independent maxima in [`largest_not_above`].
const LANES: usize = 8;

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
    families: &[(u32, u32)],
    matrix: &mut Reduced,
    guesses: &Guesses,
    recovery: Option<&Separated>,
    epsilon: f32,
    max_splits: usize,
    radiance: &mut [Vec3],
) -> RowRefinement {
    let mut out = RowRefinement::default();
    let mut cut = BoundedCut::new(epsilon);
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
    let n = matrix.n;
    out.verify_rays = verify(matrix, guesses, recovery, families, epsilon, radiance);
    // A node's key is at most (1 + ε_row) × its bound ([`row_key`]): a bound within the bar
    // divided by that cannot give a key above ε_row × the total, and a held node's key is
    // bounded by its bound times it.
    let grow = 1.0 + epsilon;
    let bars: Vec<f32> = radiance
        .iter()
        .map(|&r| epsilon * luminance(r) / grow)
        .collect();
    let loose = block_bounds(
        &matrix.points,
        &ctx.scene.materials,
        tree,
        nodes,
        ctx.shading.d_min2,
        &bars,
    );
    // A row none of whose loose bounds is above its bar is left as it is: most rows
    // need no split, and no heap.
    let loose_max: Vec<f32> = loose
        .keys
        .chunks(n)
        .map(|b| b.iter().fold(0.0f32, |a, &b| a.max(b)))
        .collect();
    // An entry's estimate V̂_ij · U_ij, as the cut sums it (f32), and whether it is visible.
    let estimate = |matrix: &Reduced, i: usize, j: usize| {
        let k = matrix.at(i, j);
        Estimate {
            value: (matrix.u_rgb[k].as_dvec3() * visibility(matrix, guesses, recovery, k))
                .as_vec3(),
            visible: matrix.state[k] == Entry::Visible,
        }
    };
    let mut exact = vec![false; n];
    let mut keys: Vec<f32> = Vec::new();
    for i in 0..matrix.m {
        let (total, bar) = (radiance[i], bars[i]);
        let largest = loose_max[i / BLOCK];
        if largest <= bar || largest <= 0.0 {
            continue;
        }
        // Whether a bound is above the bar, so that its key could be above ε_row × the row's
        // total (a NaN bound is not).
        let above = |key: f32| key > bar;
        let point = CutPoint::new(ctx, tree, &matrix.points[i]);
        // The nodes whose loose bound is above it get their exact bound now (or a stage of it,
        // where that is not above it): where none is above it either, the refinement would
        // only tighten them and stop, so no heap.
        keys.clear();
        keys.extend_from_slice(&loose.keys[(i / BLOCK) * n..][..n]);
        exact.fill(false);
        let mut split_any = false;
        for (j, key) in keys.iter_mut().enumerate() {
            if above(*key) {
                match point.bound_against(nodes[j], bar) {
                    // Not above the bar: it stands for the exact bound, which is then found
                    // only if the bar falls below it.
                    Staged::Below(b) => *key = b,
                    // The least of the two: each bounds every entry of the node at the row,
                    // by different formulas (the block's cones can be the tighter).
                    Staged::Exact(b) => {
                        *key = b.min(*key);
                        exact[j] = true;
                        split_any |= above(*key) && *key > 0.0;
                    }
                }
            }
        }
        if !split_any {
            continue;
        }
        // The nodes above the bar go into the heap; the others, most of the row's nodes,
        // are held with the rest of the row's total, their entries made (a walk across the
        // column-major matrix) only if the total falls far enough for one to be split.
        cut.clear();
        let (mut pushed, mut pushed_sum) = (0, DVec3::ZERO);
        for (j, &key) in keys.iter().enumerate() {
            if above(key) {
                let item = estimate(matrix, i, j);
                pushed += 1;
                pushed_sum += item.value.as_dvec3();
                cut.push(Ranked {
                    key: row_key(key, item.value, epsilon),
                    id: nodes[j],
                    item,
                });
            }
        }
        let held_max = largest_not_above(&keys, bar);
        cut.hold_deferred(n - pushed, total.as_dvec3() - pushed_sum, held_max * grow);
        let mut rays = 0u32;
        let mut splits = 0usize;
        let m: &Reduced = matrix;
        cut.refine_deferred(
            n + max_splits,
            |top| {
                // A node of the slice's cut not yet bounded at this row (split nodes' children
                // are evaluated exactly).
                let j = column_of(top.id)?;
                (!std::mem::replace(&mut exact[j], true)).then(|| {
                    let block = loose.tight(i / BLOCK, j, tree.node(top.id));
                    row_key(point.bound(top.id).min(block), top.item.value, epsilon)
                })
            },
            |top| {
                splits += 1;
                // Whether the node's visibility at this row was traced: split nodes' children
                // always are; a node of the slice's cut unless its entry is a guess (an entry
                // with U = 0 counts as traced: its representative gives nothing here).
                let traced =
                    column_of(top.id).is_none_or(|j| m.state[m.at(i, j)] != Entry::Unknown);
                point.split(top, traced, &mut rays).map(|c| Ranked {
                    key: row_key(c.key, c.item.value, epsilon),
                    ..c
                })
            },
            |threshold, out| {
                // The held nodes (bounds not above the bar) whose key could be above the
                // threshold join, their bounds then marked as made (−∞); the others stay held.
                for (j, key) in keys.iter_mut().enumerate() {
                    if !above(*key) && *key * grow > threshold {
                        let item = estimate(m, i, j);
                        out.push(Ranked {
                            key: row_key(*key, item.value, epsilon),
                            id: nodes[j],
                            item,
                        });
                        *key = f32::NEG_INFINITY;
                    }
                }
                largest_not_above(&keys[..], bar) * grow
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
        radiance[i] = cut.total().max(Vec3::ZERO);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::matrix::tests::NoTracer;
    use super::*;
    use crate::gather::tests::point_at;
    use crate::light_tree::bounds::Receiver;
    use crate::light_tree::bounds::tests::coloured_materials;
    use crate::light_tree::cone::Cone;
    use crate::light_tree::tests::box_vpls;
    use crate::light_tree::{Builder, LightTree};
    use crate::rng::{Domain, Rng};
    use crate::shading::unshadowed;
    use crate::vpl::Vpl;
    use crate::warp::sample_sphere;

    /// A row's cut keyed by [`row_key`] splits a node whose bound is above ε_row × the rest of
    /// the row, even where the node's own estimate lifts the total enough to cover its bound,
    /// and keeps one whose bound is within it; a leaf's key stays 0.
    #[test]
    fn a_node_is_held_to_the_rest_of_its_row() {
        let epsilon = 0.3;
        assert_eq!(row_key(0.0, Vec3::splat(5.0), epsilon), 0.0);
        let estimate = |v: f32| Estimate {
            value: Vec3::splat(v),
            visible: true,
        };
        // The rest of the row: a leaf of luminance 1. The node: estimate 0.4, so the total is
        // 1.4, and ε_row × the total 0.42; ε_row × the rest is 0.3.
        let splits = |bound: f32| {
            let mut cut = BoundedCut::new(epsilon);
            cut.push(Ranked {
                key: row_key(0.0, Vec3::ONE, epsilon),
                id: 0u32,
                item: estimate(1.0),
            });
            cut.push(Ranked {
                key: row_key(bound, Vec3::splat(0.4), epsilon),
                id: 1,
                item: estimate(0.4),
            });
            let mut split = 0;
            cut.refine(10, |top| {
                split += 1;
                assert_eq!(top.id, 1, "only the node is split");
                [2, 3].map(|id| Ranked {
                    key: 0.0,
                    id,
                    item: estimate(0.1),
                })
            });
            split
        };
        // Within ε_row × the total (0.40 ≤ 0.42), but not within ε_row × the rest.
        assert_eq!(splits(0.40), 1);
        assert_eq!(splits(0.29), 0);
    }

    /// [`largest_not_above`] is the running maximum over the keys not above the bar, for
    /// every length (whole lanes and a remainder), with NaN keys and keys above the bar left
    /// out, and −∞ where none is left.
    #[test]
    fn largest_not_above_is_the_running_maximum() {
        let mut r = Rng::new(5, Domain::Method, 0);
        for len in 0..40 {
            let keys: Vec<f32> = (0..len)
                .map(|k| match k % 7 {
                    3 => f32::NAN,
                    5 => 10.0 + r.next_f32(),
                    _ => r.next_f32(),
                })
                .collect();
            for bar in [0.5, 2.0, 10.5, -1.0] {
                let mut expect = f32::NEG_INFINITY;
                for &k in &keys {
                    if k <= bar || k.is_nan() {
                        expect = expect.max(k);
                    }
                }
                assert_eq!(
                    largest_not_above(&keys, bar),
                    expect,
                    "{len} keys, bar {bar}"
                );
            }
        }
    }

    /// Check `block_bounds` of `points` at every row: every key bounds the node's entries at
    /// every row of its block; and a key above the smallest bar of its block's rows is that
    /// block's own bound, not the super-block's (a super-block bound that stood in above a row's
    /// bar would make the row bound its nodes at the row more often, or skip nothing, for no
    /// other change). Returns the keys that stood in, the blocks' own, and the own keys below
    /// the bound of the block's cluster with the glossy lobe at its peak (mirror cone the whole
    /// sphere).
    fn check_loose_keys(
        points: &[GatherPoint],
        materials: &[Material],
        r: &mut Rng,
    ) -> (usize, usize, usize) {
        let vpls = box_vpls(400, 3);
        let tree = LightTree::build(&vpls, Builder::Agglomerative, 1.7, 0);
        let nodes: Vec<u32> = (0..tree.nodes.len() as u32).collect();
        let d_min2 = 0.01;
        // Bars spread over each row's range of bounds, so that both branches are taken.
        let bars: Vec<f32> = points
            .iter()
            .map(|gp| {
                let rec = Receiver::new(gp, &materials[gp.material as usize]);
                let top = tree
                    .nodes
                    .iter()
                    .fold(0.0f32, |a, node| a.max(rec.bound(node, d_min2)));
                top * 10f32.powf(-3.0 * r.next_f32())
            })
            .collect();
        let keys = block_bounds(points, materials, &tree, &nodes, d_min2, &bars).keys;
        let n = nodes.len();
        assert_eq!(keys.len(), points.len().div_ceil(BLOCK) * n);
        let (mut stood_in, mut own, mut below_peak) = (0, 0, 0);
        for (b, block) in points.chunks(BLOCK).enumerate() {
            let cluster = cluster_of(block, materials);
            let at_peak = GatherCluster {
                mirror: Cone::SPHERE,
                ..cluster
            };
            let rows = b * BLOCK..b * BLOCK + block.len();
            let bar = bars[rows.clone()]
                .iter()
                .fold(f32::INFINITY, |a, &x| a.min(x));
            for (j, &id) in nodes.iter().enumerate() {
                let node = tree.node(id);
                let key = keys[b * n + j];
                if node.is_leaf() {
                    assert_eq!(key, 0.0);
                    continue;
                }
                // The key bounds every entry the node stands for at every row of the block,
                // whichever of its VPLs represents it (not always the row's own bound, which
                // comes from other formulas and may be the looser).
                for (gp, i) in block.iter().zip(rows.clone()) {
                    let m = &materials[gp.material as usize];
                    for &v in &tree.order[node.first as usize..][..node.count as usize] {
                        let as_rep = Vpl {
                            intensity: node.intensity,
                            ..vpls[v as usize]
                        };
                        let u = luminance(unshadowed(gp, m, &as_rep, d_min2));
                        assert!(
                            u <= key + 1e-7,
                            "row {i}, node {id}: key {key} < U {u} of VPL {v}"
                        );
                    }
                }
                let block_own = cluster.bound(node, d_min2) * LOOSE_MARGIN;
                if key == block_own {
                    own += 1;
                    below_peak += usize::from(key < at_peak.bound(node, d_min2));
                } else {
                    assert!(
                        key <= bar,
                        "block {b}, node {id}: key {key} above the bar {bar}, not the block's {block_own}"
                    );
                    stood_in += 1;
                }
            }
        }
        (stood_in, own, below_peak)
    }

    /// Rows of random normals, diffuse and glossy: both kinds of key are taken.
    #[test]
    fn loose_keys_bound_every_row_and_stand_in_only_below_the_bars() {
        let materials = coloured_materials();
        let mut r = Rng::new(2, Domain::Method, 0);
        // 150 rows in patches of 10 along a walk (the kd order's coherence): 3 super-blocks,
        // the last one short, and a short last block.
        let mut centre = Vec3::splat(0.5);
        let points: Vec<GatherPoint> = (0..150)
            .map(|i| {
                if i % 10 == 0 {
                    centre += 0.2 * (Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) - 0.5);
                }
                let normal = sample_sphere(r.next_f32(), r.next_f32());
                let offset = 0.02 * Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
                point_at(centre + offset, normal, normal, (i / 37 % 2) as u32)
            })
            .collect();
        let (stood_in, own, _) = check_loose_keys(&points, &materials, &mut r);
        assert!(
            stood_in > 100 && own > 100,
            "{stood_in} stood in, {own} own"
        );
    }

    /// A near-mirror floor seen from one eye (the glossy floor's Ks 0.8, Ns 300): the blocks'
    /// mirror directions are close, and their cone keeps many keys below the lobe's peak, still
    /// bounding every row's entries.
    #[test]
    fn a_mirror_floors_keys_bound_every_row_below_the_lobes_peak() {
        let materials = [Material {
            name: "floor".into(),
            kd: Vec3::splat(0.1),
            ks: Vec3::splat(0.8),
            ns: 300.0,
            ke: Vec3::ZERO,
        }];
        let mut r = Rng::new(4, Domain::Method, 0);
        let eye = Vec3::new(0.5, 0.6, -1.5);
        // A 12 × 12 grid on the floor y = 0.05, rows in scanline order.
        let points: Vec<GatherPoint> = (0..144)
            .map(|i| {
                let position = Vec3::new(
                    0.1 + 0.07 * (i % 12) as f32,
                    0.05,
                    0.1 + 0.07 * (i / 12) as f32,
                );
                point_at(position, Vec3::Y, (eye - position).normalize(), 0)
            })
            .collect();
        let (stood_in, own, below_peak) = check_loose_keys(&points, &materials, &mut r);
        assert!(own > 100, "{stood_in} stood in, {own} own");
        // 962 of 2450 when written.
        assert!(below_peak > own / 4, "{below_peak} of {own} below the peak");
    }

    /// A guessed entry is checked when its family's guessed U at its row exceeds the row's
    /// bar, though its own U may not; traced entries count for no family; a family of one
    /// column is the entry's own U.
    #[test]
    fn guessed_entries_are_checked_by_their_familys_guessed_u() {
        let tracer = NoTracer;
        // Three rows; columns {0}, {1, 2, 3}, {4}.
        let mut matrix = Reduced::blank(3, 5, &tracer);
        let u = [
            [0.6, 0.3, 0.3, 0.3, 0.2], // row 0
            [0.2, 0.4, 0.4, 0.1, 1.5], // row 1
            [1.2, 0.2, 0.2, 0.9, 0.1], // row 2
        ];
        for (i, row) in u.iter().enumerate() {
            for (j, &x) in row.iter().enumerate() {
                let k = matrix.at(i, j);
                matrix.u[k] = x;
            }
        }
        // Row 2's large entry of the family is traced: its guessed U is 0.4.
        let k = matrix.at(2, 3);
        matrix.state[k] = Entry::Visible;
        let families = [(0, 1), (1, 4), (4, 5)];
        let bars = [0.5, 0.5, 0.5];
        let mut got = to_check(&matrix, &families, &bars);
        got.sort_unstable();
        // Row 0: 0.6 alone, and the family's 0.9; row 1: the family's 0.9 and 1.5 alone;
        // row 2: 1.2 alone.
        let want = vec![
            (0, 0),
            (0, 1),
            (0, 2),
            (0, 3),
            (1, 1),
            (1, 2),
            (1, 3),
            (1, 4),
            (2, 0),
        ];
        assert_eq!(got, want);
        // One family per column: each entry by its own U, as before families.
        let singles: Vec<(u32, u32)> = (0..5).map(|j| (j, j + 1)).collect();
        let mut got = to_check(&matrix, &singles, &bars);
        got.sort_unstable();
        assert_eq!(got, vec![(0, 0), (1, 4), (2, 0)]);
    }
}
