//! Matrix Row-Column Sampling's reduced columns and their clustering (Hašan, Pellacini, Bala,
//! "Matrix Row-Column Sampling for the Many-Light Problem", SIGGRAPH 2007), shared by
//! [`super::mrcs`] and [`super::lightslice`] (methods.md A.1 and A.2).
//!
//! A few rows of the lighting matrix are traced fully ([`Columns::trace`]: every VPL, with
//! visibility); VPL k restricted to those rows is its *reduced column* ρ_k. A cluster C of
//! columns costs (the MRCS cost)
//!
//! ```text
//! cost(C) = Σ_{k,l ∈ C} (‖ρ_k‖ ‖ρ_l‖ − ρ_k · ρ_l) = (Σ_{k∈C} ‖ρ_k‖)² − ‖Σ_{k∈C} ρ_k‖²,
//! ```
//!
//! half the paper's Σ_{k,l} ‖ρ_k‖ ‖ρ_l‖ ‖ρ̂_k − ρ̂_l‖² (ρ̂ = ρ / ‖ρ‖). Every term is ≥ 0
//! (Cauchy–Schwarz), so splitting a cluster never raises the total cost.
//!
//! - [`sample_clusters`]: the sampling-based clustering (A.1 step 2.1, A.2 step 5);
//! - [`split_clusters`]: top-down splitting of the costliest cluster, with MRCS's split (a
//!   random line, the cheapest cut along it) or LightSlice's (the line through its two largest
//!   columns, cut at the middle);
//! - [`representatives`]: per cluster one VPL drawn ∝ ‖ρ_k‖, scaled by Σ_C ‖ρ‖ / ‖ρ_rep‖;
//! - [`shade`]: every gather point evaluates every representative with one shadow ray.
//!
//! **RGB.** A reduced column holds the R, G and B values of each of its rows (3r numbers), and
//! norms, costs, distances and projections are taken over all of them, so that VPLs of
//! different colours are told apart. The weight Σ_C ‖ρ‖ / ‖ρ_rep‖ is one number that scales
//! the representative's RGB contribution: with the draw ∝ ‖ρ_k‖ its expectation is the
//! cluster's exact sum in every channel. (The LightSlice authors' code scales each channel by
//! its own norm ratio, which is biased when a cluster's members differ in colour and undefined
//! where the representative's channel is zero; see the method files.)
//!
//! Sums that decide anything are kept in f64 in a fixed order, and parallel loops work on fixed
//! blocks, so the result does not depend on the thread count.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap};

use glam::{DVec3, Vec3};
use nalgebra::{DMatrix, DMatrixView};
use rayon::prelude::*;

use super::Context;
use crate::accel::{Ray, Tracer};
use crate::gather::GatherPoint;
use crate::rng::Rng;
use crate::shading::{ShadingPoint, shadow_ray};
use crate::vpl::Vpl;

/// Shadow rays are handed to the tracer in batches of at least this many (bar the last).
pub const BATCH: usize = 256;

/// Columns per task when tracing rows, and per block when assigning columns to centres.
const COLUMN_BLOCK: usize = 256;

/// Reduced columns: every VPL's values (RGB, with visibility) at a few rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Columns {
    /// Number of columns (VPLs).
    pub count: usize,
    /// Values per column: R, G, B of each row in turn (3 × rows).
    pub dim: usize,
    /// Column-major: column k is `data[k·dim .. (k + 1)·dim]`.
    pub data: Vec<f32>,
}

/// Shadow rays waiting for one `occluded` call, each with what to do if it is not blocked.
struct Pending<T> {
    rays: Vec<Ray>,
    items: Vec<T>,
    occluded: Vec<bool>,
}

impl<T> Pending<T> {
    fn new() -> Self {
        Self {
            rays: Vec::with_capacity(2 * BATCH),
            items: Vec::with_capacity(2 * BATCH),
            occluded: Vec::with_capacity(2 * BATCH),
        }
    }

    fn push(&mut self, ray: Ray, item: T) {
        self.rays.push(ray);
        self.items.push(item);
    }

    /// Trace the pending rays and call `visible` on the item of each unblocked one, in order.
    fn flush(&mut self, tracer: &dyn Tracer, mut visible: impl FnMut(&T)) {
        if self.rays.is_empty() {
            return;
        }
        self.occluded.clear();
        self.occluded.resize(self.rays.len(), false);
        tracer.occluded(&self.rays, &mut self.occluded);
        for (item, &blocked) in self.items.iter().zip(&self.occluded) {
            if !blocked {
                visible(item);
            }
        }
        self.rays.clear();
        self.items.clear();
    }
}

impl Columns {
    /// Column `k`.
    #[inline]
    pub fn column(&self, k: usize) -> &[f32] {
        &self.data[k * self.dim..(k + 1) * self.dim]
    }

    /// Trace `rows` fully: the value of every VPL of `ctx` at every row, with a shadow ray for
    /// each entry whose unshadowed value is non-zero (the same entries brute force traces).
    /// Returns the columns and the shadow rays traced for each row.
    pub fn trace(ctx: &Context, rows: &[GatherPoint]) -> (Self, Vec<u64>) {
        let dim = 3 * rows.len();
        let count = ctx.vpls.len();
        let mut data = vec![0.0f32; count * dim];
        if dim == 0 || count == 0 {
            return (Self { count, dim, data }, vec![0; rows.len()]);
        }
        let materials: Vec<_> = rows
            .iter()
            .map(|gp| &ctx.scene.materials[gp.material as usize])
            .collect();
        let d_min2 = ctx.shading.d_min2;
        let bar = ctx
            .progress
            .bar(count.div_ceil(COLUMN_BLOCK) as u64, "matrix rows");
        let rays = data
            .par_chunks_mut(COLUMN_BLOCK * dim)
            .enumerate()
            .map(|(b, block)| {
                let first = b * COLUMN_BLOCK;
                let vpls = &ctx.vpls[first..first + block.len() / dim];
                let mut per_row = vec![0u64; rows.len()];
                let mut pending = Pending::<(usize, Vec3)>::new();
                for (i, gp) in rows.iter().enumerate() {
                    let point = ShadingPoint::new(gp, materials[i]);
                    for (k, v) in vpls.iter().enumerate() {
                        let u = point.unshadowed(v, d_min2);
                        if u.max_element() > 0.0 {
                            pending.push(shadow_ray(gp, v), (k * dim + 3 * i, u));
                            per_row[i] += 1;
                        }
                    }
                    if pending.rays.len() >= BATCH {
                        pending.flush(ctx.tracer, |&(at, u)| {
                            block[at..at + 3].copy_from_slice(&u.to_array())
                        });
                    }
                }
                pending.flush(ctx.tracer, |&(at, u)| {
                    block[at..at + 3].copy_from_slice(&u.to_array())
                });
                bar.inc(1);
                per_row
            })
            .reduce(
                || vec![0u64; rows.len()],
                |mut a, b| {
                    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                    a
                },
            );
        bar.finish_and_clear();
        (Self { count, dim, data }, rays)
    }

    /// The same values stored row by row, to take a few rows of every column
    /// ([`RowMajor::restrict`]) without reading the whole matrix.
    pub fn to_row_major(&self) -> RowMajor {
        // Rows in groups of 16: one pass over the columns reads 48 consecutive values of each
        // and writes 16 output rows sequentially.
        const GROUP: usize = 16;
        let rows = self.dim / 3;
        let width = 3 * self.count;
        let mut data = vec![0.0f32; rows * width];
        if width > 0 {
            data.par_chunks_mut(GROUP * width)
                .enumerate()
                .for_each(|(g, out)| {
                    let first = 3 * g * GROUP;
                    let n = out.len() / width;
                    for k in 0..self.count {
                        let c = &self.column(k)[first..first + 3 * n];
                        for i in 0..n {
                            out[i * width + 3 * k..i * width + 3 * k + 3]
                                .copy_from_slice(&c[3 * i..3 * i + 3]);
                        }
                    }
                });
        }
        RowMajor {
            count: self.count,
            rows,
            data,
        }
    }

    /// ‖ρ_k‖ of every column.
    pub fn norms(&self) -> Vec<f64> {
        if self.dim == 0 {
            return vec![0.0; self.count];
        }
        self.data
            .par_chunks(self.dim * COLUMN_BLOCK)
            .flat_map_iter(|block| {
                block
                    .chunks(self.dim)
                    .map(|c| c.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt())
            })
            .collect()
    }
}

/// Reduced columns stored row by row: row i's R, G, B of every column in turn.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RowMajor {
    /// Number of columns (VPLs).
    pub count: usize,
    /// Number of rows.
    pub rows: usize,
    /// Row i is `data[3·count·i .. 3·count·(i + 1)]`.
    pub data: Vec<f32>,
}

impl RowMajor {
    /// The columns at the rows `rows` only.
    pub fn restrict(&self, rows: &[usize]) -> Columns {
        let dim = 3 * rows.len();
        let width = 3 * self.count;
        let sources: Vec<&[f32]> = rows
            .iter()
            .map(|&i| &self.data[i * width..(i + 1) * width])
            .collect();
        let mut data = Vec::with_capacity(self.count * dim);
        for k in 0..self.count {
            for row in &sources {
                data.extend_from_slice(&row[3 * k..3 * k + 3]);
            }
        }
        Columns {
            count: self.count,
            dim,
            data,
        }
    }
}

/// A partition of the columns into clusters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clustering {
    /// Column indices, cluster after cluster.
    pub order: Vec<u32>,
    /// Each cluster's range `[start, end)` in `order`.
    pub ranges: Vec<(u32, u32)>,
}

impl Clustering {
    /// Every column its own cluster.
    pub fn singletons(count: usize) -> Self {
        Self {
            order: (0..count as u32).collect(),
            ranges: (0..count as u32).map(|k| (k, k + 1)).collect(),
        }
    }

    /// Number of clusters.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }

    /// Whether there is no cluster.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// The columns of cluster `c`.
    pub fn members(&self, c: usize) -> &[u32] {
        let (a, b) = self.ranges[c];
        &self.order[a as usize..b as usize]
    }

    /// Check that the clusters are non-empty and hold each of `count` columns exactly once.
    pub fn validate(&self, count: usize) -> Result<(), String> {
        let mut seen = vec![false; count];
        let mut total = 0;
        for c in 0..self.len() {
            let m = self.members(c);
            if m.is_empty() {
                return Err(format!("cluster {c} is empty"));
            }
            for &k in m {
                let slot = seen
                    .get_mut(k as usize)
                    .ok_or_else(|| format!("cluster {c} holds column {k} of {count}"))?;
                if std::mem::replace(slot, true) {
                    return Err(format!("column {k} is in two clusters"));
                }
            }
            total += m.len();
        }
        if total != count || self.order.len() != count {
            return Err(format!("{total} of {count} columns are clustered"));
        }
        Ok(())
    }
}

/// `a · b` in f64, with four partial sums (of every fourth term) so that the additions do not
/// wait on each other.
#[inline]
fn dot(a: &[f32], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4
        .remainder()
        .iter()
        .zip(b4.remainder())
        .map(|(&x, &y)| x as f64 * y)
        .sum();
    for (x, y) in a4.zip(b4) {
        for l in 0..4 {
            acc[l] += x[l] as f64 * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// A uniform f64 in [0, 1) with 53 random bits.
fn uniform_f64(rng: &mut Rng) -> f64 {
    let hi = (rng.next_u32() as u64) << 21;
    let lo = (rng.next_u32() >> 11) as u64;
    (hi | lo) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal deviate (Box–Muller).
fn gaussian(rng: &mut Rng) -> f64 {
    let u1 = 1.0 - uniform_f64(rng);
    let u2 = uniform_f64(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The MRCS cost of the cluster `members`: (Σ ‖ρ_k‖)² − ‖Σ ρ_k‖², and 0 for fewer than two
/// members. `norms` are the columns' norms, `sum` is scratch space.
///
/// The difference of two nearly equal sums loses the digits of their rounding: a cost below
/// [`ZERO_COST`] × (Σ ‖ρ_k‖)², which parallel columns give, counts as 0 (an angular spread of
/// the normalised columns below about 3e-5).
pub fn cost(columns: &Columns, norms: &[f64], members: &[u32], sum: &mut Vec<f64>) -> f64 {
    if members.len() < 2 {
        return 0.0;
    }
    sum.clear();
    sum.resize(columns.dim, 0.0);
    let mut total = 0.0;
    for &k in members {
        total += norms[k as usize];
        for (s, &x) in sum.iter_mut().zip(columns.column(k as usize)) {
            *s += x as f64;
        }
    }
    let c = total * total - sum.iter().map(|s| s * s).sum::<f64>();
    if c > ZERO_COST * total * total {
        c
    } else {
        0.0
    }
}

/// Costs below this share of (Σ ‖ρ_k‖)² are rounding, not spread (see [`cost`]).
pub const ZERO_COST: f64 = 1e-9;

/// MRCS's sampling-based clustering (methods.md A.1 step 2.1, A.2 step 5).
///
/// Draw `samples` centres with replacement, with probability ∝ α_k = Σ_l (‖ρ_k‖‖ρ_l‖ − ρ_k·ρ_l)
/// (a column's cost against all others), each draw adding 1 / (samples · p_k) to its centre's
/// weight w; then put every column in the cluster of the centre c that minimises
/// w_c (‖ρ_c‖‖ρ_k‖ − ρ_c·ρ_k). Columns that are zero at every row have no direction: they make
/// one cluster of their own, the last. Clusters are listed by their centres' column order, each
/// in column order.
pub fn sample_clusters(
    columns: &Columns,
    norms: &[f64],
    samples: usize,
    rng: &mut Rng,
) -> Clustering {
    let n = columns.count;
    let dim = columns.dim;
    let nonzero: Vec<u32> = (0..n as u32).filter(|&k| norms[k as usize] > 0.0).collect();
    let zero: Vec<u32> = (0..n as u32)
        .filter(|&k| norms[k as usize] <= 0.0)
        .collect();
    let finish = |mut groups: Vec<Vec<u32>>| {
        groups.push(zero.clone());
        let mut order = Vec::with_capacity(n);
        let mut ranges = Vec::new();
        for g in groups.into_iter().filter(|g| !g.is_empty()) {
            let start = order.len() as u32;
            order.extend(g);
            ranges.push((start, order.len() as u32));
        }
        Clustering { order, ranges }
    };
    if nonzero.is_empty() || samples == 0 {
        return finish(vec![nonzero]);
    }

    // α_k = ‖ρ_k‖ Σ_l ‖ρ_l‖ − ρ_k · Σ_l ρ_l, with the sums over fixed blocks in order.
    let total_norm: f64 = nonzero.iter().map(|&k| norms[k as usize]).sum();
    let partial: Vec<Vec<f64>> = nonzero
        .par_chunks(COLUMN_BLOCK)
        .map(|ks| {
            let mut s = vec![0.0f64; dim];
            for &k in ks {
                for (s, &x) in s.iter_mut().zip(columns.column(k as usize)) {
                    *s += x as f64;
                }
            }
            s
        })
        .collect();
    let mut total = vec![0.0f64; dim];
    for p in &partial {
        total.iter_mut().zip(p).for_each(|(t, x)| *t += x);
    }
    let alpha: Vec<f64> = nonzero
        .par_iter()
        .map(|&k| {
            let k = k as usize;
            (norms[k] * total_norm - dot(columns.column(k), &total)).max(0.0)
        })
        .collect();
    let mut cdf = Vec::with_capacity(alpha.len());
    let mut acc = 0.0;
    for &a in &alpha {
        acc += a;
        cdf.push(acc);
    }

    // Draw the centres; their weights are Σ 1 / (samples · p) over their draws.
    let mut centres: BTreeMap<u32, f64> = BTreeMap::new();
    for _ in 0..samples {
        let (i, p) = if acc > 0.0 {
            let u = uniform_f64(rng) * acc;
            let mut i = cdf.partition_point(|&c| c <= u).min(alpha.len() - 1);
            while alpha[i] <= 0.0 && i > 0 {
                i -= 1; // only when rounding put u at the very end
            }
            (i, alpha[i] / acc)
        } else {
            // All columns parallel: every α is 0, and any centre is as good as any other.
            (
                rng.below(nonzero.len() as u32) as usize,
                1.0 / nonzero.len() as f64,
            )
        };
        *centres.entry(nonzero[i]).or_insert(0.0) += 1.0 / (samples as f64 * p);
    }
    let centre_cols: Vec<usize> = centres.keys().map(|&k| k as usize).collect();
    let weights: Vec<f64> = centres.values().copied().collect();

    // Assign: w_c (‖ρ_c‖‖ρ_k‖ − ρ_c·ρ_k), with the dot products as one matrix product per block
    // of columns (centres × dim times dim × block).
    let centre_matrix = DMatrix::<f32>::from_fn(centre_cols.len(), dim, |c, e| {
        columns.data[centre_cols[c] * dim + e]
    });
    let assignment: Vec<u32> = columns
        .data
        .par_chunks(COLUMN_BLOCK * dim)
        .enumerate()
        .flat_map_iter(|(b, block)| {
            let first = b * COLUMN_BLOCK;
            let len = block.len() / dim;
            let products = &centre_matrix * DMatrixView::from_slice(block, dim, len);
            let centre_cols = &centre_cols;
            let weights = &weights;
            (0..len).map(move |j| {
                let nk = norms[first + j];
                let mut best = (f64::INFINITY, 0u32);
                for (c, (&col, &w)) in centre_cols.iter().zip(weights).enumerate() {
                    let d = w * (norms[col] * nk - products[(c, j)] as f64).max(0.0);
                    if d < best.0 {
                        best = (d, c as u32);
                    }
                }
                best.1
            })
        })
        .collect();
    let mut groups = vec![Vec::new(); centre_cols.len()];
    for &k in &nonzero {
        groups[assignment[k as usize] as usize].push(k);
    }
    finish(groups)
}

/// How [`split_clusters`] cuts a cluster in two.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// MRCS: project the normalised columns ρ̂_k onto a random (Gaussian) direction and cut the
    /// sorted projections where the two halves' costs sum to the least.
    RandomLine,
    /// LightSlice (as its authors' code does): project the columns onto the difference of the
    /// cluster's two largest-norm columns and cut at the middle of the projections' range; in
    /// halves, by position, if that leaves one side empty.
    LargestPair,
}

/// A cluster in the splitting heap: largest cost first, then the lowest cluster id.
#[derive(Clone, Copy, Debug)]
struct Queued {
    cost: f64,
    cluster: u32,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        self.cost
            .total_cmp(&other.cost)
            .then(other.cluster.cmp(&self.cluster))
    }
}

/// Scratch space of the splits, reused across them.
#[derive(Default)]
struct Workspace {
    sum: Vec<f64>,
    line: Vec<f64>,
    keyed: Vec<(f64, u32)>,
    left: Vec<f64>,
    right: Vec<f64>,
    sides: Vec<u32>,
}

/// Top-down splitting (methods.md A.1 step 2.2, A.2 step 6): split the cluster of largest
/// cost in two, `split`'s way, until there are `count` clusters or no cluster has a positive
/// cost. The new cluster of each split is appended; the old one keeps its index.
pub fn split_clusters(
    columns: &Columns,
    norms: &[f64],
    clustering: &mut Clustering,
    count: usize,
    split: Split,
    rng: &mut Rng,
) {
    let mut ws = Workspace::default();
    let mut heap: BinaryHeap<Queued> = (0..clustering.len())
        .map(|c| Queued {
            cost: cost(columns, norms, clustering.members(c), &mut ws.sum),
            cluster: c as u32,
        })
        .collect();
    while clustering.len() < count {
        let Some(top) = heap.pop() else { break };
        if top.cost <= 0.0 {
            break;
        }
        let c = top.cluster as usize;
        let (a, b) = clustering.ranges[c];
        let members = &mut clustering.order[a as usize..b as usize];
        let mid = match split {
            Split::RandomLine => split_random_line(columns, norms, members, &mut ws, rng),
            Split::LargestPair => split_largest_pair(columns, norms, members, &mut ws),
        };
        debug_assert!(mid > 0 && mid < members.len());
        let mid = a + mid as u32;
        clustering.ranges[c] = (a, mid);
        clustering.ranges.push((mid, b));
        for cluster in [c, clustering.len() - 1] {
            heap.push(Queued {
                cost: cost(columns, norms, clustering.members(cluster), &mut ws.sum),
                cluster: cluster as u32,
            });
        }
    }
}

/// [`Split::RandomLine`]: sorts `members` along a random line and returns the cut (1..len).
fn split_random_line(
    columns: &Columns,
    norms: &[f64],
    members: &mut [u32],
    ws: &mut Workspace,
    rng: &mut Rng,
) -> usize {
    let m = members.len();
    ws.line.clear();
    ws.line.extend((0..columns.dim).map(|_| gaussian(rng)));
    ws.keyed.clear();
    ws.keyed.extend(members.iter().map(|&k| {
        let n = norms[k as usize];
        let p = if n > 0.0 {
            dot(columns.column(k as usize), &ws.line) / n
        } else {
            0.0
        };
        (p, k)
    }));
    ws.keyed
        .sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    for (slot, &(_, k)) in members.iter_mut().zip(&ws.keyed) {
        *slot = k;
    }
    // Costs of every prefix and suffix, adding one column at a time:
    // ‖S + ρ‖² = ‖S‖² + 2 S·ρ + ‖ρ‖².
    let sweep = |order: &mut dyn Iterator<Item = u32>, out: &mut Vec<f64>, sum: &mut Vec<f64>| {
        sum.clear();
        sum.resize(columns.dim, 0.0);
        out.clear();
        out.push(0.0);
        let (mut total, mut sq) = (0.0f64, 0.0f64);
        for k in order {
            let (col, n) = (columns.column(k as usize), norms[k as usize]);
            sq += 2.0 * dot(col, sum) + n * n;
            for (s, &x) in sum.iter_mut().zip(col) {
                *s += x as f64;
            }
            total += n;
            out.push((total * total - sq).max(0.0));
        }
    };
    sweep(&mut members.iter().copied(), &mut ws.left, &mut ws.sum);
    sweep(
        &mut members.iter().rev().copied(),
        &mut ws.right,
        &mut ws.sum,
    );
    // left[i]: cost of members[..i]; right[m − i]: cost of members[i..].
    (1..m)
        .min_by(|&i, &j| {
            (ws.left[i] + ws.right[m - i])
                .total_cmp(&(ws.left[j] + ws.right[m - j]))
                .then(i.cmp(&j))
        })
        .unwrap_or(m / 2)
}

/// [`Split::LargestPair`]: partitions `members` (stably) and returns the cut (1..len).
fn split_largest_pair(
    columns: &Columns,
    norms: &[f64],
    members: &mut [u32],
    ws: &mut Workspace,
) -> usize {
    let m = members.len();
    // The two largest norms, the earlier member first on ties.
    let (mut first, mut second) = (0usize, usize::MAX);
    for i in 1..m {
        let n = norms[members[i] as usize];
        if n > norms[members[first] as usize] {
            second = first;
            first = i;
        } else if second == usize::MAX || n > norms[members[second] as usize] {
            second = i;
        }
    }
    let (a, b) = (
        columns.column(members[first] as usize),
        columns.column(members[second] as usize),
    );
    ws.line.clear();
    ws.line
        .extend(a.iter().zip(b).map(|(&x, &y)| x as f64 - y as f64));
    ws.keyed.clear();
    ws.keyed.extend(
        members
            .iter()
            .map(|&k| (dot(columns.column(k as usize), &ws.line), k)),
    );
    let (lo, hi) = ws
        .keyed
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(p, _)| {
            (lo.min(p), hi.max(p))
        });
    let middle = 0.5 * (lo + hi);
    let left = ws.keyed.iter().filter(|&&(p, _)| p <= middle).count();
    if left == 0 || left == m {
        return m / 2;
    }
    ws.sides.clear();
    ws.sides.extend(
        ws.keyed
            .iter()
            .filter(|&&(p, _)| p <= middle)
            .chain(ws.keyed.iter().filter(|&&(p, _)| p > middle))
            .map(|&(_, k)| k),
    );
    members.copy_from_slice(&ws.sides);
    left
}

/// The VPL that stands for a cluster, and its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Representative {
    /// Index of the VPL.
    pub vpl: u32,
    /// The factor its contribution is scaled by.
    pub weight: f32,
}

/// For every cluster, a representative drawn with probability ‖ρ_k‖ / Σ_C ‖ρ_l‖ and scaled by
/// Σ_C ‖ρ_l‖ / ‖ρ_rep‖ (methods.md A.1 step 3): an unbiased estimate of the cluster's sum. A
/// cluster that is zero at every traced row is drawn ∝ `fallback` instead (with weight
/// Σ fallback / fallback_rep), uniformly if that is zero too (weight |C|), so that light the
/// traced rows do not see is still estimated without bias. One draw per cluster, in order.
pub fn representatives(
    clustering: &Clustering,
    norms: &[f64],
    fallback: &[f64],
    rng: &mut Rng,
) -> Vec<Representative> {
    (0..clustering.len())
        .map(|c| {
            let members = clustering.members(c);
            let total_norm: f64 = members.iter().map(|&k| norms[k as usize]).sum();
            let total_fallback: f64 = members.iter().map(|&k| fallback[k as usize]).sum();
            let importance: &[f64] = if total_norm > 0.0 { norms } else { fallback };
            let total = if total_norm > 0.0 {
                total_norm
            } else {
                total_fallback
            };
            if total <= 0.0 {
                let k = members[rng.below(members.len() as u32) as usize];
                return Representative {
                    vpl: k,
                    weight: members.len() as f32,
                };
            }
            let u = uniform_f64(rng) * total;
            let mut acc = 0.0;
            let mut chosen = None;
            for &k in members {
                let x = importance[k as usize];
                if x <= 0.0 {
                    continue;
                }
                acc += x;
                chosen = Some(k);
                if acc > u {
                    break;
                }
            }
            // `chosen` is the first member past u, or the last positive one when rounding
            // put u at the very end.
            let k = chosen.expect("a positive total has a positive member");
            Representative {
                vpl: k,
                weight: (total / importance[k as usize]) as f32,
            }
        })
        .collect()
}

/// The radiance at each of `points` (indices of `ctx`'s gather points) from the weighted
/// representatives `reps`, with one shadow ray per representative whose unshadowed value is
/// non-zero, and the rays each point traced. Contributions are summed in f64 in the order of
/// `reps`.
pub fn shade(ctx: &Context, points: &[u32], reps: &[(Vpl, f32)]) -> (Vec<Vec3>, Vec<u32>) {
    let mut sums = vec![DVec3::ZERO; points.len()];
    let mut rays = vec![0u32; points.len()];
    let mut pending = Pending::<(usize, DVec3)>::new();
    for (i, &g) in points.iter().enumerate() {
        let gp = &ctx.gather.points[g as usize];
        let point = ShadingPoint::new(gp, &ctx.scene.materials[gp.material as usize]);
        for (v, w) in reps {
            let u = point.unshadowed(v, ctx.shading.d_min2);
            if u.max_element() > 0.0 {
                pending.push(shadow_ray(gp, v), (i, u.as_dvec3() * *w as f64));
                rays[i] += 1;
            }
        }
        if pending.rays.len() >= BATCH {
            pending.flush(ctx.tracer, |&(i, c)| sums[i] += c);
        }
    }
    pending.flush(ctx.tracer, |&(i, c)| sums[i] += c);
    (sums.into_iter().map(|s| s.as_vec3()).collect(), rays)
}

/// `total` rays spread over `n` gather points: each gets `total / n`, the first `total % n` one
/// more, so that the shares sum to `total` exactly.
pub fn spread(total: u64, n: usize) -> impl Iterator<Item = u32> {
    let n64 = n.max(1) as u64;
    let (each, rest) = (total / n64, total % n64);
    (0..n as u64).map(move |i| u32::try_from(each + u64::from(i < rest)).unwrap_or(u32::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Domain;

    /// Random non-negative columns in a few families (each family a direction with noise),
    /// some zero.
    fn columns(count: usize, rows: usize, seed: u64) -> Columns {
        let dim = 3 * rows;
        let mut rng = Rng::new(seed, Domain::Method, 0);
        let families: Vec<Vec<f32>> = (0..6)
            .map(|_| (0..dim).map(|_| rng.next_f32().powi(3)).collect())
            .collect();
        let mut data = Vec::with_capacity(count * dim);
        for k in 0..count {
            let f = &families[rng.below(6) as usize];
            let scale = 10.0 * rng.next_f32() + 0.01;
            for &x in f {
                let v = if k % 17 == 0 {
                    0.0
                } else {
                    scale * x * (0.8 + 0.4 * rng.next_f32())
                };
                data.push(v);
            }
        }
        Columns { count, dim, data }
    }

    fn total_cost(c: &Columns, norms: &[f64], cl: &Clustering) -> f64 {
        let mut sum = Vec::new();
        (0..cl.len())
            .map(|i| cost(c, norms, cl.members(i), &mut sum))
            .sum()
    }

    #[test]
    fn cost_is_the_pairwise_sum() {
        let c = columns(40, 5, 1);
        let norms = c.norms();
        let members: Vec<u32> = (0..40).collect();
        let mut pairwise = 0.0;
        for &k in &members {
            for &l in &members {
                let (a, b) = (c.column(k as usize), c.column(l as usize));
                let d: f64 = a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum();
                pairwise += norms[k as usize] * norms[l as usize] - d;
            }
        }
        let direct = cost(&c, &norms, &members, &mut Vec::new());
        assert!(
            (direct - pairwise).abs() <= 1e-9 * pairwise,
            "{direct} vs {pairwise}"
        );
        assert_eq!(cost(&c, &norms, &members[..1], &mut Vec::new()), 0.0);
    }

    #[test]
    fn splitting_never_increases_the_cost() {
        for split in [Split::RandomLine, Split::LargestPair] {
            let c = columns(600, 8, 2);
            let norms = c.norms();
            let mut rng = Rng::new(3, Domain::Method, 1);
            let mut cl = sample_clusters(&c, &norms, 10, &mut rng);
            cl.validate(c.count).unwrap();
            let mut before = total_cost(&c, &norms, &cl);
            let start = cl.len();
            assert!(before > 0.0);
            // One split at a time: each may only lower (or keep) the total.
            for target in cl.len() + 1..=cl.len() + 60 {
                split_clusters(&c, &norms, &mut cl, target, split, &mut rng);
                cl.validate(c.count).unwrap();
                let after = total_cost(&c, &norms, &cl);
                assert!(
                    after <= before * (1.0 + 1e-12) + 1e-12,
                    "{split:?}: {before} → {after} at {target} clusters"
                );
                before = after;
            }
            assert_eq!(cl.len(), start + 60, "{split:?}");
        }
    }

    #[test]
    fn every_column_is_in_exactly_one_cluster() {
        let c = columns(1000, 4, 4);
        let norms = c.norms();
        let zero = norms.iter().filter(|&&n| n == 0.0).count();
        assert!(zero > 0, "the test has zero columns");
        for (samples, count) in [(1, 1), (5, 40), (150, 300), (2000, 999)] {
            let mut rng = Rng::new(5, Domain::Method, samples as u64);
            let cl = sample_clusters(&c, &norms, samples, &mut rng);
            cl.validate(c.count).unwrap();
            assert!(cl.len() <= samples + 1);
            // Zero columns are one cluster, the last.
            let last = cl.members(cl.len() - 1);
            assert_eq!(last.len(), zero);
            assert!(last.iter().all(|&k| norms[k as usize] == 0.0));
            for split in [Split::RandomLine, Split::LargestPair] {
                let mut s = cl.clone();
                split_clusters(&c, &norms, &mut s, count, split, &mut rng);
                s.validate(c.count).unwrap();
                assert!(s.len() <= count.max(cl.len()));
            }
        }
        Clustering::singletons(7).validate(7).unwrap();
        assert!(Clustering::singletons(7).validate(8).is_err());
    }

    #[test]
    fn splitting_separates_distinct_directions() {
        // Two families of parallel columns.
        let dim = 6;
        let mut data = Vec::new();
        for k in 0..20 {
            let s = 1.0 + k as f32;
            let dir = if k % 2 == 0 {
                [1.0, 0.0, 2.0, 0.0, 1.0, 0.0]
            } else {
                [0.0, 3.0, 0.0, 1.0, 0.0, 1.0]
            };
            data.extend(dir.map(|x| x * s));
        }
        let c = Columns {
            count: 20,
            dim,
            data,
        };
        let norms = c.norms();
        // The random line's best cut separates them at once; the largest pair's midpoint peels
        // off the larger columns of one family at a time, until every cluster is pure.
        for split in [Split::RandomLine, Split::LargestPair] {
            let mut cl = Clustering {
                order: (0..20).collect(),
                ranges: vec![(0, 20)],
            };
            split_clusters(
                &c,
                &norms,
                &mut cl,
                20,
                split,
                &mut Rng::new(0, Domain::Method, 9),
            );
            cl.validate(20).unwrap();
            if split == Split::RandomLine {
                assert_eq!(cl.len(), 2, "costs are zero after one split: {cl:?}");
            }
            assert!(cl.len() < 20, "{split:?} stops when the costs are zero");
            for i in 0..cl.len() {
                let parity: Vec<u32> = cl.members(i).iter().map(|k| k % 2).collect();
                assert!(parity.windows(2).all(|w| w[0] == w[1]), "{split:?}: {cl:?}");
            }
        }
    }

    #[test]
    fn representatives_are_drawn_in_proportion_to_their_norms() {
        // One cluster of five columns with norms 1..5, zero excluded; 60,000 draws. Each
        // share's standard deviation is sqrt(p(1 − p)/n) ≤ 0.0021; allow 4σ = 0.0085.
        let norms = [1.0, 0.0, 2.0, 3.0, 4.0, 5.0];
        let fallback = [1.0; 6];
        let cl = Clustering {
            order: (0..6).collect(),
            ranges: vec![(0, 6)],
        };
        let draws = 60_000;
        let mut counts = [0usize; 6];
        let mut rng = Rng::new(11, Domain::Method, 0);
        for _ in 0..draws {
            let r = representatives(&cl, &norms, &fallback, &mut rng)[0];
            counts[r.vpl as usize] += 1;
            // The weight is the cluster's norm over the representative's.
            assert_eq!(r.weight, (15.0 / norms[r.vpl as usize]) as f32);
        }
        assert_eq!(counts[1], 0, "a zero-norm column is never drawn");
        for k in [0, 2, 3, 4, 5] {
            let share = counts[k] as f64 / draws as f64;
            let expected = norms[k] / 15.0;
            assert!(
                (share - expected).abs() < 0.0085,
                "column {k}: {share} vs {expected}"
            );
        }
        // A cluster zero at every row draws by the fallback, here uniformly.
        let zero = [0.0; 6];
        let mut counts = [0usize; 6];
        for _ in 0..draws {
            let r = representatives(&cl, &zero, &fallback, &mut rng)[0];
            counts[r.vpl as usize] += 1;
            assert_eq!(r.weight, 6.0);
        }
        for c in counts {
            assert!(
                (c as f64 / draws as f64 - 1.0 / 6.0).abs() < 0.0085,
                "{counts:?}"
            );
        }
        // Singletons stand for themselves with weight 1.
        let s = representatives(&Clustering::singletons(6), &norms, &fallback, &mut rng);
        assert!(
            s.iter()
                .enumerate()
                .all(|(k, r)| r.vpl == k as u32 && r.weight == 1.0)
        );
    }

    #[test]
    fn sampled_centres_follow_alpha_and_clusters_group_directions() {
        // Three exact families: with enough samples every family gets a centre, and no cluster
        // mixes families (each column is at distance 0 from its family's centre).
        let dim = 9;
        let dirs = [
            [1.0f32, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 1.0],
        ];
        let mut data = Vec::new();
        for k in 0..300 {
            data.extend(dirs[k % 3].map(|x| x * (1.0 + (k % 7) as f32)));
        }
        let c = Columns {
            count: 300,
            dim,
            data,
        };
        let norms = c.norms();
        let cl = sample_clusters(&c, &norms, 30, &mut Rng::new(2, Domain::Method, 0));
        cl.validate(300).unwrap();
        for i in 0..cl.len() {
            let fam: Vec<u32> = cl.members(i).iter().map(|k| k % 3).collect();
            assert!(fam.windows(2).all(|w| w[0] == w[1]), "{fam:?}");
        }
    }

    #[test]
    fn row_major_restriction_is_the_columns_at_those_rows() {
        let c = columns(1000, 37, 8);
        let r = c.to_row_major();
        assert_eq!(r.rows, 37);
        for (k, i) in [(0, 0), (999, 36), (500, 17)] {
            assert_eq!(
                &r.data[3 * (i * 1000 + k)..3 * (i * 1000 + k) + 3],
                &c.column(k)[3 * i..3 * i + 3]
            );
        }
        let rows = [36, 0, 5, 5, 20];
        let s = r.restrict(&rows);
        assert_eq!((s.count, s.dim), (1000, 15));
        for k in 0..1000 {
            for (j, &i) in rows.iter().enumerate() {
                assert_eq!(
                    &s.column(k)[3 * j..3 * j + 3],
                    &c.column(k)[3 * i..3 * i + 3]
                );
            }
        }
        let norms = c.norms();
        for k in [0, 1, 999] {
            let direct: f64 = c
                .column(k)
                .iter()
                .map(|&x| (x as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            assert_eq!(norms[k], direct);
        }
    }

    #[test]
    fn spread_sums_exactly() {
        for (total, n) in [(0u64, 5usize), (7, 3), (1000, 7), (5, 10)] {
            let v: Vec<u32> = spread(total, n).collect();
            assert_eq!(v.len(), n);
            assert_eq!(v.iter().map(|&x| x as u64).sum::<u64>(), total);
            assert!(v.iter().max().unwrap() - v.iter().min().unwrap() <= 1);
        }
    }
}
