//! Slicing the rows: a 6-D kd-tree over (position, s · normal) with s the mean extent of the
//! gather points' bounding box / 8, split at the centre of the longest dimension, into leaves
//! of at most `slice_size` gather points, each kept in kd-tree order.
//!
//! Shared by sampling-recovery (step 1, methods.md §2.1), which fixes the slice size, and
//! LightSlice (methods.md A.2 step 2), which asks for a number of slices ([`slices_at_most`]).

use glam::Vec3;

use crate::gather::GatherPoint;

/// The 6-D coordinates of a gather point for slicing and for row distances.
#[derive(Clone, Copy, Debug)]
pub struct RowKey {
    /// Position.
    pub p: Vec3,
    /// Normal scaled by the slicing scale s.
    pub sn: Vec3,
}

impl RowKey {
    /// Squared 6-D distance.
    pub fn distance2(&self, o: &RowKey) -> f32 {
        (self.p - o.p).length_squared() + (self.sn - o.sn).length_squared()
    }
}

/// The normal's scale s: the mean side of the points' bounding box, divided by 8.
pub fn normal_scale(points: &[GatherPoint]) -> f32 {
    let (lo, hi) = points
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.position), hi.max(p.position))
        });
    let extent = (hi - lo).max(Vec3::ZERO);
    (extent.x + extent.y + extent.z) / 3.0 / 8.0
}

/// The keys of `points` with normal scale `s`.
pub fn keys(points: &[GatherPoint], s: f32) -> Vec<RowKey> {
    points
        .iter()
        .map(|p| RowKey {
            p: p.position,
            sn: p.normal * s,
        })
        .collect()
}

/// Coordinate `d` of the 6-D key (0–2 position, 3–5 scaled normal).
pub fn coord(k: &RowKey, d: usize) -> f32 {
    if d < 3 { k.p[d] } else { k.sn[d - 3] }
}

/// Slices of at most `slice_size` gather points (indices into `keys`), each in kd-tree order,
/// the slices themselves in kd-tree order.
pub fn slices(keys: &[RowKey], slice_size: usize) -> Vec<Vec<u32>> {
    let mut idx: Vec<u32> = (0..keys.len() as u32).collect();
    let mut out = Vec::new();
    split(keys, &mut idx, slice_size.max(1), &mut out);
    out
}

/// `f(s, slice)` of every slice, in parallel, in slice order: the slices are handed out one at a
/// time to whichever thread is free, the largest first (their size is the guess of their
/// cost). A slice's work depends on its index only, so the results do not depend on which
/// thread did what.
///
/// A parallel iterator over the slices splits them into halves, one per thread, so a thread
/// could end with the large ones and the other wait: on the glossy floor (25 slices of 259–894
/// rows, 100k VPLs, 2 threads) sampling-recovery's slices kept the threads busy for 78 % of
/// their wall time.
pub fn map_largest_first<T, F>(slices: &[Vec<u32>], f: F) -> Vec<T>
where
    T: Send,
    F: Fn(usize, &[u32]) -> T + Sync,
{
    let mut order: Vec<usize> = (0..slices.len()).collect();
    order.sort_by_key(|&s| std::cmp::Reverse(slices[s].len()));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut done: Vec<(usize, T)> = rayon::broadcast(|_| {
        let mut mine = Vec::new();
        loop {
            let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(&s) = order.get(k) else { break };
            mine.push((s, f(s, &slices[s])));
        }
        mine
    })
    .into_iter()
    .flatten()
    .collect();
    done.sort_unstable_by_key(|&(s, _)| s);
    done.into_iter().map(|(_, r)| r).collect()
}

/// The slices of the smallest size that gives at most `count` of them (at least one slice):
/// as many slices as the kd-tree can make without exceeding `count`.
///
/// The kd-tree's splits do not depend on the slice size (a node is split at the centre of its
/// own points' box), so the slices of size `n` are the largest nodes of one fixed tree with at
/// most `n` points, and their number never grows with `n`: a bisection on `n` finds the size.
pub fn slices_at_most(keys: &[RowKey], count: usize) -> Vec<Vec<u32>> {
    let count = count.max(1);
    // Every slice holds at most `n` points, so `count` slices need n ≥ len / count.
    let mut lo = keys.len().div_ceil(count).max(1);
    let mut best = slices(keys, lo);
    if best.len() <= count {
        return best;
    }
    // Find a size that is small enough, doubling, then bisect between it and the last that was
    // not: invariant `slices(lo)` has more than `count` slices, `best` = `slices(hi)` at most.
    let mut hi = lo;
    loop {
        hi = (hi * 2).min(keys.len().max(1));
        best = slices(keys, hi);
        if best.len() <= count {
            break;
        }
        lo = hi;
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        let s = slices(keys, mid);
        if s.len() <= count {
            hi = mid;
            best = s;
        } else {
            lo = mid;
        }
    }
    best
}

fn split(keys: &[RowKey], idx: &mut [u32], slice_size: usize, out: &mut Vec<Vec<u32>>) {
    if idx.len() <= slice_size {
        if !idx.is_empty() {
            out.push(idx.to_vec());
        }
        return;
    }
    let mut lo = [f32::INFINITY; 6];
    let mut hi = [f32::NEG_INFINITY; 6];
    for &i in idx.iter() {
        for d in 0..6 {
            let x = coord(&keys[i as usize], d);
            lo[d] = lo[d].min(x);
            hi[d] = hi[d].max(x);
        }
    }
    let d = (0..6)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let centre = 0.5 * (lo[d] + hi[d]);
    let mut mid = 0;
    for k in 0..idx.len() {
        if coord(&keys[idx[k] as usize], d) < centre {
            idx.swap(k, mid);
            mid += 1;
        }
    }
    // All points equal in every dimension: halve by index.
    if mid == 0 || mid == idx.len() {
        mid = idx.len() / 2;
    }
    let (left, right) = idx.split_at_mut(mid);
    split(keys, left, slice_size, out);
    split(keys, right, slice_size, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slices_partition_and_respect_the_size() {
        let keys: Vec<RowKey> = (0..5000)
            .map(|i| {
                let f = i as f32;
                RowKey {
                    p: Vec3::new(
                        (f * 0.37).sin() * 10.0,
                        (f * 0.11).cos() * 5.0,
                        (i % 7) as f32,
                    ),
                    sn: Vec3::new(0.0, if i % 2 == 0 { 1.0 } else { -1.0 }, 0.0),
                }
            })
            .collect();
        let s = slices(&keys, 300);
        let mut seen = vec![false; keys.len()];
        for slice in &s {
            assert!(!slice.is_empty() && slice.len() <= 300);
            for &i in slice {
                assert!(!std::mem::replace(&mut seen[i as usize], true));
            }
        }
        assert!(seen.iter().all(|&b| b));
        // Identical points still split.
        let same = vec![keys[0]; 1000];
        let s = slices(&same, 300);
        assert!(s.iter().all(|x| x.len() <= 300));
        assert_eq!(s.iter().map(Vec::len).sum::<usize>(), 1000);
    }

    /// Every slice once, its result in slice order, on one thread and on several.
    #[test]
    fn slices_are_mapped_once_each_in_order() {
        let slices: Vec<Vec<u32>> = (0..37u32)
            .map(|s| (0..(s * 7919) % 23 + 1).collect())
            .collect();
        let want: Vec<(usize, usize)> = slices.iter().map(Vec::len).enumerate().collect();
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let calls = std::sync::atomic::AtomicUsize::new(0);
            let got = pool.install(|| {
                map_largest_first(&slices, |s, rows| {
                    calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    (s, rows.len())
                })
            });
            assert_eq!(got, want, "{threads} threads");
            assert_eq!(calls.into_inner(), slices.len());
        }
        assert!(map_largest_first(&[], |s, _| s).is_empty());
    }

    #[test]
    fn slices_at_most_a_count_are_as_many_as_the_tree_allows() {
        let keys: Vec<RowKey> = (0..4000)
            .map(|i| {
                let f = i as f32;
                RowKey {
                    p: Vec3::new((f * 0.71).sin() * 3.0, (f * 0.13).cos(), (i % 11) as f32),
                    sn: Vec3::new(if i % 3 == 0 { 1.0 } else { 0.0 }, 0.0, 0.0),
                }
            })
            .collect();
        for count in [1, 7, 100, 300, 3999, 4000, 10_000] {
            let s = slices_at_most(&keys, count);
            assert!(!s.is_empty() && s.len() <= count, "{count}: {}", s.len());
            assert_eq!(s.iter().map(Vec::len).sum::<usize>(), keys.len());
            // One point less per slice would give more than `count` slices.
            let size = s.iter().map(Vec::len).max().unwrap();
            if size > 1 {
                assert!(slices(&keys, size - 1).len() > count, "{count}");
            }
            assert_eq!(s, slices(&keys, size), "the slices of that size");
        }
        assert!(slices_at_most(&[], 5).is_empty());
    }
}
