//! Step 8, shading (methods.md §2.8): each untraced entry's visibility is its recovered
//! luminance over its unshadowed luminance, V̂_ij = L̂_ij / U_ij, or where the slice is not
//! recovered its prediction, 1 or 0; traced entries are exact; a gather point's radiance is
//! Σ_j V̂_ij · U_ij (RGB), summed in f64 in column order.

use glam::{DVec3, Vec3};

use super::matrix::{Entry, LOW, Reduced, gather_bits};
use super::prediction::Guesses;
use super::recovery::recovered;
use super::separation::Separated;
use crate::color::luminance;
use crate::shading::ShadingPoint;
use crate::vpl::VplKind;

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
    let e = matrix.state[k];
    if let (Entry::Unknown, Some(s)) = (e, recovery) {
        return recovered(s, matrix, k) / matrix.u[k] as f64;
    }
    if lit(e, guesses, k) { 1.0 } else { 0.0 }
}

/// Whether entry `k`, in state `e`, is lit where the slice is not recovered: traced visible, or
/// untraced and predicted visible. A select rather than a jump on the state: the states along
/// a row or a column are mixed.
#[inline]
fn lit(e: Entry, guesses: &Guesses, k: usize) -> bool {
    (e == Entry::Visible) | ((e == Entry::Unknown) & guesses.visible(k))
}

/// The radiance of every row of `matrix`, from the recovered matrix where `recovery` is given,
/// else from the predictions `guesses`.
pub fn shade(matrix: &Reduced, guesses: &Guesses, recovery: Option<&Separated>) -> Vec<Vec3> {
    let mut radiance = vec![DVec3::ZERO; matrix.m];
    if recovery.is_none() {
        // V̂ is 1 or 0: each entry adds its U or nothing, by a select rather than branches
        // on the states (a mixed column mispredicts them); adding 0 leaves a row's sum as the
        // branches left it.
        for j in 0..matrix.n {
            let at = matrix.at(0, j);
            let state = &matrix.state[at..][..matrix.m];
            let u_rgb = &matrix.u_rgb[at..][..matrix.m];
            for (i, (row, (&e, &u))) in radiance.iter_mut().zip(state.iter().zip(u_rgb)).enumerate()
            {
                *row += if lit(e, guesses, at + i) {
                    u.as_dvec3()
                } else {
                    DVec3::ZERO
                };
            }
        }
        return radiance.into_iter().map(|r| r.as_vec3()).collect();
    }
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

/// How a gather point of a merged row is shaded ([`members`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Member {
    /// With its row's radiance.
    Row,
    /// With its own unshadowed values and its row's visibility.
    Own(Vec3),
    /// Its unshadowed values differ too much from its row's for the row to stand for it
    /// ([`APART_U`]): it is rendered as a row of its own.
    Apart,
}

/// A lit entry of a merged row, as [`members`] reads it: its luminance V̂ · U, its column, V̂
/// and U (RGB).
pub type Lit = (f32, u32, f64, Vec3);

/// What [`members`] and the points' checks read of a block of a slice's rows, gathered in one
/// pass down the columns ([`RowBlock::fill`]): along a row of the column-major matrix each
/// entry is a column's length from the last, down a column a block's entries lie side by
/// side. Each row's lit entries and sums are found in column order, as they were row by row,
/// so they are the same values (test below).
#[derive(Default)]
pub struct RowBlock {
    /// The block's first row.
    start: usize,
    /// The matrix's columns.
    n: usize,
    /// Row `r` of the block's lit entries in column order: `lit[r * n..][..count[r]]`.
    lit: Vec<Lit>,
    count: Vec<usize>,
    /// Per row, Σ_j V̂_ij · U_ij (RGB) in column order.
    own: Vec<DVec3>,
    /// Per row, its [`PROBE_COLUMNS`] largest columns by U (U > 0): (U, column), the largest
    /// first, ties by column, as [`largest_columns`] orders them.
    largest: Vec<Vec<(f32, u32)>>,
    /// Per row, the U a column must exceed to be among its largest so far: 0 until it holds
    /// [`PROBE_COLUMNS`], then the least of them (a later column with an equal U ranks after).
    least: Vec<f32>,
}

impl RowBlock {
    /// Rows `rows` of `matrix`, those for which `wanted` holds (the others are left empty).
    /// Where the slice is recovered (V̂ any value) an entry is written to its row's list
    /// whether lit or not and the list's end moved past it only if lit, and its U · V̂ added
    /// to the row's sum either way (adding 0 leaves the sum as it was): the states along a
    /// row are mixed, and a jump on each would be mispredicted. Where it is not, see
    /// [`RowBlock::fill_predicted`].
    pub fn fill(
        &mut self,
        matrix: &Reduced,
        guesses: &Guesses,
        recovery: Option<&Separated>,
        rows: std::ops::Range<usize>,
        wanted: impl Fn(usize) -> bool,
    ) {
        let (len, n) = (rows.len(), matrix.n);
        self.start = rows.start;
        self.n = n;
        // Every place is written before it is read: kept from block to block, not cleared.
        if self.lit.len() < len * n {
            self.lit.resize(len * n, (0.0, 0, 0.0, Vec3::ZERO));
        }
        self.count.clear();
        self.count.resize(len, 0);
        self.own.clear();
        self.own.resize(len, DVec3::ZERO);
        self.largest
            .resize_with(len.max(self.largest.len()), Vec::new);
        for largest in &mut self.largest[..len] {
            largest.clear();
        }
        self.least.clear();
        self.least.resize(len, 0.0);
        let want: Vec<bool> = rows.clone().map(wanted).collect();
        if recovery.is_none() {
            self.fill_predicted(matrix, guesses, rows.start, &want);
            return;
        }
        for j in 0..n {
            let at = matrix.at(rows.start, j);
            let (us, rgbs) = (&matrix.u[at..][..len], &matrix.u_rgb[at..][..len]);
            for r in (0..len).filter(|&r| want[r]) {
                let u = us[r];
                self.offer(r, u, j);
                // 0 where U = 0, too.
                let v = visibility(matrix, guesses, recovery, at + r);
                let rgb = rgbs[r];
                self.lit[r * n + self.count[r]] = (u * v as f32, j as u32, v, rgb);
                self.count[r] += usize::from(v != 0.0);
                self.own[r] += rgb.as_dvec3() * v;
            }
        }
    }

    /// Column `j`, with U = `u` at row `r` of the block, among the row's largest if it
    /// belongs there.
    #[inline]
    fn offer(&mut self, r: usize, u: f32, j: usize) {
        if u > self.least[r] {
            let largest = &mut self.largest[r];
            keep_largest(largest, (u, j as u32), PROBE_COLUMNS);
            if largest.len() == PROBE_COLUMNS {
                self.least[r] = largest[PROBE_COLUMNS - 1].0;
            }
        }
    }

    /// [`RowBlock::fill`] where the slice is not recovered (V̂ is 1 or 0), 64 rows of a column
    /// at a time as bit sets: its rows lit (traced visible, or untraced and predicted
    /// visible) and its rows with U > 0, whose set bits alone are visited. The entries a
    /// row does not see add nothing to its sum (0 · U, which leaves it as it was).
    fn fill_predicted(&mut self, matrix: &Reduced, guesses: &Guesses, start: usize, want: &[bool]) {
        let (len, n) = (want.len(), matrix.n);
        let wanted: Vec<u64> = want
            .chunks(64)
            .map(|c| c.iter().rev().fold(0, |w, &b| w << 1 | u64::from(b)))
            .collect();
        for j in 0..n {
            let at = matrix.at(start, j);
            let (state, us, rgbs) = (
                &matrix.state[at..][..len],
                &matrix.u[at..][..len],
                &matrix.u_rgb[at..][..len],
            );
            for (w, chunk) in state.chunks(64).enumerate() {
                let [visible, unknown, nonzero] = gather_bits(chunk, |x| {
                    [(x >> 1) & !x & LOW, x & !(x >> 1) & LOW, (x | x >> 1) & LOW]
                });
                let base = 64 * w;
                let lit = (visible | unknown & guesses.visible_from(at + base)) & wanted[w];
                let mut left = lit;
                while left != 0 {
                    let r = base + left.trailing_zeros() as usize;
                    left &= left - 1;
                    let rgb = rgbs[r];
                    self.lit[r * n + self.count[r]] = (us[r], j as u32, 1.0, rgb);
                    self.count[r] += 1;
                    self.own[r] += rgb.as_dvec3();
                }
                // U > 0 exactly where the state is not Zero.
                let mut left = nonzero & wanted[w];
                while left != 0 {
                    let r = base + left.trailing_zeros() as usize;
                    left &= left - 1;
                    self.offer(r, us[r], j);
                }
            }
        }
    }

    /// Row `i`'s lit entries (row `i` of the slice, in the block): [`members`] reorders them.
    pub fn lit(&mut self, i: usize) -> &mut [Lit] {
        let r = i - self.start;
        &mut self.lit[r * self.n..][..self.count[r]]
    }

    /// Row `i`'s Σ_j V̂_ij · U_ij.
    pub fn own(&self, i: usize) -> DVec3 {
        self.own[i - self.start]
    }

    /// Row `i`'s largest columns, the largest first: those of [`largest_columns`].
    pub fn largest(&self, i: usize) -> Vec<u32> {
        self.largest[i - self.start]
            .iter()
            .map(|&(_, j)| j)
            .collect()
    }
}

/// Put `(u, j)` into `largest` (at most `count`, the largest U first, ties by column) if it
/// belongs there; columns come in increasing order, so an equal U ranks after those held.
#[inline]
fn keep_largest(largest: &mut Vec<(f32, u32)>, (u, j): (f32, u32), count: usize) {
    if largest.len() == count && largest.last().is_none_or(|&(w, _)| u <= w) {
        return;
    }
    let at = largest.partition_point(|&(w, _)| w >= u);
    if largest.len() == count {
        largest.pop();
    }
    largest.insert(at, (u, j));
}

/// How each gather point that row `i` of `matrix` stands for (a merged row, see
/// [`merge`](super::merge)) is shaded. A point goes apart where its own U of the columns the
/// row does not see, those whose VPL's plane or the row's tangent plane passes between the
/// row and its points ([`near_planes`]), sums to more than [`HIDDEN_SHARE`] of the row's
/// radiance (the row has no visibility for them), or where its own U of the row's
/// [`PROBE_COLUMNS`] largest columns sums to more than [`APART_U`] away from the row's: the
/// row's visibility, found for the row's BRDF lobe and distances, and its refinement of the
/// cut do not carry over (on the glossy floor at 8 spp a row whose cluster the refinement had
/// split stood for points whose own lobe saw that cluster's representative 11× brighter). A
/// point whose largest columns give within [`OWN_SHARE`] of the row's, and whose columns near
/// those planes within [`OWN_SHARE`] of the row's radiance, takes the row's radiance; so does
/// every point of a row whose points' differences over the largest columns cancel, each
/// within `cancel_within` of the row's sum over them and their mean within [`OWN_SHARE`] of
/// it (their columns near the planes still within [`OWN_SHARE`]): the points are one
/// pixel's, of equal weight, so the pixel's error is their mean difference (see
/// [`CANCEL_WITHIN`]). Any other is shaded with its own unshadowed values over the slice's
/// columns and the row's visibility, plus what the row's refinement added to its own sum over
/// the columns (`row_radiance` less that sum): so a row's points share its shadow rays but
/// not their distances, angles and BRDF, and where those change across a pixel (near a light,
/// on a curved surface, along a lamp's edge-on plane) each point is shaded at its own place.
/// Columns giving less than [`SMALL_SHARE`] of the row's radiance keep the row's value, but
/// for those near the planes, where U changes by any factor across a pixel (the corner
/// light's ceiling along the lamp's plane: 1.87 for 2.79). Never below zero.
///
/// `lit` and `own` are the row's lit entries and Σ_j V̂_ij · U_ij from [`RowBlock`].
#[allow(clippy::too_many_arguments)]
pub fn members(
    matrix: &Reduced,
    i: usize,
    lit: &mut [Lit],
    own: DVec3,
    row_radiance: Vec3,
    points: &[ShadingPoint],
    d_min2: f32,
    cancel_within: f32,
    out: &mut Vec<Member>,
) {
    // The largest first (ties by column: deterministic).
    let probes = PROBE_COLUMNS.min(lit.len());
    if probes > 0 && probes < lit.len() {
        lit.select_nth_unstable_by(probes - 1, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    }
    // Columns whose VPL's plane, or the row's tangent plane, passes within the reach of the
    // row's points: across them U changes by any factor (a lamp's edge-on side), so each
    // point takes its own U of them; where the row sees none of them (U = 0: it lies just
    // behind), a point on the other side sees light with a visibility no ray of the row's
    // has found.
    let at = &matrix.points[i];
    let reach = points
        .iter()
        .map(|p| p.position().distance(at.position))
        .fold(0.0f32, f32::max);
    let near: Vec<bool> = (0..matrix.n)
        .map(|j| reach > 0.0 && near_planes(at.position, at.normal, &matrix.columns[j], reach))
        .collect();
    let hidden: Vec<u32> = (0..matrix.n as u32)
        .filter(|&j| near[j as usize] && matrix.state[matrix.at(i, j as usize)] == Entry::Zero)
        .collect();
    let top = &lit[..probes];
    let top_row: f64 = top.iter().map(|&(c, _, _, _)| c as f64).sum();
    // The lit columns near the planes, and the row's sum of V̂ · U over them.
    let grazing: Vec<Lit> = lit
        .iter()
        .copied()
        .filter(|&(_, j, _, _)| near[j as usize])
        .collect();
    let grazing_row: f64 = grazing.iter().map(|&(c, _, _, _)| c as f64).sum();
    let row_luminance = luminance(row_radiance) as f64;
    let small = SMALL_SHARE * luminance(row_radiance);
    let refined = row_radiance.as_dvec3() - own;
    let column = |j: u32| &matrix.columns[j as usize];
    let own_luminance =
        |p: &ShadingPoint, j: u32| luminance(p.unshadowed(column(j), d_min2)) as f64;
    // A point's own U of the top columns, into `top_u`, and its sum of V̂ · U over them.
    let top_of = |p: &ShadingPoint, top_u: &mut [Vec3; PROBE_COLUMNS]| -> f64 {
        for (u, &(_, j, _, _)) in top_u.iter_mut().zip(top) {
            *u = p.unshadowed(column(j), d_min2);
        }
        top_u
            .iter()
            .zip(top)
            .map(|(&u, &(_, _, v, _))| luminance(u) as f64 * v)
            .sum()
    };
    // Each point's own U of the top columns and its difference from the row over them
    // (`None`: it goes apart), and whether those differences cancel over the row's points.
    let mut differs: Vec<(Option<f64>, [Vec3; PROBE_COLUMNS])> = Vec::with_capacity(points.len());
    let (mut sum, mut count, mut widest) = (0.0f64, 0usize, 0.0f64);
    for p in points {
        let mut top_u = [Vec3::ZERO; PROBE_COLUMNS];
        let unseen: f64 = hidden.iter().map(|&j| own_luminance(p, j)).sum();
        let differ = (unseen <= HIDDEN_SHARE as f64 * row_luminance)
            .then(|| top_of(p, &mut top_u) - top_row)
            .filter(|d| d.abs() <= APART_U as f64 * top_row);
        if let Some(d) = differ {
            sum += d;
            count += 1;
            widest = widest.max(d.abs());
        }
        differs.push((differ, top_u));
    }
    let cancel = widest <= cancel_within as f64 * top_row
        && sum.abs() <= OWN_SHARE as f64 * top_row * count as f64;
    for (p, (differ, top_u)) in points.iter().zip(differs) {
        let Some(differ) = differ else {
            out.push(Member::Apart);
            continue;
        };
        // The grazing columns are read only where the top ones leave the point with its row.
        if cancel || differ.abs() <= OWN_SHARE as f64 * top_row {
            let grazing_own: f64 = grazing
                .iter()
                .map(|&(_, j, v, _)| own_luminance(p, j) * v)
                .sum();
            if (grazing_own - grazing_row).abs() <= OWN_SHARE as f64 * row_luminance {
                out.push(Member::Row);
                continue;
            }
        }
        let mut sum = DVec3::ZERO;
        // `lit` is `top` and then the rest; the top ones' own U is found above.
        for (k, &(c, j, v, rgb)) in lit.iter().enumerate() {
            let u = if c < small && !near[j as usize] {
                rgb
            } else if k < probes {
                top_u[k]
            } else {
                p.unshadowed(column(j), d_min2)
            };
            sum += u.as_dvec3() * v;
        }
        out.push(Member::Own((sum + refined).max(DVec3::ZERO).as_vec3()));
    }
}

/// Whether a point within `reach` of `position` (a row's point, with `normal`) may lie on the
/// other side of `vpl`'s emitting plane, or see it from the other side of its own tangent
/// plane, than the row: either plane passes within `reach` of the row, and not through it
/// (a VPL in the row's own plane gives nothing to any point on it).
fn near_planes(position: Vec3, normal: Vec3, vpl: &crate::vpl::Vpl, reach: f32) -> bool {
    let d = position - vpl.position;
    let flat = 1e-3 * d.length();
    let near = |x: f32| x.abs() > flat && x.abs() < reach;
    (vpl.kind == VplKind::Oriented && near(d.dot(vpl.normal)))
        || (vpl.kind != VplKind::Directional && near(d.dot(normal)))
}

/// Columns on which a merged row's point is compared with the row ([`members`]).
pub const PROBE_COLUMNS: usize = 8;

/// How far a point's largest columns may differ from its row's, as a share of their sum,
/// before the point is shaded on its own ([`members`]).
pub const OWN_SHARE: f32 = 0.02;

/// How far a point's largest columns may differ from its row's, as a share of their sum,
/// before the point is rendered as a row of its own ([`members`]).
pub const APART_U: f32 = 0.5;

/// The least `cancel_within` of [`members`]: how far each of a merged row's points may differ
/// from the row over its largest columns (a share of the row's sum over them) and still take
/// the row's radiance, where the points' differences cancel to within [`OWN_SHARE`] of it on
/// average. The row's point is its points' centroid where they lie on one triangle, so U
/// changing linearly across the pixel (a light to one side) cancels over them; what is left
/// is U's curvature, which grows with a point's difference (a light close above the pixel
/// makes every point darker than the row). The render uses the larger of this and ε_row, the
/// accuracy the row refinement is asked for. At 128², 8 spp, 10k VPLs against brute force
/// (2026-12-25, one render each, seven scenes at the defaults and at α, ε_row of 0.006, 0.02;
/// 0.02, 0.03; 0.02, 0.1; 0.02, 0.3): relative MSE from 2.8 % lower (the thin wall at the
/// defaults) to 1.7 % higher (the thin wall at 0.02, 0.1), the corner light's 0.4–11 % lower,
/// with 15–83 % fewer points shaded with their own U (the Cornell box at 0.02, 0.1: 37,290 →
/// 11,020 of 121,219). A fixed 0.1 instead left the many small lights' defaults 17 % worse
/// (4.42e-7 → 5.15e-7); no bound on each point's difference, the corner light's 0.006, 0.02
/// rung 78 % worse (8.63e-5 → 1.53e-4: a pixel by the lamp, 95× the image's mean, whose
/// points' differences over the largest columns cancel and over the rest do not).
pub const CANCEL_WITHIN: f32 = 0.05;

/// How much of its row's radiance a point's own unshadowed values over the columns the row
/// does not see may sum to before the point is rendered as a row of its own ([`members`]).
pub const HIDDEN_SHARE: f32 = 0.02;

/// Columns below this share of a row's radiance keep the row's value for its points
/// ([`members`]).
pub const SMALL_SHARE: f32 = 1e-3;

/// The columns of row `i` with the largest unshadowed luminance (at most `count`, U > 0), the
/// largest first; ties by column: what [`RowBlock::largest`] finds for a block of rows, row by
/// row.
#[cfg(test)]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::methods::sampling_recovery::matrix::tests::NoTracer;
    use crate::rng::{Domain, Rng};

    /// A block's lit entries, sums and largest columns are those found row by row, for rows
    /// in and out of the blocks' first and last, with ties in U, where the slice is predicted
    /// (V̂ 1 or 0) and where it is recovered (V̂ fractional).
    #[test]
    fn a_block_of_rows_holds_what_each_row_gives_on_its_own() {
        let mut rng = Rng::new(3, Domain::Method, 0);
        let tracer = NoTracer;
        let (m, n) = (150, 37);
        let mut matrix = Reduced::blank(m, n, &tracer);
        let states = [Entry::Zero, Entry::Unknown, Entry::Visible, Entry::Blocked];
        for k in 0..m * n {
            let e = states[rng.below(4) as usize];
            // Eighths, so that rows hold equal U in several columns.
            let u = match e {
                Entry::Zero => 0.0,
                _ => (1 + rng.below(8)) as f32 / 8.0,
            };
            matrix.state[k] = e;
            matrix.u[k] = u;
            matrix.u_rgb[k] = Vec3::new(u, 0.5 * u, 2.0 * u);
        }
        let words = (m * n).div_ceil(64);
        let bits = (0..words)
            .map(|_| (rng.next_u32() as u64) << 32 | rng.next_u32() as u64)
            .collect();
        let guesses = Guesses::from_bits(bits);
        // A recovered slice: V̂ of an untraced entry its recovered value over U, in [0, 1].
        let recovered = Separated {
            low_rank: nalgebra::DMatrix::from_fn(m, n, |i, j| {
                matrix.u[matrix.at(i, j)] as f64 * ((i + 3 * j) % 5) as f64 / 4.0
            }),
            sparse: nalgebra::DMatrix::zeros(m, n),
            report: Default::default(),
        };
        let wanted = |i: usize| i % 5 != 3;
        let mut block = RowBlock::default();
        let mut checked = 0;
        for recovery in [None, Some(&recovered)] {
            for start in (0..m).step_by(64) {
                let rows = start..(start + 64).min(m);
                block.fill(&matrix, &guesses, recovery, rows.clone(), wanted);
                for i in rows.filter(|&i| wanted(i)) {
                    let (mut lit, mut own) = (Vec::new(), DVec3::ZERO);
                    for j in 0..n {
                        let k = matrix.at(i, j);
                        let v = visibility(&matrix, &guesses, recovery, k);
                        if v != 0.0 {
                            own += matrix.u_rgb[k].as_dvec3() * v;
                            lit.push((matrix.u[k] * v as f32, j as u32, v, matrix.u_rgb[k]));
                        }
                    }
                    assert!(!lit.is_empty());
                    assert_eq!(block.lit(i), &lit[..], "row {i}");
                    assert_eq!(block.own(i), own, "row {i}");
                    let largest = largest_columns(&matrix, i, PROBE_COLUMNS);
                    assert_eq!(largest.len(), PROBE_COLUMNS);
                    assert_eq!(block.largest(i), largest, "row {i}");
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 2 * (m - m / 5));
    }

    /// A merged row's points whose differences from the row over its largest columns cancel
    /// (the lights to one side, the points on both sides of the row's point) take the row's
    /// radiance where `cancel_within` allows each point's difference; they are shaded with
    /// their own U with `cancel_within` 0 (each point on its own, as before), with the points
    /// all on one side, and with them farther out than `cancel_within` allows.
    #[test]
    fn a_rows_points_take_its_radiance_where_their_differences_cancel() {
        use crate::gather::GatherPoint;
        use crate::scene::Material;
        use crate::vpl::Vpl;
        let tracer = NoTracer;
        let material = Material::diffuse("grey", Vec3::splat(0.5));
        let point = |x: f32, z: f32| GatherPoint {
            position: Vec3::new(x, 0.0, z),
            normal: Vec3::Y,
            wo: Vec3::Y,
            material: 0,
            prim: 0,
            pixel: 0,
            weight: 0.125,
            offset: 1e-4,
        };
        // Point lights 1 above the floor and 2 to the side: along x, U changes by about 1.2 %
        // per 0.01, and curves little.
        let n = 4;
        let mut matrix = Reduced::blank(1, n, &tracer);
        matrix.points = vec![point(0.0, 0.0)];
        matrix.columns = (0..n)
            .map(|k| Vpl {
                position: Vec3::new(2.0, 1.0, 0.1 * k as f32),
                normal: Vec3::ZERO,
                intensity: Vec3::ONE,
                kind: VplKind::Omni,
                offset: 0.0,
            })
            .collect();
        let d_min2 = 1e-4;
        let row = ShadingPoint::new(&matrix.points[0], &material);
        let mut lit: Vec<Lit> = Vec::new();
        let mut own = DVec3::ZERO;
        for j in 0..n {
            let u = row.unshadowed(&matrix.columns[j], d_min2);
            matrix.state[j] = Entry::Visible;
            matrix.u[j] = luminance(u);
            matrix.u_rgb[j] = u;
            own += u.as_dvec3();
            lit.push((luminance(u), j as u32, 1.0, u));
        }
        let radiance = own.as_vec3();
        let shade = |xs: &[f32], cancel_within: f32| {
            let points: Vec<ShadingPoint> = xs
                .iter()
                .flat_map(|&x| [point(x, -0.01), point(x, 0.01)])
                .map(|gp| ShadingPoint::new(&gp, &material))
                .collect();
            let mut out = Vec::new();
            let mut lit = lit.clone();
            members(
                &matrix,
                0,
                &mut lit,
                own,
                radiance,
                &points,
                d_min2,
                cancel_within,
                &mut out,
            );
            assert_eq!(out.len(), points.len());
            // A point shaded on its own has its own sum over the columns.
            for (p, m) in points.iter().zip(&out) {
                if let Member::Own(v) = *m {
                    let sum: Vec3 = matrix.columns.iter().map(|c| p.unshadowed(c, d_min2)).sum();
                    assert!((v - sum).abs().max_element() <= 1e-5 * sum.max_element());
                }
            }
            out
        };
        let all = |out: &[Member], f: fn(&Member) -> bool| out.iter().all(f);
        let row_radiance = |m: &Member| *m == Member::Row;
        let on_its_own = |m: &Member| matches!(m, Member::Own(_));
        // Each point about 3.6 % off the row, half of them either way.
        assert!(all(&shade(&[-0.03, 0.03], CANCEL_WITHIN), row_radiance));
        assert!(all(&shade(&[-0.03, 0.03], 0.0), on_its_own));
        assert!(all(&shade(&[0.03, 0.03], CANCEL_WITHIN), on_its_own));
        // About 7 % off: beyond 0.05, within 0.1.
        assert!(all(&shade(&[-0.06, 0.06], CANCEL_WITHIN), on_its_own));
        assert!(all(&shade(&[-0.06, 0.06], 0.1), row_radiance));
        // Within OWN_SHARE each point takes the row's radiance on its own.
        assert!(all(&shade(&[0.01, 0.01], 0.0), row_radiance));
    }
}
