//! Step 5, visibility prediction: every untraced entry gets a visibility guessed from traced
//! neighbours in both directions of the matrix (methods.md §2.5).
//!
//! [choice] A weighted vote. Along the column: the traced ones among the row's `NEIGHBOURS`
//! nearest rows in 6-D (position, scaled normal) vote with weight 1 / (d + h), d their distance
//! and h the slice's typical row spacing; when none of them is traced, the nearest traced rows
//! in kd order stand in. Across the row: the traced entries of the columns in N(j) vote
//! equally. The two directions' averages are blended 2 : 1 (rows are the same light seen from a
//! nearby point, columns a similar light), and a vote ≥ ½ predicts visible.
//!
//! [choice] The shadow-boundary corrector ([`correct`], on unless `--no-boundary-tracing`):
//! an entry whose vote is strictly between 0 and 1 (its traced neighbours disagree) or that has
//! no traced neighbour is traced, not guessed; a row whose traced entries are mispredicted
//! from their neighbours (leave-one-out) by more than `row_error_threshold` of their U is
//! traced whole. Without it an entry with no traced neighbour is predicted visible, which lit
//! contact shadows and the ceiling behind lamps up to 40× brute force (issue 11).

use nalgebra::DMatrix;

use super::matrix::{Entry, LOW, Reduced, gather_bits, unknown_bits};
use super::slicing::{RowKey, coord};

/// Nearest rows kept per row.
pub const NEIGHBOURS: usize = 24;

/// Each row's nearest rows in the slice, nearest first, with their vote weights.
pub struct RowNeighbours {
    /// Per row, its neighbours and their weights 1 / (d + h): `per_row` of them each, row
    /// after row.
    lists: Vec<(u32, f32)>,
    per_row: usize,
    spacing: f32,
    /// For each row r, the rows that have r among their neighbours, as a bit mask over the
    /// rows stored from its first non-zero word: `masks[mask_at[r]..mask_at[r + 1]]` are
    /// words `mask_first[r]..` of the mask. Rows are in kd order, so these rows are mostly
    /// near r and the mask is a few words.
    mask_first: Vec<u32>,
    mask_at: Vec<u32>,
    masks: Vec<u64>,
}

impl RowNeighbours {
    /// The neighbour lists of `keys`.
    pub fn new(keys: &[RowKey]) -> Self {
        let (mut lists, per_row) = nearest_rows(keys, NEIGHBOURS);
        let mut nearest: Vec<f32> = lists.iter().step_by(per_row.max(1)).map(|e| e.1).collect();
        nearest.sort_by(f32::total_cmp);
        let spacing = nearest
            .get(nearest.len() / 2)
            .copied()
            .unwrap_or(0.0)
            .max(1e-12);
        for (_, d) in lists.iter_mut() {
            *d = 1.0 / (*d + spacing);
        }
        // The rows that have each row among their neighbours, in increasing order, row after
        // row: `reverse[reverse_at[r]..reverse_at[r + 1]]` (one allocation, not one per row).
        let (reverse_at, mut reverse) = bucket(lists.len(), keys.len(), |k| lists[k].0 as usize);
        for k in &mut reverse {
            *k /= per_row.max(1) as u32;
        }
        let (mut mask_first, mut mask_at, mut masks) = (Vec::new(), vec![0u32], Vec::new());
        for rows in reverse_at
            .windows(2)
            .map(|w| &reverse[w[0] as usize..w[1] as usize])
        {
            let first = rows.iter().map(|&i| i as usize / 64).min().unwrap_or(0);
            let last = rows.iter().map(|&i| i as usize / 64).max().unwrap_or(0);
            let at = masks.len();
            masks.resize(at + last + 1 - first, 0u64);
            for &i in rows {
                masks[at + i as usize / 64 - first] |= 1 << (i % 64);
            }
            mask_first.push(first as u32);
            mask_at.push(masks.len() as u32);
        }
        Self {
            lists,
            per_row,
            spacing,
            mask_first,
            mask_at,
            masks,
        }
    }

    /// Row i's neighbours, nearest first, with their weights.
    pub(super) fn of(&self, i: usize) -> &[(u32, f32)] {
        &self.lists[i * self.per_row..(i + 1) * self.per_row]
    }

    /// The mask of the rows that have row r among their neighbours: its first word's index
    /// and the words.
    fn reverse_mask(&self, r: usize) -> (usize, &[u64]) {
        let (a, b) = (self.mask_at[r] as usize, self.mask_at[r + 1] as usize);
        (self.mask_first[r] as usize, &self.masks[a..b])
    }
}

/// Items `0..count` grouped by `group` (each below `groups`), by a counting sort: `order`
/// holds group 0's items, then group 1's…, each group's in increasing order, and group g's are
/// `order[start[g]..start[g + 1]]`. Returns `(start, order)`.
fn bucket(count: usize, groups: usize, group: impl Fn(usize) -> usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; groups + 1];
    for i in 0..count {
        start[group(i) + 1] += 1;
    }
    for g in 0..groups {
        start[g + 1] += start[g];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; count];
    for i in 0..count {
        let at = &mut fill[group(i)];
        order[*at as usize] = i as u32;
        *at += 1;
    }
    (start, order)
}

/// A candidate as one integer, ordered by distance (as `f32::total_cmp` orders it), then
/// index: the distance's bits mapped to an order-keeping `u32` above the index.
fn near(d: f32, o: u32) -> u64 {
    let b = d.to_bits();
    let key = if b >> 31 == 0 { b | 1 << 31 } else { !b };
    (key as u64) << 32 | o as u64
}

/// The distance and the index of a candidate.
fn parts(x: u64) -> (f32, u32) {
    let key = (x >> 32) as u32;
    let b = if key >> 31 == 1 {
        key & !(1 << 31)
    } else {
        !key
    };
    (f32::from_bits(b), x as u32)
}

/// Each row's `k` nearest other rows, nearest first, with distances; ties go to the smaller
/// index, so the lists are those of comparing every pair. Every row has the same number of
/// them, min(k, rows − 1), returned with the lists laid row after row.
///
/// A grid over the two axes of the largest spread, about four rows per cell: each row's
/// candidates are taken ring by ring of cells around its own, until the distance from the
/// row to the rings not yet visited, on those two axes alone, exceeds the k-th nearest found
/// (a squared sum of non-negative terms is at least each term, in floating point too; the
/// distance to a ring is taken short by a margin far above the rounding of the cell
/// assignment, so nothing nearer is left). The candidates are gathered, not kept sorted: after
/// each ring the k nearest are selected from them (the rest can no longer be among the k),
/// and sorted once at the end; a candidate or a cell farther than the k-th nearest so far is
/// skipped. Inserting every closer candidate into a sorted list instead (62 insertions per
/// row) left the neighbour lists 11 % of the samples of a render of the Cornell box at 128²,
/// 4 spp, α 0.01, ε_row 0.3; this way, 7.4 %.
fn nearest_rows(keys: &[RowKey], k: usize) -> (Vec<(u32, f32)>, usize) {
    let m = keys.len();
    let range = |d: usize| {
        keys.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), key| {
                let x = coord(key, d);
                (lo.min(x), hi.max(x))
            })
    };
    let ranges: Vec<(f32, f32)> = (0..6).map(range).collect();
    let spread = |d: usize| (ranges[d].1 - ranges[d].0).max(0.0);
    let mut axes: Vec<usize> = (0..6).collect();
    axes.sort_by(|&a, &b| spread(b).total_cmp(&spread(a)).then(a.cmp(&b)));
    let (a0, a1) = (axes[0], axes[1]);
    let (s0, s1) = (spread(a0), spread(a1));
    // About four rows per cell, the cells about square.
    let cells = (m / 4).max(1) as f64;
    let g0 = if s1 > 0.0 {
        (cells * s0 as f64 / s1 as f64).sqrt().ceil()
    } else if s0 > 0.0 {
        cells
    } else {
        1.0 // every row at one point of the grid's axes: one cell
    }
    .clamp(1.0, m.max(1) as f64) as usize;
    let g1 = if s1 > 0.0 {
        (cells / g0 as f64).ceil().clamp(1.0, m.max(1) as f64) as usize
    } else {
        1
    };
    let (c0, c1) = (s0 / g0 as f32, s1 / g1 as f32);
    let (lo0, lo1) = (ranges[a0].0, ranges[a1].0);
    let margin = 1e-5 * (s0 + s1) + f32::MIN_POSITIVE;
    let cell_of = |v: f32, lo: f32, c: f32, g: usize| -> usize {
        if c > 0.0 {
            (((v - lo) / c) as usize).min(g - 1)
        } else {
            0
        }
    };
    let cell = |key: &RowKey| {
        (
            cell_of(coord(key, a0), lo0, c0, g0),
            cell_of(coord(key, a1), lo1, c1, g1),
        )
    };
    // Rows by cell.
    let home: Vec<(usize, usize)> = keys.iter().map(cell).collect();
    let (start, order) = bucket(m, g0 * g1, |i| home[i].1 * g0 + home[i].0);
    // The rows and their keys in cell order: a cell's candidates are read in one run.
    let rows: Vec<(u32, RowKey)> = order.iter().map(|&i| (i, keys[i as usize])).collect();
    let k = k.min(m.saturating_sub(1));
    let mut lists = Vec::with_capacity(m * k);
    if k == 0 {
        return (lists, 0);
    }
    // The least distance, on one of the grid's axes, from `v` to cell `g` of `n` along it (0
    // inside; the outer cells reach to infinity, as they hold what is clamped into them), less
    // the margin.
    let gap_to = |v: f32, lo: f32, c: f32, n: usize, g: usize| -> f32 {
        let below = if g == 0 {
            f32::NEG_INFINITY
        } else {
            lo + g as f32 * c
        };
        let above = if g + 1 >= n {
            f32::INFINITY
        } else {
            lo + (g + 1) as f32 * c
        };
        ((below - v).max(v - above) - margin).max(0.0)
    };
    // The candidates; once k are found, their k-th nearest (the farthest a candidate may be).
    let mut best: Vec<u64> = Vec::new();
    for (i, key) in keys.iter().enumerate() {
        best.clear();
        let mut worst = f32::INFINITY;
        let (cx, cy) = (home[i].0 as isize, home[i].1 as isize);
        let (x, y) = (coord(key, a0), coord(key, a1));
        for r in 0isize.. {
            if r > 0 {
                // The least distance, on the grid's axes, from the row to any cell outside
                // the rings visited; none where they cover the grid.
                let mut gap = f32::INFINITY;
                if cx - r + 1 > 0 {
                    gap = gap.min(x - (lo0 + (cx - r + 1) as f32 * c0));
                }
                if cx + r < g0 as isize {
                    gap = gap.min(lo0 + (cx + r) as f32 * c0 - x);
                }
                if cy - r + 1 > 0 {
                    gap = gap.min(y - (lo1 + (cy - r + 1) as f32 * c1));
                }
                if cy + r < g1 as isize {
                    gap = gap.min(lo1 + (cy + r) as f32 * c1 - y);
                }
                if gap == f32::INFINITY {
                    break;
                }
                let gap = (gap - margin).max(0.0);
                // The k nearest of the rings visited, the k-th last.
                if best.len() >= k {
                    best.select_nth_unstable(k - 1);
                    best.truncate(k);
                    worst = parts(best[k - 1]).0;
                    if gap * gap > worst {
                        break;
                    }
                }
            }
            let mut visit = |gx: isize, gy: isize| {
                let (gx, gy) = (gx as usize, gy as usize);
                // A cell farther on either axis than the k-th nearest holds none nearer.
                let gap = gap_to(x, lo0, c0, g0, gx).max(gap_to(y, lo1, c1, g1, gy));
                if gap * gap > worst {
                    return;
                }
                let c = gy * g0 + gx;
                for &(o, other) in &rows[start[c] as usize..start[c + 1] as usize] {
                    let d = key.distance2(&other);
                    if d > worst || o as usize == i {
                        continue;
                    }
                    best.push(near(d, o));
                }
            };
            for gy in (cy - r).max(0)..=(cy + r).min(g1 as isize - 1) {
                // The ring's cells on this line: all of it on its first and last line, else
                // its two ends.
                if gy == cy - r || gy == cy + r {
                    for gx in (cx - r).max(0)..=(cx + r).min(g0 as isize - 1) {
                        visit(gx, gy);
                    }
                } else {
                    for gx in [cx - r, cx + r] {
                        if (0..g0 as isize).contains(&gx) {
                            visit(gx, gy);
                        }
                    }
                }
            }
        }
        if best.len() > k {
            best.select_nth_unstable(k - 1);
            best.truncate(k);
        }
        best.sort_unstable();
        debug_assert_eq!(best.len(), k);
        lists.extend(best.iter().map(|&x| {
            let (d, r) = parts(x);
            (r, d.sqrt())
        }));
    }
    (lists, k)
}

/// Which entries of a matrix are traced, and which of those are visible, as bit sets by
/// column (bit i of column j) and by row (bit j of row i).
struct TracedBits {
    /// Words per column.
    col_words: usize,
    /// Words per row.
    row_words: usize,
    col_sampled: Vec<u64>,
    col_visible: Vec<u64>,
    row_sampled: Vec<u64>,
    row_visible: Vec<u64>,
}

impl TracedBits {
    fn new(matrix: &Reduced) -> Self {
        let (m, n) = (matrix.m, matrix.n);
        let (col_words, row_words) = (m.div_ceil(64), n.div_ceil(64));
        let mut b = Self {
            col_words,
            row_words,
            col_sampled: vec![0; n * col_words],
            col_visible: vec![0; n * col_words],
            row_sampled: vec![0; m * row_words],
            row_visible: vec![0; m * row_words],
        };
        for j in 0..n {
            let column = matrix.column_states(j);
            for (w, chunk) in column.chunks(64).enumerate() {
                let (sampled, visible) = traced_bits(chunk);
                b.col_sampled[j * col_words + w] = sampled;
                b.col_visible[j * col_words + w] = visible;
                // The row bits of the traced entries only.
                let (jw, jb) = (j / 64, 1u64 << (j % 64));
                let mut left = sampled;
                while left != 0 {
                    let i = w * 64 + left.trailing_zeros() as usize;
                    left &= left - 1;
                    b.row_sampled[i * row_words + jw] |= jb;
                    if visible >> (i % 64) & 1 == 1 {
                        b.row_visible[i * row_words + jw] |= jb;
                    }
                }
            }
        }
        b
    }
}

/// Bit k of the first word: entry k is traced; of the second: it is traced visible (up to 64
/// entries).
fn traced_bits(entries: &[Entry]) -> (u64, u64) {
    let [sampled, visible] = gather_bits(entries, |x| {
        let traced = (x >> 1) & LOW;
        [traced, traced & !x]
    });
    (sampled, visible)
}

/// Bit k: entry k has U > 0 (up to 64 entries).
fn nonzero_bits(entries: &[Entry]) -> u64 {
    // Zero is 0b00; Unknown, Visible and Blocked have a bit set.
    gather_bits(entries, |x| [(x | x >> 1) & LOW])[0]
}

impl TracedBits {
    /// Record entry (i, j) as traced, visible or not.
    fn set(&mut self, i: usize, j: usize, visible: bool) {
        let (w, bit) = (j * self.col_words + i / 64, 1u64 << (i % 64));
        self.col_sampled[w] |= bit;
        if visible {
            self.col_visible[w] |= bit;
        }
        let (w, bit) = (i * self.row_words + j / 64, 1u64 << (j % 64));
        self.row_sampled[w] |= bit;
        if visible {
            self.row_visible[w] |= bit;
        }
    }

    /// Whether entry (r, j) is traced, and whether traced visible.
    #[inline]
    fn at(&self, r: usize, j: usize) -> (bool, bool) {
        let (w, bit) = (j * self.col_words + r / 64, 1u64 << (r % 64));
        (
            self.col_sampled[w] & bit != 0,
            self.col_visible[w] & bit != 0,
        )
    }

    /// The traced rows of column `j` nearest to row `i` in kd order: the two before it and
    /// the two from it on (row `i` itself dropped), ascending — the rows the prediction falls
    /// back on when none of the row's neighbours is traced.
    fn nearest_traced(&self, j: usize, i: usize) -> impl Iterator<Item = u32> {
        let col = &self.col_sampled[j * self.col_words..(j + 1) * self.col_words];
        // Two before i, nearest first: the highest set bits below it.
        let mut before = [u32::MAX; 2];
        let (mut found, mut w) = (0, i / 64);
        let mut word = match i % 64 {
            0 => 0,
            b => col[w] & (u64::MAX >> (64 - b)),
        };
        loop {
            while word != 0 && found < 2 {
                let b = 63 - word.leading_zeros();
                before[1 - found] = (w * 64) as u32 + b;
                found += 1;
                word &= !(1u64 << b);
            }
            if found == 2 || w == 0 {
                break;
            }
            w -= 1;
            word = col[w];
        }
        // Up to two from i on: the lowest set bits at or above it.
        let mut after = [u32::MAX; 2];
        let (mut found, mut w) = (0, i / 64);
        let mut word = col[w] & (u64::MAX << (i % 64));
        loop {
            while word != 0 && found < 2 {
                after[found] = (w * 64) as u32 + word.trailing_zeros();
                found += 1;
                word &= word - 1;
            }
            w += 1;
            if found == 2 || w >= col.len() {
                break;
            }
            word = col[w];
        }
        before
            .into_iter()
            .chain(after)
            .filter(move |&r| r != u32::MAX && r as usize != i)
    }
}

/// Predicts entries from what is traced.
pub struct Predictor<'a> {
    keys: &'a [RowKey],
    neighbours: &'a RowNeighbours,
    /// N(j) of each column (the tests' plain scans read it; the votes read `across`).
    #[cfg(test)]
    nearby: &'a [(u32, u32)],
    /// The traced entries as bit sets.
    bits: TracedBits,
    /// Per column j, the words of a row's bits that hold N(j) but j, with their masks:
    /// `across[across_at[j]..across_at[j + 1]]`.
    across: Vec<(u32, u64)>,
    across_at: Vec<u32>,
}

impl<'a> Predictor<'a> {
    /// A predictor over the current traces of `matrix`.
    pub fn new(
        matrix: &Reduced,
        keys: &'a [RowKey],
        neighbours: &'a RowNeighbours,
        nearby: &'a [(u32, u32)],
    ) -> Self {
        let (mut across, mut across_at) = (Vec::new(), vec![0u32]);
        for (j, &(lo, hi)) in nearby.iter().enumerate() {
            let (lo, hi) = (lo as usize, hi as usize);
            for w in lo / 64..=hi / 64 {
                let from = lo.max(w * 64) - w * 64;
                let to = hi.min(w * 64 + 63) - w * 64;
                let mut mk = (u64::MAX >> (63 - to)) & (u64::MAX << from);
                if j / 64 == w {
                    mk &= !(1 << (j % 64));
                }
                across.push((w as u32, mk));
            }
            across_at.push(across.len() as u32);
        }
        Self {
            keys,
            neighbours,
            #[cfg(test)]
            nearby,
            bits: TracedBits::new(matrix),
            across,
            across_at,
        }
    }

    /// Take in the traces of `entries`, just traced in `matrix`: the predictor is then the one
    /// [`Predictor::new`] would make from `matrix` now, if every entry traced since it was
    /// made is among those taken in.
    pub fn traced(&mut self, matrix: &Reduced, entries: &[(u32, u32)]) {
        for &(i, j) in entries {
            let (i, j) = (i as usize, j as usize);
            let state = matrix.state[matrix.at(i, j)];
            debug_assert!(state.is_sampled(), "({i}, {j}) is not traced");
            self.bits.set(i, j, state == Entry::Visible);
        }
    }

    /// The vote for the visibility of entry (i, j), in [0, 1]; 1 without traced neighbours.
    pub fn vote(&self, i: usize, j: usize) -> f32 {
        self.vote_of(i, j).unwrap_or(1.0)
    }

    /// The vote for the visibility of entry (i, j), in [0, 1], or `None` when no neighbour in
    /// either direction is traced: from the traces the predictor was made with (its bits).
    pub fn vote_of(&self, i: usize, j: usize) -> Option<f32> {
        let (b, h) = (&self.bits, self.neighbours.spacing);
        // Along the column: traced rows among the nearest.
        let (mut sum, mut weight) = (0.0f32, 0.0f32);
        for &(r, w) in self.neighbours.of(i) {
            let (traced, visible) = b.at(r as usize, j);
            if traced {
                weight += w;
                if visible {
                    sum += w;
                }
            }
        }
        if weight == 0.0 {
            // None near: the nearest traced rows in kd order, two on each side.
            for r in b.nearest_traced(j, i) {
                let w = 1.0 / (self.keys[i].distance2(&self.keys[r as usize]).sqrt() + h);
                weight += w;
                if b.at(r as usize, j).1 {
                    sum += w;
                }
            }
        }
        let row_vote = (weight > 0.0).then(|| sum / weight);
        // Across the row: the traced entries of N(j), counted on the row's bits.
        let row = i * b.row_words;
        let (mut seen, mut lit) = (0u32, 0u32);
        let (a, z) = (self.across_at[j] as usize, self.across_at[j + 1] as usize);
        for &(w, mk) in &self.across[a..z] {
            seen += (b.row_sampled[row + w as usize] & mk).count_ones();
            lit += (b.row_visible[row + w as usize] & mk).count_ones();
        }
        combine(row_vote, (seen > 0).then(|| lit as f32 / seen as f32))
    }
}

/// An entry's vote from those of its neighbouring rows (`row_vote`) and of its neighbouring
/// columns N(j) (`col_vote`), weighted 2 : 1 where both exist.
fn combine(row_vote: Option<f32>, col_vote: Option<f32>) -> Option<f32> {
    match (row_vote, col_vote) {
        (Some(r), Some(c)) => Some((2.0 * r + c) / 3.0),
        (Some(r), None) => Some(r),
        (None, Some(c)) => Some(c),
        (None, None) => None,
    }
}

/// What the traced entries of one column say to each row through its neighbours: bit i of
/// `visible` (`blocked`) is set when one of row i's neighbours is traced visible (blocked) in
/// the column.
#[derive(Default)]
pub struct ColumnSeen {
    visible: Vec<u64>,
    blocked: Vec<u64>,
}

impl Predictor<'_> {
    /// Column j's [`ColumnSeen`], into `out`: each traced row of the column marks the rows
    /// that have it as a neighbour, a few words each.
    pub fn column(&self, j: usize, out: &mut ColumnSeen) {
        let b = &self.bits;
        let words = b.col_words;
        out.visible.clear();
        out.visible.resize(words, 0);
        out.blocked.clear();
        out.blocked.resize(words, 0);
        let (sampled, visible) = (
            &b.col_sampled[j * words..(j + 1) * words],
            &b.col_visible[j * words..(j + 1) * words],
        );
        for w in 0..words {
            let mut left = sampled[w];
            while left != 0 {
                let bit = left.trailing_zeros();
                left &= left - 1;
                let r = w * 64 + bit as usize;
                let to = if visible[w] >> bit & 1 == 1 {
                    &mut out.visible
                } else {
                    &mut out.blocked
                };
                let (first, mask) = self.neighbours.reverse_mask(r);
                for (k, &mk) in mask.iter().enumerate() {
                    to[first + k] |= mk;
                }
            }
        }
    }

    /// Where the traced neighbours of column j's entries — those [`Predictor::vote_of`]
    /// counts, in both directions — all agree, for every row at once, into `out`
    /// ([`ColumnAgreement`]; unspecified for entries with U = 0: nothing asks), `states`
    /// being column j's states; `column` is scratch for its [`ColumnSeen`]. Exactly the
    /// entries whose vote is 1 or 0: the corrector needs no more (an entry it does not trace
    /// has a vote of 0 or 1). Word by word: the rows' neighbours along the column
    /// ([`Predictor::column`]), the nearest traced rows in kd order for a row none of whose
    /// neighbours is traced, and the columns of N(j) but j, whole column words at a time.
    pub fn agreement(
        &self,
        j: usize,
        states: &[Entry],
        column: &mut ColumnSeen,
        out: &mut ColumnAgreement,
    ) {
        let b = &self.bits;
        let words = b.col_words;
        self.column(j, column);
        out.visible.clear();
        out.visible.extend_from_slice(&column.visible);
        out.blocked.clear();
        out.blocked.extend_from_slice(&column.blocked);
        // Along the column, for the rows with no traced neighbour: the nearest traced rows
        // (not for entries with U = 0, whose rows are often dark over long runs).
        for (w, chunk) in states.chunks(64).enumerate() {
            let mut none = !(column.visible[w] | column.blocked[w]) & nonzero_bits(chunk);
            while none != 0 {
                let bit = none.trailing_zeros();
                none &= none - 1;
                for r in b.nearest_traced(j, w * 64 + bit as usize) {
                    let to = match b.at(r as usize, j).1 {
                        true => &mut out.visible,
                        false => &mut out.blocked,
                    };
                    to[w] |= 1 << bit;
                }
            }
        }
        // Across the row: the columns of N(j) but j.
        let (a, z) = (self.across_at[j] as usize, self.across_at[j + 1] as usize);
        for &(w, mk) in &self.across[a..z] {
            let mut left = mk;
            while left != 0 {
                let k = w as usize * 64 + left.trailing_zeros() as usize;
                left &= left - 1;
                let sampled = &b.col_sampled[k * words..(k + 1) * words];
                let visible = &b.col_visible[k * words..(k + 1) * words];
                for x in 0..words {
                    out.visible[x] |= visible[x];
                    out.blocked[x] |= sampled[x] & !visible[x];
                }
            }
        }
        // Unanimous only.
        for (v, b) in out.visible.iter_mut().zip(out.blocked.iter_mut()) {
            (*v, *b) = (*v & !*b, *b & !*v);
        }
    }
}

/// Where the traced neighbours of one column's entries all agree ([`Predictor::agreement`]):
/// bit i of `visible` (`blocked`) is set where every traced neighbour of row i's entry is
/// visible (blocked); neither where they disagree or there are none.
#[derive(Default)]
pub struct ColumnAgreement {
    visible: Vec<u64>,
    blocked: Vec<u64>,
}

impl ColumnAgreement {
    /// Row i's agreement: `Some(true)` all visible, `Some(false)` all blocked, `None` when
    /// its traced neighbours disagree or there are none.
    #[inline]
    pub fn of(&self, i: usize) -> Option<bool> {
        let (w, bit) = (i / 64, i % 64);
        if self.visible[w] >> bit & 1 == 1 {
            Some(true)
        } else if self.blocked[w] >> bit & 1 == 1 {
            Some(false)
        } else {
            None
        }
    }
}

/// What becomes of an untraced entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Predicted visible.
    Visible,
    /// Predicted blocked.
    Blocked,
    /// Traced: its traced neighbours disagree (or there are none), so a vote would be a guess.
    Trace,
}

/// The one rule from a vote (`None`: no traced neighbour) to a decision. With `boundary` (the
/// shadow-boundary corrector), an entry is traced unless every traced neighbour agrees.
pub fn decide(vote: Option<f32>, boundary: bool) -> Decision {
    match vote {
        Some(v) if !boundary || v <= 0.0 || v >= 1.0 => {
            if v >= 0.5 {
                Decision::Visible
            } else {
                Decision::Blocked
            }
        }
        None if !boundary => Decision::Visible,
        _ => Decision::Trace,
    }
}

/// The rows whose traced entries the neighbours mispredict (they agree on the other state)
/// by more than `row_threshold` of the rows' traced U: the corrector traces them whole. The
/// traced entries are read from `bits` (which must hold every trace of `matrix`), the
/// mispredicted ones as one word per 64 rows of a column.
fn unlike_rows(
    matrix: &Reduced,
    bits: &TracedBits,
    agreements: &[ColumnAgreement],
    row_threshold: f64,
) -> Vec<bool> {
    let m = matrix.m;
    let (mut bad, mut all) = (vec![0.0f64; m], vec![0.0f64; m]);
    for (j, agree) in agreements.iter().enumerate() {
        let at = j * bits.col_words;
        let words = bits.col_sampled[at..][..bits.col_words]
            .iter()
            .zip(&bits.col_visible[at..][..bits.col_words]);
        for (w, (&traced, &visible)) in words.enumerate() {
            let (v, x) = (agree.visible[w], agree.blocked[w]);
            let wrong = (v & !visible) | (!v & x & visible);
            let mut left = traced;
            while left != 0 {
                let bit = left.trailing_zeros() as usize;
                left &= left - 1;
                let i = w * 64 + bit;
                let u = matrix.u[matrix.at(i, j)] as f64;
                if wrong >> bit & 1 == 1 {
                    bad[i] += u;
                }
                all[i] += u;
            }
        }
    }
    (0..m).map(|i| bad[i] > row_threshold * all[i]).collect()
}

/// Step 5, the corrector (unless `boundary` is off): first the rows unlike their neighbours —
/// those whose traced entries, each decided from the others (leave-one-out), are mispredicted
/// by more than `row_threshold` of their U — have every untraced entry traced; then every
/// untraced entry whose neighbours disagree is traced. Returns what each remaining entry's vote
/// decided, and the entries to trace (in column order), which the caller traces
/// ([`Reduced::trace`]): they are rays, timed with the sampling's, not per-entry work.
pub fn correct(
    matrix: &Reduced,
    predictor: &Predictor,
    boundary: bool,
    row_threshold: f64,
) -> (Votes, Vec<(u32, u32)>) {
    let (m, n) = (matrix.m, matrix.n);
    let mut votes = Votes {
        decided: vec![0; (m * n).div_ceil(64)],
        visible: vec![0; (m * n).div_ceil(64)],
    };
    let mut trace = Vec::new();
    if !boundary {
        // Every untraced entry takes its vote ([`decide`] without the corrector traces none).
        for j in 0..n {
            for i in 0..m {
                let k = matrix.at(i, j);
                if matrix.state[k] != Entry::Unknown {
                    continue;
                }
                let decision = decide(predictor.vote_of(i, j), false);
                debug_assert_ne!(decision, Decision::Trace);
                votes.decided[k / 64] |= 1 << (k % 64);
                if decision == Decision::Visible {
                    votes.visible[k / 64] |= 1 << (k % 64);
                }
            }
        }
        return (votes, trace);
    }
    // Each column's agreement, for both passes (nothing is traced until the end).
    let agreements = agreements(matrix, predictor);
    // The unlike rows as bit sets of 64 rows.
    let unlike: Vec<u64> = unlike_rows(matrix, &predictor.bits, &agreements, row_threshold)
        .chunks(64)
        .map(|rows| {
            rows.iter()
                .enumerate()
                .fold(0, |w, (b, &u)| w | (u64::from(u) << b))
        })
        .collect();
    // 64 rows of a column at a time: an unknown entry of an unlike row, or whose traced
    // neighbours are not unanimous ([`decide`] with the corrector), is traced; the others take
    // their neighbours' state.
    for (j, agree) in agreements.iter().enumerate() {
        for (w, rows) in matrix.column_states(j).chunks(64).enumerate() {
            let unknown = unknown_bits(rows);
            let (visible, blocked) = (agree.visible[w], agree.blocked[w]);
            let decided = unknown & !unlike[w] & (visible | blocked);
            let k = matrix.at(w * 64, j);
            or_at(&mut votes.decided, k, decided);
            or_at(&mut votes.visible, k, decided & visible);
            let mut traced = unknown & !decided;
            while traced != 0 {
                trace.push(((w * 64) as u32 + traced.trailing_zeros(), j as u32));
                traced &= traced - 1;
            }
        }
    }
    (votes, trace)
}

/// What the corrector's votes decided, as bit sets over the entries (bit k of entry k): which
/// untraced entries were decided, and which of those are predicted visible (vote ≥ ½).
pub struct Votes {
    decided: Vec<u64>,
    visible: Vec<u64>,
}

/// Every column's agreement ([`Predictor::agreement`]).
fn agreements(matrix: &Reduced, predictor: &Predictor) -> Vec<ColumnAgreement> {
    let mut column = ColumnSeen::default();
    (0..matrix.n)
        .map(|j| {
            let mut agree = ColumnAgreement::default();
            predictor.agreement(j, matrix.column_states(j), &mut column, &mut agree);
            agree
        })
        .collect()
}

/// Set in the bit set `words` the bits of `word` from bit `k` on (bit b of `word` as bit k + b;
/// bits past the set's end must be clear).
#[inline]
fn or_at(words: &mut [u64], k: usize, word: u64) {
    let (q, r) = (k / 64, k % 64);
    words[q] |= word << r;
    if r != 0 && word >> (64 - r) != 0 {
        words[q + 1] |= word >> (64 - r);
    }
}

/// Bit `k` of the bit set `words`.
#[inline]
fn bit(words: &[u64], k: usize) -> bool {
    words[k / 64] >> (k % 64) & 1 == 1
}

/// The predicted visibility of every untraced entry, as a bit set over the entries (bit k of
/// entry k set where predicted visible); what the shading reads of an untraced entry when
/// the slice is not recovered, its V̂ being exactly 1 or 0.
pub struct Guesses(Vec<u64>);

impl Guesses {
    /// The predictions `bits` (bit k of word k / 64 for entry k): for tests of what is done
    /// with them.
    #[cfg(test)]
    pub(super) fn from_bits(bits: Vec<u64>) -> Self {
        Self(bits)
    }

    /// The predictions of entries `k..k + 64` as bit i of the word for entry `k + i` (0 past
    /// the last entry).
    #[inline]
    pub fn visible_from(&self, k: usize) -> u64 {
        let (w, s) = (k / 64, k % 64);
        let low = self.0.get(w).map_or(0, |&x| x >> s);
        let high = match s {
            0 => 0,
            s => self.0.get(w + 1).map_or(0, |&x| x << (64 - s)),
        };
        low | high
    }

    /// Whether the untraced entry `k` is predicted visible.
    #[inline]
    pub fn visible(&self, k: usize) -> bool {
        bit(&self.0, k)
    }
}

/// Step 5's output: the prediction of the untraced entries and, for a slice to be separated,
/// the matrices the separation works on.
pub struct Filled {
    /// The untraced entries' predictions.
    pub guesses: Guesses,
    /// D: traced entries exact, untraced ones `U_ij` where predicted visible, else 0; 0 × 0
    /// unless asked for.
    pub d: DMatrix<f64>,
    /// Q: ±1/U_ij on untraced entries predicted visible / blocked (0 where U ≈ 0 and on
    /// traced entries), the weights of the separation's sphere constraint (methods.md §2.7);
    /// 0 × 0 unless asked for.
    pub q: DMatrix<f64>,
    /// Which entries are traced (exact); empty unless asked for.
    pub traced: Vec<bool>,
}

/// Predict every untraced entry of `matrix`: from its vote in `votes` (from [`correct`]), or by
/// `vote` (i, j) ≥ ½ where none decided it (entries held out after the votes, which only a
/// slice to be separated has); and with `separation`, fill D, Q and the traced entries (the
/// separation's inputs, three m × n arrays that nothing else reads).
pub fn fill(
    matrix: &Reduced,
    vote: impl Fn(usize, usize) -> f32,
    votes: Votes,
    separation: bool,
) -> Filled {
    let (m, n) = (matrix.m, matrix.n);
    let Votes {
        decided,
        visible: mut guessed,
    } = votes;
    if !separation {
        debug_assert!(
            (0..m * n).all(|k| matrix.state[k] != Entry::Unknown || bit(&decided, k)),
            "an untraced entry without a vote, and no separation"
        );
        return Filled {
            guesses: Guesses(guessed),
            d: DMatrix::zeros(0, 0),
            q: DMatrix::zeros(0, 0),
            traced: Vec::new(),
        };
    }
    let mut d = DMatrix::<f64>::zeros(m, n);
    let mut q = DMatrix::<f64>::zeros(m, n);
    let mut traced = vec![false; m * n];
    let u_max = matrix.u.iter().copied().fold(0.0f32, f32::max) as f64;
    for j in 0..n {
        for i in 0..m {
            let k = matrix.at(i, j);
            let u = matrix.u[k] as f64;
            match matrix.state[k] {
                Entry::Zero => {}
                Entry::Visible => {
                    d[k] = u;
                    traced[k] = true;
                }
                Entry::Blocked => traced[k] = true,
                Entry::Unknown => {
                    let visible = if bit(&decided, k) {
                        bit(&guessed, k)
                    } else {
                        let v = vote(i, j) >= 0.5;
                        guessed[k / 64] |= (v as u64) << (k % 64);
                        v
                    };
                    d[k] = if visible { u } else { 0.0 };
                    if u > 1e-6 * u_max {
                        q[k] = if visible { 1.0 / u } else { -1.0 / u };
                    }
                }
            }
        }
    }
    Filled {
        guesses: Guesses(guessed),
        d,
        q,
        traced,
    }
}

#[cfg(test)]
mod tests {
    use super::super::matrix::tests::NoTracer;
    use super::*;
    use crate::rng::{Domain, Rng};
    use glam::Vec3;

    /// `m` rows' keys along a thin strip, in order, like a slice's rows in kd order.
    fn keys_along_a_strip(m: usize, rng: &mut Rng) -> Vec<RowKey> {
        (0..m)
            .map(|i| RowKey {
                p: Vec3::new(i as f32 * 0.01, rng.next_f32() * 0.05, 0.0),
                sn: Vec3::ZERO,
            })
            .collect()
    }

    impl Predictor<'_> {
        /// [`Predictor::vote_of`] written as a plain scan of the matrix's states, weights
        /// from the distances of the rows' keys: the reference its bit counts and its stored
        /// weights are checked against.
        fn vote_by_scan(&self, matrix: &Reduced, i: usize, j: usize) -> Option<f32> {
            let h = self.neighbours.spacing;
            let (mut sum, mut weight) = (0.0f32, 0.0f32);
            for &(r, _) in self.neighbours.of(i) {
                let e = matrix.state[matrix.at(r as usize, j)];
                if e.is_sampled() {
                    let d = self.keys[i].distance2(&self.keys[r as usize]).sqrt();
                    let w = 1.0 / (d + h);
                    weight += w;
                    if e == Entry::Visible {
                        sum += w;
                    }
                }
            }
            if weight == 0.0 {
                // The column's traced rows: the two before i and the two from i on, in kd
                // order, i itself dropped.
                let rows: Vec<usize> = (0..matrix.m)
                    .filter(|&r| matrix.state[matrix.at(r, j)].is_sampled())
                    .collect();
                let at = rows.partition_point(|&r| r < i);
                let window = &rows[at.saturating_sub(2)..(at + 2).min(rows.len())];
                for &r in window.iter().filter(|&&r| r != i) {
                    let d = self.keys[i].distance2(&self.keys[r]).sqrt();
                    weight += 1.0 / (d + h);
                    if matrix.state[matrix.at(r, j)] == Entry::Visible {
                        sum += 1.0 / (d + h);
                    }
                }
            }
            let row_vote = (weight > 0.0).then(|| sum / weight);
            let (lo, hi) = self.nearby[j];
            let (mut seen, mut lit) = (0u32, 0u32);
            for k in (lo as usize..=hi as usize).filter(|&k| k != j) {
                let e = matrix.state[matrix.at(i, k)];
                seen += e.is_sampled() as u32;
                lit += (e == Entry::Visible) as u32;
            }
            combine(row_vote, (seen > 0).then(|| lit as f32 / seen as f32))
        }

        /// [`Predictor::agreement`] written as the plain scan of [`Predictor::vote_of`]'s
        /// neighbours: the reference the bit sets are checked against.
        fn agree_by_scan(&self, matrix: &Reduced, i: usize, j: usize) -> Option<bool> {
            let mut seen: Option<bool> = None;
            let mut meet = |e: Entry| -> bool {
                let visible = match e {
                    Entry::Visible => true,
                    Entry::Blocked => false,
                    _ => return true,
                };
                match seen {
                    Some(v) if v != visible => false,
                    _ => {
                        seen = Some(visible);
                        true
                    }
                }
            };
            let column = matrix.column_states(j);
            let mut any_near = false;
            for &(r, _) in self.neighbours.of(i) {
                let e = column[r as usize];
                any_near |= e.is_sampled();
                if !meet(e) {
                    return None;
                }
            }
            if !any_near {
                let rows: Vec<u32> = (0..matrix.m as u32)
                    .filter(|&r| matrix.state[matrix.at(r as usize, j)].is_sampled())
                    .collect();
                let at = rows.partition_point(|&r| (r as usize) < i);
                for &r in rows[at.saturating_sub(2)..(at + 2).min(rows.len())].iter() {
                    if r as usize != i && !meet(column[r as usize]) {
                        return None;
                    }
                }
            }
            let (lo, hi) = self.nearby[j];
            for k in (lo as usize..=hi as usize).filter(|&k| k != j) {
                if !meet(matrix.state[matrix.at(i, k)]) {
                    return None;
                }
            }
            seen
        }
    }

    /// Lists of one length laid row after row, and that length (0 without rows).
    fn flat(lists: Vec<Vec<(u32, f32)>>) -> (Vec<(u32, f32)>, usize) {
        let per_row = lists.first().map_or(0, Vec::len);
        assert!(lists.iter().all(|l| l.len() == per_row));
        (lists.concat(), per_row)
    }

    /// Every pair compared: the lists the grid search must reproduce.
    fn nearest_by_every_pair(keys: &[RowKey], k: usize) -> Vec<Vec<(u32, f32)>> {
        (0..keys.len())
            .map(|i| {
                let mut d: Vec<(u32, f32)> = (0..keys.len())
                    .filter(|&r| r != i)
                    .map(|r| (r as u32, keys[i].distance2(&keys[r])))
                    .collect();
                d.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                d.truncate(k);
                d.iter_mut().for_each(|e| e.1 = e.1.sqrt());
                d
            })
            .collect()
    }

    #[test]
    fn a_candidate_orders_as_its_distance_then_its_index_and_comes_back_whole() {
        let ds = [
            f32::NEG_INFINITY,
            -2.0,
            -0.0,
            0.0,
            f32::MIN_POSITIVE,
            1.0,
            3.5,
            f32::MAX,
            f32::INFINITY,
            f32::NAN,
        ];
        for &a in &ds {
            for &b in &ds {
                for (i, j) in [(0u32, 0u32), (3, 7), (7, 3), (u32::MAX, 0)] {
                    let want = a.total_cmp(&b).then(i.cmp(&j));
                    assert_eq!(near(a, i).cmp(&near(b, j)), want, "{a} {i} against {b} {j}");
                }
                let (d, o) = parts(near(a, 9));
                assert_eq!((d.to_bits(), o), (a.to_bits(), 9));
            }
        }
    }

    #[test]
    fn the_grid_finds_the_nearest_rows_of_every_pair() {
        let mut rng = Rng::new(5, Domain::Method, 0);
        // All rows at one point, and two clusters far apart (the rings cross empty cells).
        let same = vec![
            RowKey {
                p: Vec3::ONE,
                sn: Vec3::ZERO
            };
            40
        ];
        let apart: Vec<RowKey> = (0..60)
            .map(|i| RowKey {
                p: Vec3::new(
                    if i < 10 { 0.0 } else { 100.0 } + 0.01 * (i % 7) as f32,
                    0.0,
                    0.0,
                ),
                sn: Vec3::new(0.0, 0.01 * (i % 3) as f32, 0.0),
            })
            .collect();
        for keys in [same, apart] {
            for k in [1, 5, NEIGHBOURS] {
                assert_eq!(
                    nearest_rows(&keys, k),
                    flat(nearest_by_every_pair(&keys, k)),
                    "k = {k}"
                );
            }
        }
        for (m, grid) in [
            (1, false),
            (2, false),
            (25, false),
            (300, false),
            (700, true),
        ] {
            // On a grid, many distances tie: the smaller index must win them.
            let keys: Vec<RowKey> = (0..m)
                .map(|i| {
                    let mut v = || {
                        if grid {
                            rng.below(6) as f32 * 0.25
                        } else {
                            rng.next_f32()
                        }
                    };
                    RowKey {
                        p: Vec3::new(v(), v(), 0.1 * v()),
                        sn: Vec3::new(0.0, 0.3 * v(), if i % 7 == 0 { 0.5 } else { 0.0 }),
                    }
                })
                .collect();
            for k in [1, 5, NEIGHBOURS, 400] {
                assert_eq!(
                    nearest_rows(&keys, k),
                    flat(nearest_by_every_pair(&keys, k)),
                    "{m} rows, k = {k}, grid {grid}"
                );
            }
        }
    }

    #[test]
    fn traced_bits_are_the_entries_states() {
        let mut rng = Rng::new(9, Domain::Method, 0);
        let states = [Entry::Zero, Entry::Unknown, Entry::Visible, Entry::Blocked];
        for len in [0, 1, 7, 8, 9, 63, 64] {
            let entries: Vec<Entry> = (0..len).map(|_| states[rng.below(4) as usize]).collect();
            let (sampled, visible) = traced_bits(&entries);
            let nonzero = nonzero_bits(&entries);
            for (k, e) in entries.iter().enumerate() {
                assert_eq!(nonzero >> k & 1 == 1, *e != Entry::Zero, "{len}: {k} {e:?}");
                assert_eq!(sampled >> k & 1 == 1, e.is_sampled(), "{len}: {k} {e:?}");
                assert_eq!(
                    visible >> k & 1 == 1,
                    *e == Entry::Visible,
                    "{len}: {k} {e:?}"
                );
            }
            if len < 64 {
                assert_eq!(
                    (sampled >> len, visible >> len, nonzero >> len),
                    (0, 0, 0),
                    "{len}: past the end"
                );
            }
        }
    }

    #[test]
    fn agreement_from_bits_is_agreement_from_the_entries() {
        let mut rng = Rng::new(3, Domain::Method, 0);
        let tracer = NoTracer;
        for (m, n) in [(1, 1), (7, 3), (64, 65), (150, 130), (300, 40)] {
            let keys = keys_along_a_strip(m, &mut rng);
            let neighbours = RowNeighbours::new(&keys);
            let nearby: Vec<(u32, u32)> = (0..n as u32)
                .map(|j| {
                    let (a, b) = (rng.below(9), rng.below(80));
                    (j.saturating_sub(a), (j + b).min(n as u32 - 1))
                })
                .collect();
            let mut matrix = Reduced::blank(m, n, &tracer);
            for density in [0.0, 0.02, 0.3, 0.9] {
                for e in matrix.state.iter_mut() {
                    let x = rng.next_f32();
                    *e = if x < density * 0.5 {
                        Entry::Visible
                    } else if x < density {
                        Entry::Blocked
                    } else if x < 0.95 {
                        Entry::Unknown
                    } else {
                        Entry::Zero
                    };
                }
                let p = Predictor::new(&matrix, &keys, &neighbours, &nearby);
                let (mut column, mut agree) = (ColumnSeen::default(), ColumnAgreement::default());
                for j in 0..n {
                    p.agreement(j, matrix.column_states(j), &mut column, &mut agree);
                    for i in 0..m {
                        if matrix.state[matrix.at(i, j)] != Entry::Zero {
                            assert_eq!(
                                agree.of(i),
                                p.agree_by_scan(&matrix, i, j),
                                "{m}x{n}, density {density}, entry ({i}, {j})"
                            );
                        }
                        assert_eq!(
                            p.vote_of(i, j),
                            p.vote_by_scan(&matrix, i, j),
                            "vote, {m}x{n}, density {density}, entry ({i}, {j})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fill_predicts_every_untraced_entry_and_only_a_separated_slice_gets_d() {
        let tracer = NoTracer;
        let (m, n) = (70, 5);
        let mut rng = Rng::new(9, Domain::Method, 0);
        let mut matrix = Reduced::blank(m, n, &tracer);
        let words = (m * n).div_ceil(64);
        let mut votes = Votes {
            decided: vec![0; words],
            visible: vec![0; words],
        };
        // Traced, zero, and untraced entries; of the untraced, a few left undecided (held
        // out after the votes), which only a slice to be separated has.
        let mut undecided = Vec::new();
        for k in 0..m * n {
            matrix.u[k] = 0.5 + rng.next_f32();
            matrix.state[k] = match rng.below(5) {
                0 => Entry::Visible,
                1 => Entry::Blocked,
                2 => Entry::Zero,
                _ => Entry::Unknown,
            };
            if matrix.state[k] == Entry::Unknown {
                if rng.below(6) == 0 {
                    undecided.push(k);
                    continue;
                }
                votes.decided[k / 64] |= 1 << (k % 64);
                votes.visible[k / 64] |= (rng.below(2) as u64) << (k % 64);
            }
        }
        assert!(undecided.len() > 10);
        let vote = |i: usize, j: usize| if (i + j).is_multiple_of(3) { 0.7 } else { 0.2 };
        let copy = |v: &Votes| Votes {
            decided: v.decided.clone(),
            visible: v.visible.clone(),
        };
        // Without the undecided entries: no separation, no D, the votes as they are.
        for &k in &undecided {
            matrix.state[k] = Entry::Blocked;
        }
        let filled = fill(&matrix, vote, copy(&votes), false);
        assert_eq!(
            (filled.d.nrows(), filled.q.nrows(), filled.traced.len()),
            (0, 0, 0)
        );
        for k in 0..m * n {
            if matrix.state[k] == Entry::Unknown {
                assert_eq!(
                    filled.guesses.visible(k),
                    bit(&votes.visible, k),
                    "entry {k}"
                );
            }
        }
        for &k in &undecided {
            matrix.state[k] = Entry::Unknown;
        }
        // With the separation: the undecided ones by their vote, and D from the predictions.
        let filled = fill(&matrix, vote, votes, true);
        for k in 0..m * n {
            let (i, j) = (k % m, k / m);
            let u = matrix.u[k] as f64;
            let want = match matrix.state[k] {
                Entry::Zero | Entry::Blocked => 0.0,
                Entry::Visible => u,
                Entry::Unknown => {
                    let visible = filled.guesses.visible(k);
                    if undecided.contains(&k) {
                        assert_eq!(visible, vote(i, j) >= 0.5, "undecided entry {k}");
                    }
                    if visible { u } else { 0.0 }
                }
            };
            assert_eq!(filled.d[k], want, "D at {k}");
            assert_eq!(
                filled.traced[k],
                matrix.state[k].is_sampled(),
                "traced at {k}"
            );
        }
    }

    #[test]
    fn a_predictor_that_takes_in_new_traces_is_one_made_afresh() {
        let tracer = NoTracer;
        let mut rng = Rng::new(4, Domain::Method, 0);
        for (m, n) in [(1, 1), (70, 5), (130, 67)] {
            let keys = keys_along_a_strip(m, &mut rng);
            let neighbours = RowNeighbours::new(&keys);
            let nearby: Vec<(u32, u32)> = (0..n as u32).map(|j| (j, j)).collect();
            let mut matrix = Reduced::blank(m, n, &tracer);
            for e in matrix.state.iter_mut() {
                *e = match rng.below(4) {
                    0 => Entry::Visible,
                    1 => Entry::Blocked,
                    _ => Entry::Unknown,
                };
            }
            let mut predictor = Predictor::new(&matrix, &keys, &neighbours, &nearby);
            // "Trace" some unknown entries, then take them in.
            let mut entries = Vec::new();
            for k in 0..m * n {
                if matrix.state[k] == Entry::Unknown && rng.below(3) == 0 {
                    matrix.state[k] = [Entry::Visible, Entry::Blocked][rng.below(2) as usize];
                    entries.push(((k % m) as u32, (k / m) as u32));
                }
            }
            predictor.traced(&matrix, &entries);
            let fresh = Predictor::new(&matrix, &keys, &neighbours, &nearby);
            let (a, b) = (&predictor.bits, &fresh.bits);
            assert!(!entries.is_empty() || m * n == 1);
            assert_eq!(a.col_sampled, b.col_sampled, "{m}×{n}");
            assert_eq!(a.col_visible, b.col_visible, "{m}×{n}");
            assert_eq!(a.row_sampled, b.row_sampled, "{m}×{n}");
            assert_eq!(a.row_visible, b.row_visible, "{m}×{n}");
        }
    }

    #[test]
    fn unlike_rows_from_bits_are_those_of_a_scan_of_the_entries() {
        let tracer = NoTracer;
        let mut rng = Rng::new(8, Domain::Method, 0);
        for (m, n) in [(1, 1), (70, 5), (130, 67)] {
            let keys = keys_along_a_strip(m, &mut rng);
            let neighbours = RowNeighbours::new(&keys);
            let nearby: Vec<(u32, u32)> = (0..n as u32)
                .map(|j| (j.saturating_sub(2), (j + 2).min(n as u32 - 1)))
                .collect();
            let mut matrix = Reduced::blank(m, n, &tracer);
            // Runs of 64 rows alike, the same in every column, a few entries flipped: the
            // neighbours (24 rows, N(j)) agree often, and are wrong both ways.
            let (mut flipped_visible, mut flipped_blocked) = (0, 0);
            for j in 0..n {
                for i in 0..m {
                    let k = matrix.at(i, j);
                    matrix.u[k] = 0.1 + rng.next_f32();
                    let visible = (i / 64) % 2 == 0;
                    let flip = rng.below(40) == 0;
                    matrix.state[k] = match rng.below(10) {
                        0 => Entry::Unknown,
                        _ if visible != flip => Entry::Visible,
                        _ => Entry::Blocked,
                    };
                    if flip && matrix.state[k] == Entry::Visible {
                        flipped_visible += 1;
                    } else if flip && matrix.state[k] == Entry::Blocked {
                        flipped_blocked += 1;
                    }
                }
            }
            let large = m * n > 1000;
            assert!(!large || (flipped_visible > 50 && flipped_blocked > 50));
            let predictor = Predictor::new(&matrix, &keys, &neighbours, &nearby);
            let agreements = agreements(&matrix, &predictor);
            // The plain scan: every entry, its state and its column's agreement.
            let (mut bad, mut all) = (vec![0.0f64; m], vec![0.0f64; m]);
            for (j, agree) in agreements.iter().enumerate() {
                for i in 0..m {
                    let k = matrix.at(i, j);
                    let seen = match matrix.state[k] {
                        Entry::Visible => true,
                        Entry::Blocked => false,
                        _ => continue,
                    };
                    if agree.of(i).is_some_and(|v| v != seen) {
                        bad[i] += matrix.u[k] as f64;
                    }
                    all[i] += matrix.u[k] as f64;
                }
            }
            for threshold in [0.0, 0.02, 0.3] {
                let want: Vec<bool> = (0..m).map(|i| bad[i] > threshold * all[i]).collect();
                let got = unlike_rows(&matrix, &predictor.bits, &agreements, threshold);
                assert_eq!(got, want, "{m}×{n}, threshold {threshold}");
                if large && threshold == 0.02 {
                    let count = got.iter().filter(|&&u| u).count();
                    assert!(0 < count && count < m, "{count} of {m} rows unlike");
                }
                // The corrector's decisions, 64 rows at a time, are those of the rule entry by
                // entry: an unlike row's unknown entries traced, the others by [`decide`] from
                // their column's agreement (as 0 or 1).
                let (votes, trace) = correct(&matrix, &predictor, true, threshold);
                let mut want_trace = Vec::new();
                let (mut decided, mut visible) = (0, 0);
                for (j, agree) in agreements.iter().enumerate() {
                    for (i, &unlike) in want.iter().enumerate() {
                        let k = matrix.at(i, j);
                        if matrix.state[k] != Entry::Unknown {
                            assert!(!bit(&votes.decided, k), "({i}, {j}) decided");
                            continue;
                        }
                        let vote = agree.of(i).map(|v| if v { 1.0 } else { 0.0 });
                        match (unlike, decide(vote, true)) {
                            (true, _) | (false, Decision::Trace) => {
                                want_trace.push((i as u32, j as u32));
                                assert!(!bit(&votes.decided, k), "({i}, {j}) decided");
                            }
                            (false, d) => {
                                assert!(bit(&votes.decided, k), "({i}, {j}) not decided");
                                let v = d == Decision::Visible;
                                assert_eq!(bit(&votes.visible, k), v, "({i}, {j})");
                                decided += 1;
                                visible += usize::from(v);
                            }
                        }
                    }
                }
                assert_eq!(trace, want_trace, "{m}×{n}, threshold {threshold}");
                assert!(
                    !large || (decided > visible && visible > 0),
                    "{decided} {visible}"
                );
            }
        }
    }
}
