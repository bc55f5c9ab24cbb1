//! Identical-visibility verification: trace the rays of a real render on two back ends and
//! compare them ray by ray.
//!
//! The rays are those of a brute-force render made with the first back end: the primary rays,
//! the rays between light-path vertices of VPL generation, and every shadow ray of the gather.
//! Each disagreement is re-tested in f64 against the triangle a back end reported, and judged
//! by how far that hit is from deciding differently, in scene units, against [`error_bound`]:
//!
//! - **shared edge**: both back ends stop the ray at the same point, up to the bound, on an edge
//!   the two triangles they name share (a camera ray along a seam): no disagreement on
//!   visibility, so not limited;
//! - **edge graze**: the ray passes within the bound of an edge of the triangle (inside or
//!   out; the distance between the ray's line and the edge's, which for a grazing ray is far
//!   less than the distance in the plane), or both reported triangles are hit at the same
//!   point, each on one of its edges;
//! - **interval endpoint**: the hit is within the bound of the ray's `tnear` or `tfar` end,
//!   measured across the triangle's plane;
//! - **unexplained**: anything else — a back end reporting a triangle the ray misses by more
//!   than the bound, missing one it hits by more than the bound inside, or disagreeing on the
//!   `t` of the same triangle — which is a bug in one of the back ends or in our layers.
//!
//! ## The error bound
//!
//! Both back ends test in f32 after moving the triangle to the ray's origin (Embree's robust
//! test shears it onto the ray as well). Moving and shearing round each coordinate once or
//! twice, by at most u · (|v| + |o|) and u · t (u = 2⁻²⁴, v a vertex, o the origin, t the
//! distance along the ray); the edge functions of the projected triangle, products of
//! coordinates no larger than the triangle, add a few u of its size, itself at most twice its
//! largest coordinate. So a test decides the side of an edge or plane correctly once the point
//! is farther from it than a few u · (M + t), M the largest coordinate magnitude of the origin
//! and vertices. [`error_bound`] is [`TEST_ERROR_ULPS`] = 32 such units, generous for both
//! back ends together, and scale-free: the same multiple at the Cornell box's 1/100000 scale
//! as at full size. The ray offset ([`crate::offset::OFFSET_ULPS`] = 256) is eight times as
//! large, so a self-intersection through a too-small offset is never excused.
//!
//! Explained disagreements other than shared edges may be at most [`MAX_EXPLAINED_SHARE`] of
//! the rays.

use std::sync::Mutex;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::accel::{Hit, Ray, Tracer};
use crate::camera::Camera;
use crate::gather;
use crate::scene::Scene;
use crate::shading::{self, Shading};
use crate::vpl;

/// The error bound of an f32 ray–triangle test, in units of u · (M + t) (module docs).
pub const TEST_ERROR_ULPS: f64 = 32.0;

/// Largest share of all rays that may disagree (explained) for the check to pass.
pub const MAX_EXPLAINED_SHARE: f64 = 1e-5;

/// The kinds of rays compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Camera rays (closest hit).
    Primary,
    /// Rays between light-path vertices (closest hit).
    VplPath,
    /// Shadow rays of the gather (occlusion).
    Shadow,
}

impl Category {
    /// Name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Category::Primary => "primary",
            Category::VplPath => "vpl path",
            Category::Shadow => "shadow",
        }
    }
}

/// How a disagreement was explained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Both back ends stop the ray at the same point, on an edge the two triangles share:
    /// either triangle is right, and visibility is the same.
    SharedEdge,
    /// Near an edge: rounding may go either way.
    EdgeGraze,
    /// At an end of the ray's interval: rounding may go either way.
    Endpoint,
    /// No explanation.
    Unexplained,
}

/// One disagreement, for the report.
#[derive(Clone, Debug, Serialize)]
pub struct Disagreement {
    /// Ray category.
    pub category: Category,
    /// The ray.
    pub origin: [f32; 3],
    /// Its direction.
    pub dir: [f32; 3],
    /// Its interval.
    pub interval: [f32; 2],
    /// What the first back end said (prim id or occluded as 0/1; u32::MAX = miss).
    pub first: u32,
    /// What the second back end said.
    pub second: u32,
    /// The verdict.
    pub verdict: Verdict,
    /// Smallest distance (scene units, f64) of the hit from an edge among the triangles
    /// involved.
    pub edge_distance: f64,
}

/// Counts of one category.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CategoryCounts {
    /// Rays compared.
    pub rays: u64,
    /// Rays on which the back ends agree.
    pub agree: u64,
    /// Rays both stop at one point on an edge two triangles share, each naming its own.
    pub shared_edge: u64,
    /// Disagreements explained as edge grazes.
    pub edge_graze: u64,
    /// Disagreements explained as hits at an end of the interval.
    pub endpoint: u64,
    /// Disagreements without explanation.
    pub unexplained: u64,
}

/// The result of a cross-check.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Back end names, first and second.
    pub backends: [String; 2],
    /// Per category: primary, VPL path, shadow.
    pub categories: Vec<(Category, CategoryCounts)>,
    /// Up to 50 disagreements, unexplained ones first.
    pub examples: Vec<Disagreement>,
}

impl Report {
    /// All rays compared.
    pub fn rays(&self) -> u64 {
        self.categories.iter().map(|(_, c)| c.rays).sum()
    }
    /// All unexplained disagreements.
    pub fn unexplained(&self) -> u64 {
        self.categories.iter().map(|(_, c)| c.unexplained).sum()
    }
    /// Rays stopped on a shared edge, each back end naming another of its triangles.
    pub fn shared_edges(&self) -> u64 {
        self.categories.iter().map(|(_, c)| c.shared_edge).sum()
    }
    /// All explained disagreements but shared edges (which are no disagreement on visibility).
    pub fn explained(&self) -> u64 {
        self.categories
            .iter()
            .map(|(_, c)| c.edge_graze + c.endpoint)
            .sum()
    }
    /// Whether the back ends count as giving identical visibility: no unexplained
    /// disagreement, and explained ones at most [`MAX_EXPLAINED_SHARE`] of the rays.
    pub fn passed(&self) -> bool {
        self.unexplained() == 0
            && self.explained() as f64 <= MAX_EXPLAINED_SHARE * self.rays() as f64
    }

    /// A plain-text table.
    pub fn table(&self) -> String {
        let row = |name: &str, n: &CategoryCounts| {
            format!(
                "{name:<10} {:>12} {:>12} {:>11} {:>11} {:>9} {:>12}\n",
                n.rays, n.agree, n.shared_edge, n.edge_graze, n.endpoint, n.unexplained
            )
        };
        let mut s = format!(
            "{:<10} {:>12} {:>12} {:>11} {:>11} {:>9} {:>12}\n",
            "rays", "traced", "agree", "shared edge", "edge graze", "endpoint", "unexplained"
        );
        let mut total = Tally::default();
        for (c, n) in &self.categories {
            s += &row(c.name(), n);
            total = total.merge(Tally {
                counts: n.clone(),
                examples: Vec::new(),
            });
        }
        s += &row("total", &total.counts);
        s
    }
}

/// What to trace.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Gather points per pixel.
    pub spp: u32,
}

/// A tracer that records every ray it traces (for the VPL-path rays).
struct Recorder<'a> {
    inner: &'a dyn Tracer,
    rays: Mutex<Vec<Ray>>,
}

impl Tracer for Recorder<'_> {
    fn backend(&self) -> crate::accel::Backend {
        self.inner.backend()
    }
    fn intersect(&self, rays: &[Ray], hits: &mut [Hit]) {
        self.rays
            .lock()
            .expect("recorder lock")
            .extend_from_slice(rays);
        self.inner.intersect(rays, hits);
    }
    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        self.rays
            .lock()
            .expect("recorder lock")
            .extend_from_slice(rays);
        self.inner.occluded(rays, occluded);
    }
}

/// Where a triangle a back end reported stands in an f64 re-test of the ray.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Standing {
    /// Hit farther than the error bound inside every edge and inside the interval.
    Inside,
    /// Hit within the error bound of an edge (inside or out), inside the interval.
    Graze,
    /// Hit (up to the bound) within the bound of `tnear` or `tfar`.
    Endpoint,
    /// Not hit: outside an edge by more than the bound, or outside the interval.
    Miss,
}

/// The f64 re-test of one triangle against a ray.
#[derive(Clone, Copy, Debug)]
struct Retest {
    /// Ray parameter of the plane hit, in units of the ray's direction.
    t: f64,
    /// Signed distance of the ray from the nearest edge, in scene units (negative outside the
    /// triangle): the distance between the ray's line and the edge's line.
    edge: f64,
    /// How far the plane hit moves across the plane per unit of `t`: |n · dir|.
    across: f64,
    /// [`error_bound`] at this hit.
    bound: f64,
}

/// The largest error, in scene units, of an f32 test of a triangle with vertices `v` against
/// a ray from `origin`, at distance `distance` along it (module docs).
pub fn error_bound(origin: Vec3, v: &[Vec3; 3], distance: f64) -> f64 {
    let magnitude = [origin, v[0], v[1], v[2]]
        .iter()
        .map(|p| p.abs().max_element())
        .fold(0.0f32, f32::max) as f64;
    TEST_ERROR_ULPS * (f32::EPSILON as f64 / 2.0) * (magnitude + distance.abs())
}

/// Re-test triangle `prim` against `ray` in f64; `None` when the ray is parallel to its plane.
fn retest(scene: &Scene, prim: u32, ray: &Ray) -> Option<Retest> {
    let tri = scene.triangle(prim);
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    let normal = (b - a).cross(c - a);
    let twice_area = normal.length();
    let denom = normal.dot(d);
    if denom == 0.0 {
        return None;
    }
    let t = normal.dot(a - o) / denom;
    let p = o + d * t;
    let n = normal / twice_area;
    // Per edge: which side the plane hit is on, and how far the ray passes from the edge's
    // line (what a test in the ray's frame decides on; for a grazing ray much less than the
    // distance in the plane). An edge parallel to the ray: the distance in the plane.
    let edge = [(a, b), (b, c), (c, a)]
        .iter()
        .map(|&(x, y)| {
            let e = y - x;
            let in_plane = e.cross(p - x).dot(n) / e.length();
            let w = e.cross(d);
            let across_ray = if w.length_squared() > 0.0 {
                w.dot(x - o).abs() / w.length()
            } else {
                in_plane.abs()
            };
            across_ray.min(in_plane.abs()).copysign(in_plane)
        })
        .fold(f64::INFINITY, f64::min);
    Some(Retest {
        t,
        edge,
        across: n.dot(d).abs(),
        bound: error_bound(ray.origin, &tri, t * d.length()),
    })
}

/// The standing of `prim` on `ray`, with its f64 `t` and its distance from the nearest edge.
fn standing(scene: &Scene, prim: u32, ray: &Ray) -> (Standing, f64, f64) {
    let Some(r) = retest(scene, prim, ray) else {
        return (Standing::Miss, f64::INFINITY, f64::INFINITY);
    };
    let (lo, hi) = (ray.tnear as f64, ray.tfar as f64);
    // How far the hit is from an end of the interval, across the plane (where rounding acts).
    let near_end = |end: f64| (r.t - end).abs() * r.across <= r.bound;
    let standing = if r.edge < -r.bound {
        Standing::Miss
    } else if near_end(lo) || (hi.is_finite() && near_end(hi)) {
        Standing::Endpoint
    } else if r.t <= lo || r.t > hi {
        Standing::Miss
    } else if r.edge <= r.bound {
        Standing::Graze
    } else {
        Standing::Inside
    };
    (standing, r.t, r.edge.abs())
}

/// Whether the hits at `ta` on `a` and `tb` on `b` are one point up to the error bound.
fn same_point(scene: &Scene, ray: &Ray, a: &Hit, b: &Hit, ta: f64, tb: f64) -> bool {
    let length = ray.dir.as_dvec3().length();
    let bound = |h: &Hit, t: f64| error_bound(ray.origin, &scene.triangle(h.prim), t * length);
    (ta - tb).abs() * length <= bound(a, ta).max(bound(b, tb))
}

fn share_edge(scene: &Scene, p: u32, q: u32) -> bool {
    let a = scene.triangle(p);
    let b = scene.triangle(q);
    a.iter().filter(|v| b.contains(v)).count() >= 2
}

fn excuse(s: Standing) -> Verdict {
    match s {
        Standing::Graze => Verdict::EdgeGraze,
        Standing::Endpoint => Verdict::Endpoint,
        Standing::Inside | Standing::Miss => Verdict::Unexplained,
    }
}

/// Classify two closest hits of `ray` that differ: `(verdict, edge distance)`.
fn classify_hits(scene: &Scene, ray: &Ray, a: &Hit, b: &Hit) -> (Verdict, f64) {
    let judge = |h: &Hit| h.is_hit().then(|| standing(scene, h.prim, ray));
    let (sa, sb) = (judge(a), judge(b));
    let distance = [sa, sb]
        .iter()
        .flatten()
        .map(|s| s.2)
        .fold(f64::INFINITY, f64::min);
    // A back end that reports a triangle the ray does not hit is wrong.
    if [sa, sb].iter().flatten().any(|s| s.0 == Standing::Miss) {
        return (Verdict::Unexplained, distance);
    }
    if a.prim == b.prim {
        // The same triangle at a different t.
        return (Verdict::Unexplained, distance);
    }
    let verdict = match (sa, sb) {
        (Some(x), Some(y)) if same_point(scene, ray, a, b, x.1, y.1) => {
            // Two triangles at one depth: on an edge they share, or on the edge of each.
            let on_edges = x.0 != Standing::Inside && y.0 != Standing::Inside;
            if on_edges && share_edge(scene, a.prim, b.prim) {
                Verdict::SharedEdge
            } else if on_edges && x.0 == y.0 {
                excuse(x.0)
            } else {
                Verdict::Unexplained
            }
        }
        // Otherwise the nearer report is a triangle the other back end missed.
        (Some(x), Some(y)) => excuse(if x.1 < y.1 { x.0 } else { y.0 }),
        (Some(x), None) | (None, Some(x)) => excuse(x.0),
        (None, None) => Verdict::Unexplained,
    };
    (verdict, distance)
}

/// Classify an occlusion disagreement, given the closest hit of the back end that found the
/// ray blocked: the other missed that blocker.
fn classify_occlusion(scene: &Scene, ray: &Ray, blocker: &Hit) -> (Verdict, f64) {
    if !blocker.is_hit() {
        // Occluded, but its own closest-hit query finds nothing: inconsistent.
        return (Verdict::Unexplained, f64::INFINITY);
    }
    let (s, _, distance) = standing(scene, blocker.prim, ray);
    (excuse(s), distance)
}

#[derive(Default)]
struct Tally {
    counts: CategoryCounts,
    examples: Vec<Disagreement>,
}

impl Tally {
    fn merge(mut self, other: Tally) -> Tally {
        self.counts.rays += other.counts.rays;
        self.counts.agree += other.counts.agree;
        self.counts.shared_edge += other.counts.shared_edge;
        self.counts.edge_graze += other.counts.edge_graze;
        self.counts.endpoint += other.counts.endpoint;
        self.counts.unexplained += other.counts.unexplained;
        self.examples.extend(other.examples);
        self.examples.truncate(200);
        self
    }

    fn disagree(
        &mut self,
        category: Category,
        ray: &Ray,
        first: u32,
        second: u32,
        verdict: (Verdict, f64),
    ) {
        match verdict.0 {
            Verdict::SharedEdge => self.counts.shared_edge += 1,
            Verdict::EdgeGraze => self.counts.edge_graze += 1,
            Verdict::Endpoint => self.counts.endpoint += 1,
            Verdict::Unexplained => self.counts.unexplained += 1,
        }
        if self.examples.len() < 200 {
            self.examples.push(Disagreement {
                category,
                origin: ray.origin.to_array(),
                dir: ray.dir.to_array(),
                interval: [ray.tnear, ray.tfar],
                first,
                second,
                verdict: verdict.0,
                edge_distance: verdict.1,
            });
        }
    }
}

/// Compare closest hits of `rays` on both tracers.
fn compare_hits(
    scene: &Scene,
    a: &dyn Tracer,
    b: &dyn Tracer,
    rays: &[Ray],
    category: Category,
) -> Tally {
    rays.par_chunks(1024)
        .map(|chunk| {
            let mut ha = vec![Hit::MISS; chunk.len()];
            let mut hb = vec![Hit::MISS; chunk.len()];
            a.intersect(chunk, &mut ha);
            b.intersect(chunk, &mut hb);
            let mut tally = Tally::default();
            tally.counts.rays = chunk.len() as u64;
            for ((ray, x), y) in chunk.iter().zip(&ha).zip(&hb) {
                // The same triangle (or both missing) at the same t, up to f32 rounding.
                let same_t = !x.is_hit() || (x.t - y.t).abs() <= 1e-4 * x.t.abs().max(y.t.abs());
                if x.prim == y.prim && same_t {
                    tally.counts.agree += 1;
                } else {
                    let v = classify_hits(scene, ray, x, y);
                    tally.disagree(category, ray, x.prim, y.prim, v);
                }
            }
            tally
        })
        .reduce(Tally::default, Tally::merge)
}

/// Compare occlusion of `rays` on both tracers.
fn compare_occlusion(scene: &Scene, a: &dyn Tracer, b: &dyn Tracer, rays: &[Ray]) -> Tally {
    let mut oa = vec![false; rays.len()];
    let mut ob = vec![false; rays.len()];
    a.occluded(rays, &mut oa);
    b.occluded(rays, &mut ob);
    let mut tally = Tally::default();
    tally.counts.rays = rays.len() as u64;
    for (i, ray) in rays.iter().enumerate() {
        if oa[i] == ob[i] {
            tally.counts.agree += 1;
            continue;
        }
        // The back end that found the ray blocked names the blocker: its closest hit.
        let mut h = [Hit::MISS; 1];
        let blocked_by = if oa[i] { a } else { b };
        blocked_by.intersect(std::slice::from_ref(ray), &mut h);
        let v = classify_occlusion(scene, ray, &h[0]);
        tally.disagree(Category::Shadow, ray, oa[i] as u32, ob[i] as u32, v);
    }
    tally
}

/// Cross-check `first` against `second` on the rays of a brute-force render of `scene`.
pub fn run(scene: &Scene, first: &dyn Tracer, second: &dyn Tracer, options: &Options) -> Report {
    // Primary rays, and the gather points they give on the first back end.
    let camera = Camera::new(&scene.camera);
    let primary: Vec<Ray> = gather::primary_rays(&camera, options.spp, scene.seed)
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    let primary_tally = compare_hits(scene, first, second, &primary, Category::Primary);
    let points = gather::generate(scene, first, options.spp, scene.seed);

    // Light-path rays, as VPL generation on the first back end traces them.
    let recorder = Recorder {
        inner: first,
        rays: Mutex::new(Vec::new()),
    };
    let vpls = vpl::generate(scene, &recorder, &scene.vpl, scene.seed);
    let mut path_rays = recorder.rays.into_inner().expect("recorder lock");
    // Threads record in any order; sort so that reports list examples in a stable order.
    path_rays.sort_by_key(|r| [r.origin, r.dir].map(|v: Vec3| v.to_array().map(f32::to_bits)));
    let path_tally = compare_hits(scene, first, second, &path_rays, Category::VplPath);

    // Every shadow ray of the brute-force gather.
    let shading = Shading::new(scene, first);
    let shadow_tally = points
        .points
        .par_iter()
        .map(|gp| {
            let m = &scene.materials[gp.material as usize];
            let rays: Vec<Ray> = shading::row(gp, m, &vpls.vpls, shading.d_min2)
                .map(|(_, ray)| ray)
                .collect();
            compare_occlusion(scene, first, second, &rays)
        })
        .reduce(Tally::default, Tally::merge);

    let mut examples = Vec::new();
    let mut categories = Vec::new();
    for (c, t) in [
        (Category::Primary, primary_tally),
        (Category::VplPath, path_tally),
        (Category::Shadow, shadow_tally),
    ] {
        examples.extend(t.examples);
        categories.push((c, t.counts));
    }
    examples.sort_by_key(|d| (d.verdict != Verdict::Unexplained, d.category as u8));
    examples.truncate(50);
    Report {
        backends: [
            first.backend().name().into(),
            second.backend().name().into(),
        ],
        categories,
        examples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::bvh::BvhTracer;
    use crate::scene::{CameraSettings, Material, Mesh, PointLight, SceneBuilder};

    fn quad_scene() -> Scene {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        SceneBuilder::new(
            "quad",
            CameraSettings {
                position: Vec3::new(0.5, 0.5, 2.0),
                target: Vec3::new(0.5, 0.5, 0.0),
                up: Vec3::Y,
                fov_y_deg: 60.0,
                width: 16,
                height: 16,
                emission_spp: 1,
            },
        )
        .mesh(Mesh {
            source: "quad".into(),
            positions,
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            material_of: vec![0, 0],
            materials: vec![Material::default_diffuse()],
        })
        .point_light(PointLight {
            position: Vec3::new(0.5, 0.5, 1.0),
            intensity: Vec3::ONE,
        })
        .build()
        .unwrap()
    }

    #[test]
    fn classification_of_disagreements() {
        let s = quad_scene();
        let down = Vec3::new(0.0, 0.0, -1.0);
        let hit = |prim: u32, t: f32| Hit {
            t,
            prim,
            u: 0.0,
            v: 0.0,
        };
        // On the diagonal shared by the two triangles: either answer is right.
        let on_edge = Ray::new(Vec3::new(0.3, 0.3, 1.0), down, 0.0, 5.0);
        assert_eq!(
            classify_hits(&s, &on_edge, &hit(0, 1.0), &hit(1, 1.0)).0,
            Verdict::SharedEdge
        );
        assert_eq!(
            classify_hits(&s, &on_edge, &hit(0, 1.0), &Hit::MISS).0,
            Verdict::EdgeGraze
        );
        // Well inside triangle 0: missing it, or naming its neighbour, is wrong.
        let inside = Ray::new(Vec3::new(0.8, 0.2, 1.0), down, 0.0, 5.0);
        let (v, d) = classify_hits(&s, &inside, &hit(0, 1.0), &Hit::MISS);
        assert_eq!(v, Verdict::Unexplained);
        assert!((d - 0.2).abs() < 1e-6, "{d}");
        assert_eq!(
            classify_hits(&s, &inside, &hit(0, 1.0), &hit(1, 1.0)).0,
            Verdict::Unexplained
        );
        // The same triangle at a different t.
        assert_eq!(
            classify_hits(&s, &inside, &hit(0, 1.0), &hit(0, 1.5)).0,
            Verdict::Unexplained
        );
        // Within 1e-6 of the outer edge y = 0, inside the bound 32 u (1 + 1) ≈ 3.8e-6 …
        let near = Ray::new(Vec3::new(0.5, 1e-6, 1.0), down, 0.0, 5.0);
        assert_eq!(
            classify_hits(&s, &near, &Hit::MISS, &hit(0, 1.0)).0,
            Verdict::EdgeGraze
        );
        // … but not 1e-5 inside it, nor 1e-5 outside.
        for y in [1e-5, -1e-5] {
            let r = Ray::new(Vec3::new(0.5, y, 1.0), down, 0.0, 5.0);
            assert_eq!(
                classify_hits(&s, &r, &Hit::MISS, &hit(0, 1.0)).0,
                Verdict::Unexplained,
                "{y}"
            );
        }
        // A hit exactly at tfar, well inside the triangle: an endpoint.
        let to_plane = Ray::new(Vec3::new(0.8, 0.2, 1.0), down, 0.0, 1.0);
        assert_eq!(
            classify_occlusion(&s, &to_plane, &hit(0, 1.0)).0,
            Verdict::Endpoint
        );
        // Blocked by a triangle well inside the interval: the other back end is wrong.
        assert_eq!(
            classify_occlusion(&s, &inside, &hit(0, 1.0)).0,
            Verdict::Unexplained
        );
        // "Blocked" with no blocker to show for it.
        assert_eq!(
            classify_occlusion(&s, &inside, &Hit::MISS).0,
            Verdict::Unexplained
        );
    }

    #[test]
    fn the_error_bound_scales_with_the_scene() {
        // The same near-edge hit, 1e-6 of the scene's size from the edge, at three scales.
        for scale in [1e-5f32, 1.0, 1e5] {
            let mut s = quad_scene();
            for p in &mut s.positions {
                *p *= scale;
            }
            let hit = Hit {
                t: scale,
                prim: 0,
                u: 0.0,
                v: 0.0,
            };
            let down = Vec3::new(0.0, 0.0, -1.0);
            let graze = Ray::new(Vec3::new(0.5, 1e-6, 1.0) * scale, down, 0.0, 5.0 * scale);
            let inside = Ray::new(Vec3::new(0.5, 1e-4, 1.0) * scale, down, 0.0, 5.0 * scale);
            assert_eq!(
                classify_hits(&s, &graze, &Hit::MISS, &hit).0,
                Verdict::EdgeGraze
            );
            assert_eq!(
                classify_hits(&s, &inside, &Hit::MISS, &hit).0,
                Verdict::Unexplained
            );
        }
    }

    /// A tracer that is wrong on purpose: it misses every ray heading towards +x.
    struct Tilted(BvhTracer);
    impl Tracer for Tilted {
        fn backend(&self) -> crate::accel::Backend {
            crate::accel::Backend::Bvh
        }
        fn intersect(&self, rays: &[Ray], hits: &mut [Hit]) {
            self.0.intersect(rays, hits);
            for (r, h) in rays.iter().zip(hits) {
                if r.dir.x > 0.1 {
                    *h = Hit::MISS;
                }
            }
        }
        fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
            self.0.occluded(rays, occluded);
        }
    }

    #[test]
    fn same_backend_agrees_and_a_broken_one_is_caught() {
        let s = quad_scene();
        let a = BvhTracer::new(&s).unwrap();
        let b = BvhTracer::new(&s).unwrap();
        let r = run(&s, &a, &b, &Options { spp: 1 });
        assert!(r.passed(), "{}", r.table());
        assert_eq!(r.categories[0].1.rays, 256);
        assert_eq!(r.explained() + r.unexplained(), 0);
        // Naming the wrong triangle of the quad is caught, though both are at the same depth.
        struct Neighbour(BvhTracer);
        impl Tracer for Neighbour {
            fn backend(&self) -> crate::accel::Backend {
                crate::accel::Backend::Bvh
            }
            fn intersect(&self, rays: &[Ray], hits: &mut [Hit]) {
                self.0.intersect(rays, hits);
                for h in hits.iter_mut().filter(|h| h.is_hit()) {
                    h.prim ^= 1;
                }
            }
            fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
                self.0.occluded(rays, occluded);
            }
        }
        let r = run(
            &s,
            &a,
            &Neighbour(BvhTracer::new(&s).unwrap()),
            &Options { spp: 1 },
        );
        let primary = &r.categories[0].1;
        // About 36 camera rays hit the quad; the few near its diagonal are rightly excused.
        assert!(
            primary.unexplained >= 20 && primary.unexplained > 4 * primary.edge_graze,
            "{}",
            r.table()
        );
        let broken = Tilted(BvhTracer::new(&s).unwrap());
        let r = run(&s, &a, &broken, &Options { spp: 1 });
        assert!(!r.passed());
        let primary = &r.categories[0].1;
        assert!(
            primary.unexplained >= 5 && primary.agree > 200,
            "{}",
            r.table()
        );
        assert!(r.categories[1].1.unexplained > 100, "{}", r.table());
    }
}
