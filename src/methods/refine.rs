//! The one refinement loop of every cut: a max-heap of clusters, the largest split first.
//!
//! Lightcuts and Multidimensional Lightcuts refine by error bound until every cluster's bound is
//! at most ε of the total estimate ([`BoundedCut`]); sampling-recovery's slice cut refines by
//! Γ_j until the largest is at most α Σ Γ (supplement Eq. 2), and its starting cut by
//! intensity. All of them rank clusters with [`Ranked`] and run [`refine`].

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use glam::{DVec3, Vec3};

use crate::color::luminance;

/// A heap entry: ordered by `key`, largest first, ties broken by the smaller `id`.
#[derive(Clone, Copy, Debug)]
pub struct Ranked<K, T> {
    /// What the cut refines by (an error bound, Γ_j, an intensity).
    pub key: f32,
    /// The cluster (a light node, a list slot, a gather × light pair).
    pub id: K,
    /// What splitting it needs.
    pub item: T,
}

impl<K: Ord, T> PartialEq for Ranked<K, T> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl<K: Ord, T> Eq for Ranked<K, T> {}
impl<K: Ord, T> PartialOrd for Ranked<K, T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<K: Ord, T> Ord for Ranked<K, T> {
    fn cmp(&self, other: &Self) -> Ordering {
        self.key.total_cmp(&other.key).then(other.id.cmp(&self.id))
    }
}

/// How one kind of cut refines.
pub trait Refinement {
    /// The clusters' ids.
    type Id: Ord;
    /// What an entry carries.
    type Item;
    /// The cut's size, given the heap's length.
    fn size(&self, heap_len: usize) -> usize;
    /// Whether an entry is out of date (its cluster changed since it was pushed): skipped.
    fn is_stale(&self, _entry: &Ranked<Self::Id, Self::Item>) -> bool {
        false
    }
    /// Before each look at the largest entry: move into the heap what kept out of it could
    /// now be the largest (see [`BoundedCut::hold`]).
    fn admit(&mut self, _heap: &mut BinaryHeap<Ranked<Self::Id, Self::Item>>) {}
    /// Whether the largest entry is fine enough to stop.
    fn is_fine(&self, largest: &Ranked<Self::Id, Self::Item>) -> bool;
    /// Replace `entry` by what it splits into, pushing the new entries.
    fn split(
        &mut self,
        entry: Ranked<Self::Id, Self::Item>,
        heap: &mut BinaryHeap<Ranked<Self::Id, Self::Item>>,
    );
}

/// Refine the cut in `heap`: while it is smaller than `max`, split its largest entry, until
/// that entry is fine or nothing is left to split.
pub fn refine<R: Refinement>(r: &mut R, heap: &mut BinaryHeap<Ranked<R::Id, R::Item>>, max: usize) {
    while r.size(heap.len()) < max {
        r.admit(heap);
        let Some(top) = heap.peek() else { break };
        if r.is_stale(top) {
            heap.pop();
            continue;
        }
        if r.is_fine(top) {
            break;
        }
        let top = heap.pop().expect("peeked");
        r.split(top, heap);
    }
}

/// A cluster's estimate: its representative's contribution scaled to the cluster, with the
/// representative's visibility.
#[derive(Clone, Copy, Debug)]
pub struct Estimate {
    /// The estimated contribution (zero when the representative is blocked).
    pub value: Vec3,
    /// Whether the representative is visible (so a child with the same one need not trace).
    pub visible: bool,
}

/// A Lightcuts cut: clusters keyed by their error bound (luminance; 0 for a cluster that
/// cannot be split), refined until every bound is at most ε × the total estimate (Walter et al.
/// 2005 §3).
pub struct BoundedCut<K> {
    heap: BinaryHeap<Ranked<K, Estimate>>,
    /// Clusters kept out of the heap until their key could be the largest above ε × the
    /// total ([`hold`](Self::hold)), and the largest of their keys.
    held: Vec<Ranked<K, Estimate>>,
    held_max: f32,
    /// Held clusters whose entries are not made yet ([`hold_deferred`](Self::hold_deferred)).
    deferred: usize,
    total: DVec3,
    epsilon: f32,
}

impl<K: Ord + Copy> BoundedCut<K> {
    /// An empty cut with relative error ε.
    pub fn new(epsilon: f32) -> Self {
        Self {
            heap: BinaryHeap::new(),
            held: Vec::new(),
            held_max: f32::NEG_INFINITY,
            deferred: 0,
            total: DVec3::ZERO,
            epsilon,
        }
    }

    /// Empty the cut, keeping its memory.
    pub fn clear(&mut self) {
        self.heap.clear();
        self.held.clear();
        self.held_max = f32::NEG_INFINITY;
        self.deferred = 0;
        self.total = DVec3::ZERO;
    }

    /// Add a cluster (a root of the cut).
    pub fn push(&mut self, e: Ranked<K, Estimate>) {
        self.total += e.item.value.as_dvec3();
        self.heap.push(e);
    }

    /// Add a cluster that is unlikely to be split (its key small against ε × the total): it is
    /// kept out of the heap until the largest held key exceeds ε × the total and is not below
    /// the heap's largest; then the held clusters above ε × the total join it, and the others
    /// wait for the total to fall again. So the splits and the stop are those of
    /// [`push`](Self::push) without the heap work for a cut's many fine clusters.
    pub fn hold(&mut self, e: Ranked<K, Estimate>) {
        self.total += e.item.value.as_dvec3();
        self.held_max = self.held_max.max(e.key);
        self.held.push(e);
    }

    /// [`hold`](Self::hold) `count` clusters without making their entries, for a cut most of
    /// whose clusters are never split: their estimates sum to `value` and their largest key is
    /// `max_key`; [`refine_deferred`](Self::refine_deferred)'s `make` gives their entries
    /// only as they must join the heap.
    pub fn hold_deferred(&mut self, count: usize, value: DVec3, max_key: f32) {
        self.total += value;
        self.held_max = self.held_max.max(max_key);
        self.deferred += count;
    }

    /// Refine until every bound is within ε of the estimate or the cut holds `max` clusters;
    /// `split` evaluates a cluster's two children.
    pub fn refine(
        &mut self,
        max: usize,
        split: impl FnMut(&Ranked<K, Estimate>) -> [Ranked<K, Estimate>; 2],
    ) {
        self.refine_lazy(max, |_| None, split);
    }

    /// [`refine`](Self::refine) for a cut some of whose keys are only upper bounds of their
    /// error bounds, cheaper to find: when such an entry is the largest, `tighten` gives its
    /// exact bound (`None` for an entry already exact) and it goes back into the heap instead
    /// of being split. As long as no loose key is below its exact bound, every split and the
    /// stop are those of the exact keys (a loose entry on top bounds every exact key below it).
    pub fn refine_lazy(
        &mut self,
        max: usize,
        tighten: impl FnMut(&Ranked<K, Estimate>) -> Option<f32>,
        split: impl FnMut(&Ranked<K, Estimate>) -> [Ranked<K, Estimate>; 2],
    ) {
        assert_eq!(self.deferred, 0, "deferred clusters need refine_deferred");
        self.refine_deferred(max, tighten, split, |_, _| f32::NEG_INFINITY);
    }

    /// [`refine_lazy`](Self::refine_lazy) for a cut with clusters held by
    /// [`hold_deferred`](Self::hold_deferred): `make(threshold, out)` appends the entries of
    /// those whose key is above `threshold` (ε × the total when one of them could be the
    /// largest above it), each once over the calls, and returns the largest key of those left.
    pub fn refine_deferred(
        &mut self,
        max: usize,
        tighten: impl FnMut(&Ranked<K, Estimate>) -> Option<f32>,
        split: impl FnMut(&Ranked<K, Estimate>) -> [Ranked<K, Estimate>; 2],
        make: impl FnMut(f32, &mut Vec<Ranked<K, Estimate>>) -> f32,
    ) {
        let mut by_bound = ByBound {
            total: &mut self.total,
            held: &mut self.held,
            held_max: &mut self.held_max,
            deferred: &mut self.deferred,
            epsilon: self.epsilon,
            tighten,
            split,
            make,
        };
        refine(&mut by_bound, &mut self.heap, max);
    }

    /// Clusters in the cut.
    pub fn len(&self) -> usize {
        self.heap.len() + self.held.len() + self.deferred
    }

    /// Whether the cut is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cut's running total (f64): the sum of its clusters' estimates as they were added
    /// and split, which depends only on the order of the splits, not on the heap's layout.
    pub fn total(&self) -> Vec3 {
        self.total.as_vec3()
    }

    /// The cut's estimate, summed afresh in the order of `order` (the running total only
    /// steers refinement), so that it does not depend on the heap's layout; not for a cut
    /// with deferred clusters left.
    pub fn sum_in_order<O: Ord>(&self, order: impl Fn(&K) -> O) -> Vec3 {
        assert_eq!(
            self.deferred, 0,
            "the deferred clusters' entries were never made"
        );
        let mut entries: Vec<&Ranked<K, Estimate>> = self.heap.iter().chain(&self.held).collect();
        entries.sort_unstable_by_key(|e| order(&e.id));
        let sum: DVec3 = entries.iter().map(|e| e.item.value.as_dvec3()).sum();
        sum.as_vec3()
    }
}

/// [`BoundedCut`]'s refinement: by error bound against ε × the running total, its held
/// clusters admitted when one could be the largest above it, loose keys tightened on top.
struct ByBound<'a, K, G, F, M> {
    total: &'a mut DVec3,
    held: &'a mut Vec<Ranked<K, Estimate>>,
    held_max: &'a mut f32,
    deferred: &'a mut usize,
    epsilon: f32,
    tighten: G,
    split: F,
    make: M,
}

impl<K, G, F, M> ByBound<'_, K, G, F, M> {
    /// ε × the running total's luminance: the bound a cluster may keep.
    fn threshold(&self) -> f32 {
        self.epsilon * luminance(self.total.as_vec3())
    }
}

impl<K: Ord + Copy, G, F, M> Refinement for ByBound<'_, K, G, F, M>
where
    G: FnMut(&Ranked<K, Estimate>) -> Option<f32>,
    F: FnMut(&Ranked<K, Estimate>) -> [Ranked<K, Estimate>; 2],
    M: FnMut(f32, &mut Vec<Ranked<K, Estimate>>) -> f32,
{
    type Id = K;
    type Item = Estimate;

    fn size(&self, heap_len: usize) -> usize {
        heap_len + self.held.len() + *self.deferred
    }

    fn admit(&mut self, heap: &mut BinaryHeap<Ranked<K, Estimate>>) {
        // A held cluster could be the largest one that is not fine: those that are not fine
        // join (a fine one is split only after the total has fallen below its key, and is
        // admitted then).
        let threshold = self.threshold();
        if *self.held_max > threshold && heap.peek().is_none_or(|top| *self.held_max >= top.key) {
            let mut left = f32::NEG_INFINITY;
            if *self.deferred > 0 {
                let before = self.held.len();
                left = (self.make)(threshold, self.held);
                *self.deferred -= self.held.len() - before;
            }
            heap.extend(self.held.extract_if(.., |e| e.key > threshold));
            *self.held_max = self.held.iter().fold(left, |a, e| a.max(e.key));
        }
    }

    fn is_fine(&self, largest: &Ranked<K, Estimate>) -> bool {
        largest.key <= self.threshold() || largest.key <= 0.0
    }

    fn split(&mut self, e: Ranked<K, Estimate>, heap: &mut BinaryHeap<Ranked<K, Estimate>>) {
        if let Some(key) = (self.tighten)(&e) {
            heap.push(Ranked { key, ..e });
            return;
        }
        *self.total -= e.item.value.as_dvec3();
        for child in (self.split)(&e) {
            *self.total += child.item.value.as_dvec3();
            heap.push(child);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_key_comes_first_and_ties_go_to_the_smaller_id() {
        let mut heap = BinaryHeap::new();
        for (key, id) in [(1.0, 5u32), (3.0, 7), (3.0, 2), (2.0, 1)] {
            heap.push(Ranked { key, id, item: () });
        }
        let order: Vec<u32> = std::iter::from_fn(|| heap.pop().map(|e| e.id)).collect();
        assert_eq!(order, vec![2, 7, 1, 5]);
    }

    /// A binary tree of 2^depth leaves over [0, 1) whose cluster `(level, i)` has bound
    /// 2^-level and estimate equal to its width.
    fn halves(epsilon: f32, max: usize) -> BoundedCut<(u32, u32)> {
        let estimate = |level: u32| Estimate {
            value: Vec3::splat(0.5f32.powi(level as i32)),
            visible: true,
        };
        let bound = |level: u32| {
            if level >= 10 {
                0.0
            } else {
                0.5f32.powi(level as i32)
            }
        };
        let mut cut = BoundedCut::new(epsilon);
        cut.push(Ranked {
            key: bound(0),
            id: (0, 0),
            item: estimate(0),
        });
        cut.refine(max, |e| {
            let (level, i) = e.id;
            [0, 1].map(|c| Ranked {
                key: bound(level + 1),
                id: (level + 1, 2 * i + c),
                item: estimate(level + 1),
            })
        });
        cut
    }

    #[test]
    fn loose_keys_tightened_on_top_give_the_exact_cut() {
        // Eight clusters with exact bounds b_k and estimates 1; the same cut refined from keys
        // above b_k in another order (tightened when on top) splits the same clusters in the
        // same order.
        let exact = |id: u32| ((id * 37) % 11) as f32 / 10.0;
        let run = |loose: bool| {
            let mut cut = BoundedCut::new(0.05);
            for id in 0..8u32 {
                let key = if loose {
                    4.0 * exact(id) + 1.0
                } else {
                    exact(id)
                };
                let item = Estimate {
                    value: Vec3::ONE,
                    visible: true,
                };
                cut.push(Ranked { key, id, item });
            }
            let (mut split, mut tightened) = (Vec::new(), 0);
            cut.refine_lazy(
                100,
                |e| {
                    (loose && e.id < 8 && e.key != exact(e.id)).then(|| {
                        tightened += 1;
                        exact(e.id)
                    })
                },
                |e| {
                    split.push(e.id);
                    [0, 1].map(|c| Ranked {
                        key: 0.0,
                        id: 100 + 2 * e.id + c,
                        item: Estimate {
                            value: e.item.value * 0.5,
                            visible: true,
                        },
                    })
                },
            );
            (split, tightened, cut.sum_in_order(|&id| id))
        };
        let (exact_split, none, exact_sum) = run(false);
        let (loose_split, tightened, loose_sum) = run(true);
        assert_eq!(none, 0);
        assert!(exact_split.len() == 4, "{exact_split:?}");
        assert_eq!(loose_split, exact_split);
        assert_eq!(loose_sum, exact_sum);
        assert!(tightened >= 4, "{tightened}");
    }

    #[test]
    fn held_clusters_split_as_if_they_were_in_the_heap() {
        use crate::rng::{Domain, Rng};
        // Children lose most of their parent's value, so the total falls and held clusters
        // that were fine at the start must be split later.
        // With `deferred`, the held clusters' entries are made only when they join the heap.
        let run = |bar: f32, seed: u64, deferred: bool| {
            let mut rng = Rng::new(seed, Domain::Method, 0);
            let mut cut = BoundedCut::new(0.05);
            let mut later = Vec::new();
            for id in 0..200u32 {
                let key = rng.next_f32() * 10.0;
                let value = Vec3::splat(rng.next_f32());
                let e = Ranked {
                    key,
                    id,
                    item: Estimate {
                        value,
                        visible: true,
                    },
                };
                match (key > bar, deferred) {
                    (true, _) => cut.push(e),
                    (false, false) => cut.hold(e),
                    (false, true) => later.push(e),
                }
            }
            let value: DVec3 = later.iter().map(|e| e.item.value.as_dvec3()).sum();
            let max_key = later.iter().fold(f32::NEG_INFINITY, |a, e| a.max(e.key));
            cut.hold_deferred(later.len(), value, max_key);
            let held = later.len();
            let (mut split, mut made) = (Vec::new(), 0);
            cut.refine_deferred(
                1000,
                |_| None,
                |e| {
                    split.push(e.id);
                    [0, 1].map(|c| Ranked {
                        key: e.key * 0.3,
                        id: 1000 + 2 * e.id + c,
                        item: Estimate {
                            value: e.item.value * 0.2,
                            visible: true,
                        },
                    })
                },
                |threshold, out| {
                    let before = out.len();
                    out.extend(later.extract_if(.., |e| e.key > threshold));
                    made += out.len() - before;
                    later.iter().fold(f32::NEG_INFINITY, |a, e| a.max(e.key))
                },
            );
            // Deferred entries never made are only in the running total.
            let sum = if deferred {
                cut.total()
            } else {
                cut.sum_in_order(|&id| id)
            };
            ((split, cut.len(), sum), made, held)
        };
        for seed in 0..4 {
            let (all, ..) = run(-1.0, seed, false);
            assert!(all.0.len() > 20, "{}", all.0.len());
            for bar in [2.0, 5.0, 8.0, 100.0] {
                assert_eq!(run(bar, seed, false).0, all, "bar {bar}, seed {seed}");
                let ((split, len, sum), made, held) = run(bar, seed, true);
                assert_eq!((split, len), (all.0.clone(), all.1), "deferred, bar {bar}");
                assert!((sum - all.2).abs().max_element() <= 1e-5 * all.2.max_element());
                // Only those that had to join were made: with every cluster held at first
                // (bar 100), 130 to 171 of the 200 (seeds 0 to 3), not all of them.
                assert!(
                    made <= held && (bar < 100.0 || made < held),
                    "{made} of {held}"
                );
            }
        }
    }

    #[test]
    fn a_bounded_cut_stops_at_epsilon_or_at_its_cap() {
        // Total estimate 1 throughout: every bound must end ≤ ε = 1/8, i.e. level ≥ 3: 8 nodes.
        let cut = halves(0.125, 1000);
        assert_eq!(cut.len(), 8);
        assert_eq!(cut.sum_in_order(|&id| id), Vec3::ONE);
        // The cap stops it first.
        assert_eq!(halves(0.125, 5).len(), 5);
        // ε = 0: refined to the leaves (bound 0) at level 10.
        assert_eq!(halves(0.0, 4096).len(), 1024);
    }
}
