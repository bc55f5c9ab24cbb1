//! Rows that stand for several of a pixel's gather points ([choice], not in the paper).
//!
//! With several gather points per pixel, one row per gather point makes the matrix `spp` times
//! taller than the image, although most of a pixel's points lie on one surface and see the
//! lights alike: at 8 spp the method evaluated about 1700 entries per pixel where
//! Multidimensional Lightcuts, which shades a group of a pixel's points by one representative,
//! evaluated 193 pairs. Here the points of a pixel that lie on one surface (one material,
//! normals within [`MERGE_COS`] of the group's first point, offsets from it within
//! [`MERGE_PLANE`] of its tangent plane) become one row standing for their summed weight.
//! Points on other surfaces (the two sides of an edge, a silhouette against the wall behind)
//! keep rows of their own, so geometric edges stay anti-aliased.
//!
//! The row's point is the group's centroid where the whole group lies on one triangle (the
//! centroid is then on that triangle, as far inside its edges as its points), else the member
//! nearest the centroid: a point on the surface either way, so the ray-offset policy holds.
//! Measured on the Cornell box at 128², 8 spp, 10k VPLs, every entry traced (α 0.003, ε_row
//! 0.02) against brute force: relative MSE 2.5e-7 with a row per point; merged, 4.6e-6 with a
//! member drawn at random (MDLC's representative), 1.07e-6 with the member nearest the
//! centroid and 6.2e-7 with the centroid where one triangle holds the group. What is left is
//! where U varies fast across a pixel: the floor along a box's foot, lit by VPLs on the box at
//! grazing angles (worst pixel 0.67, 7 pixels more than 25 % off; a shadow edge inside a
//! pixel is also seen from one point). `--no-sample-merging` keeps a row per point.
//!
//! A row's visibility is its points', but not its unshadowed values: a point whose largest
//! columns differ from the row's is shaded with its own U and the row's V̂
//! ([`shade::members`](super::shade::members)). On the seven scenes other than the Cornell box,
//! at 8 spp (128², 10k VPLs, α 0.01, ε_row 0.3), the merged rows had had 1.8–5.8× the relative
//! MSE of a row per point (corner light 9.65e-4 against 5.46e-4, many small lights 4.72e-5
//! against 1.03e-5, the two dragons 1.69e-5 against 2.90e-6): near a light, and on a curved
//! surface whose triangles' normals differ by up to [`MERGE_COS`], U changes across a pixel.
//! With the points' own U: 5.02e-4, 3.42e-5 and 8.62e-6; the Cornell box's 4.40e-6 stays. What
//! is left is visibility changing inside a pixel (the dragons' scales, the lamps' edges): so
//! each point also traces its rays to the row's 8 largest columns (with `--check-neighbours`,
//! those whose visibility changes among the neighbouring rows) and is shaded with its own
//! visibility of them (three points spread over the row first, the others only where one of
//! those sees a column otherwise than the row: [`spread`], `CHECKED_FIRST` in `mod.rs`); one
//! whose differences there carry more than 1 % of the row's radiance, whose own U of those
//! columns is more than 50 % off the row's (a glossy lobe), or that sees VPLs the row is just
//! behind (and every point takes its own U of the columns whose VPL's plane passes through the
//! pixel), is rendered again as a row of its own (`APART_SHARE` in `mod.rs`, `shade::APART_U`,
//! `shade::HIDDEN_SHARE`). At 8 spp, 128², 10k VPLs, the defaults, against brute force: the two
//! dragons 1.16e-5 (neither step) → 6.22e-7, the many small lights 2.83e-5 → 3.40e-7, the
//! glossy floor's worst pixel 2.88 → 0.34. How many points that takes depends on the scene: at
//! the defaults 3,000 of the dragons' 116,372 points in rows of several, 2,231 of the many
//! small lights', and on the thicket's straws 46,816 of 107,113.

use glam::Vec3;

use crate::gather::{GatherPoint, GatherPoints};

/// Least cosine between a point's normal and its group's first point's.
pub const MERGE_COS: f32 = 0.95;

/// Most distance of a point from the tangent plane of its group's first point, as a share of
/// its distance from that point (0.1: within about 6° of the plane).
pub const MERGE_PLANE: f32 = 0.1;

/// The merged rows of an image's gather points.
pub struct Merged {
    /// The rows, with each group's summed weight.
    pub gather: GatherPoints,
    /// For every gather point, its row.
    pub row_of: Vec<u32>,
    /// For every row, the gather point (the member nearest the centroid) that the row's rays
    /// and cut are counted on.
    pub rep: Vec<u32>,
    /// The gather points of every row, row after row: row `r`'s are
    /// `members[member_start[r]..member_start[r + 1]]`.
    pub members: Vec<u32>,
    /// Where each row's members start in `members`, and one past the last row's.
    pub member_start: Vec<u32>,
}

impl Merged {
    /// The gather points that row `r` stands for.
    pub fn members_of(&self, r: usize) -> &[u32] {
        &self.members[self.member_start[r] as usize..self.member_start[r + 1] as usize]
    }
}

/// Whether `b` lies on the surface of `a` (a group's first point) as far as merging goes.
fn same_surface(a: &GatherPoint, b: &GatherPoint) -> bool {
    if a.material != b.material || a.normal.dot(b.normal) < MERGE_COS {
        return false;
    }
    let d = b.position - a.position;
    d.dot(a.normal).abs() <= MERGE_PLANE * d.length()
}

/// The row of a group of one pixel's points (indices into `points`): its point and the member
/// it is counted on.
fn row(points: &[GatherPoint], members: &[u32]) -> (GatherPoint, u32) {
    let at = |i: u32| &points[i as usize];
    let centroid = members.iter().map(|&i| at(i).position).sum::<Vec3>() / members.len() as f32;
    let nearest = members
        .iter()
        .copied()
        .min_by(|&a, &b| {
            (at(a).position - centroid)
                .length_squared()
                .total_cmp(&(at(b).position - centroid).length_squared())
                .then(a.cmp(&b))
        })
        .expect("a group has a member");
    let rep = at(nearest);
    let one_triangle = members.iter().all(|&i| at(i).prim == rep.prim);
    let point = GatherPoint {
        position: if one_triangle { centroid } else { rep.position },
        weight: members.iter().map(|&i| at(i).weight).sum(),
        ..*rep
    };
    (point, nearest)
}

/// Group each pixel's gather points by surface; `None` when no two points merge (one point per
/// pixel, or no two alike).
pub fn merge(gather: &GatherPoints) -> Option<Merged> {
    let points = &gather.points;
    let mut rows = Vec::new();
    let mut rep = Vec::new();
    let mut row_of = vec![u32::MAX; points.len()];
    let mut all_members: Vec<u32> = Vec::with_capacity(points.len());
    let mut member_start = vec![0u32];
    let mut members: Vec<u32> = Vec::new();
    let mut start = 0;
    while start < points.len() {
        // A pixel's points are consecutive (a scan: a binary search over the rest of the
        // image missed the cache at every step, 5–9 ms of the Cornell box's 8 spp at 128²).
        let pixel = points[start].pixel;
        let end = points[start..]
            .iter()
            .position(|p| p.pixel != pixel)
            .map_or(points.len(), |n| start + n);
        for first in start..end {
            if row_of[first] != u32::MAX {
                continue;
            }
            members.clear();
            members.extend(
                (first..end)
                    .filter(|&i| row_of[i] == u32::MAX && same_surface(&points[first], &points[i]))
                    .map(|i| i as u32),
            );
            for &i in &members {
                row_of[i as usize] = rows.len() as u32;
            }
            all_members.extend_from_slice(&members);
            member_start.push(all_members.len() as u32);
            let (point, counted_on) = row(points, &members);
            rows.push(point);
            rep.push(counted_on);
        }
        start = end;
    }
    (rows.len() < points.len()).then(|| Merged {
        gather: GatherPoints {
            points: rows,
            emitted: gather.emitted.clone(),
            primary_rays: gather.primary_rays,
            spp: gather.spp,
        },
        row_of,
        rep,
        members: all_members,
        member_start,
    })
}

/// Which of `positions` (a merged row's points) to check first: `count` of them spread over
/// the row, each the farthest from `from` (the row's point) and from those already chosen
/// (ties: the first), as flags in the order of `positions`; all where there are at most
/// `count`. A straight shadow edge across the pixel that parts its points parts these too,
/// but for a corner it cuts off; a thin shadow (a slat's) may pass between them.
pub fn spread(positions: &[Vec3], from: Vec3, count: usize) -> Vec<bool> {
    if positions.len() <= count {
        return vec![true; positions.len()];
    }
    let mut chosen = vec![false; positions.len()];
    let mut gap: Vec<f32> = positions.iter().map(|p| p.distance_squared(from)).collect();
    for _ in 0..count {
        let mut best = None;
        for (i, &d) in gap.iter().enumerate() {
            if !chosen[i] && best.is_none_or(|(_, b)| d > b) {
                best = Some((i, d));
            }
        }
        let Some((i, _)) = best else { break };
        chosen[i] = true;
        let at = positions[i];
        for (g, p) in gap.iter_mut().zip(positions) {
            *g = g.min(p.distance_squared(at));
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(pixel: u32, position: Vec3, normal: Vec3, material: u32, prim: u32) -> GatherPoint {
        GatherPoint {
            position,
            normal,
            wo: Vec3::Z,
            material,
            prim,
            pixel,
            weight: 0.25,
            offset: 1e-6,
        }
    }

    fn gather(points: Vec<GatherPoint>) -> GatherPoints {
        GatherPoints {
            points,
            emitted: vec![Vec3::ZERO; 2],
            primary_rays: 8,
            spp: 4,
        }
    }

    #[test]
    fn a_pixel_merges_by_surface_and_keeps_its_weight() {
        let up = Vec3::Y;
        let g = gather(vec![
            // Pixel 0: three floor points on one triangle, one on the box's side.
            point(0, Vec3::new(0.0, 0.0, 0.0), up, 0, 7),
            point(0, Vec3::new(0.3, 0.0, 0.0), up, 0, 7),
            point(0, Vec3::new(0.0, 0.5, 0.0), Vec3::X, 0, 9),
            point(0, Vec3::new(0.6, 0.0, 0.3), up, 0, 7),
            // Pixel 1: a floor point, one of another material on the floor's plane, and one
            // on a parallel plane above it (a depth step).
            point(1, Vec3::new(1.0, 0.0, 0.0), up, 0, 8),
            point(1, Vec3::new(1.1, 0.0, 0.0), up, 1, 8),
            point(1, Vec3::new(1.2, 0.5, 0.0), up, 0, 3),
            point(1, Vec3::new(1.3, 0.0, 0.1), up, 0, 4),
        ]);
        let m = merge(&g).expect("pixel 0's floor points merge");
        assert_eq!(m.row_of, [0, 0, 1, 0, 2, 3, 4, 2]);
        assert_eq!(m.gather.points.len(), 5);
        let floor = &m.gather.points[0];
        assert_eq!(floor.weight, 0.75);
        // One triangle: the centroid.
        assert!((floor.position - Vec3::new(0.3, 0.0, 0.1)).length() < 1e-6);
        // Two triangles: the member nearest the centroid (of two, equally near: the first).
        assert_eq!(m.rep[2], 4);
        assert_eq!(m.gather.points[2].position, Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(m.gather.points[2].weight, 0.5);
        assert_eq!(m.gather.points[1].weight, 0.25);
        // Every point's weight is in exactly one row.
        let total: f32 = m.gather.points.iter().map(|p| p.weight).sum();
        assert_eq!(total, 2.0);
        // Each row lists its members, and every point is a member of its own row.
        assert_eq!(m.members_of(0), [0, 1, 3]);
        assert_eq!(m.members_of(2), [4, 7]);
        for r in 0..m.gather.points.len() {
            for &i in m.members_of(r) {
                assert_eq!(m.row_of[i as usize] as usize, r);
            }
        }
        assert_eq!(m.members.len(), 8);
    }

    #[test]
    fn one_point_per_pixel_merges_nothing() {
        let g = gather(vec![
            point(0, Vec3::ZERO, Vec3::Y, 0, 1),
            point(1, Vec3::ZERO, Vec3::Y, 0, 1),
        ]);
        assert!(merge(&g).is_none());
    }

    #[test]
    fn spread_picks_far_apart_points_first() {
        let p = |x: f32, y: f32| Vec3::new(x, y, 0.0);
        // A 2 × 4 grid of a pixel's points, the row's point at its centre.
        let points = [
            p(0.0, 0.0),
            p(1.0, 0.0),
            p(2.0, 0.0),
            p(3.0, 0.0),
            p(0.0, 1.0),
            p(1.0, 1.0),
            p(2.0, 1.0),
            p(3.0, 1.0),
        ];
        let chosen = spread(&points, p(1.5, 0.5), 3);
        // The corners, each 2.5 (squared) from the row's point: (0, 0), the first of four;
        // then (3, 0) and (3, 1) are still 2.5 from the row's point, the nearest seen: the
        // first; then (0, 1) and (3, 1) are each 1 from a chosen corner: the first.
        assert_eq!(
            chosen,
            [true, false, false, true, true, false, false, false]
        );
        // Fewer points than the count: all.
        assert_eq!(spread(&points[..2], p(0.0, 0.0), 3), [true, true]);
        // A point at the row's own place is never first, and NaN-free inputs choose exactly
        // `count`.
        let chosen = spread(&points, p(0.0, 0.0), 4);
        assert!(!chosen[0]);
        assert_eq!(chosen.iter().filter(|&&c| c).count(), 4);
    }
}
