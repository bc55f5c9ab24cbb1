//! Ray tracing back ends behind one batched [`Tracer`] trait.
//!
//! Both back ends see the same triangle arrays of a [`Scene`] and answer the same two queries on
//! our own [`Ray`] and [`Hit`] types:
//!
//! - `intersect`: the closest hit in the ray's interval `(tnear, tfar]`,
//! - `occluded`: whether anything lies in `(tnear, tfar]`.
//!
//! The interval is half open at the origin, as in Embree's fast triangle test. Each back end
//! enforces it: Embree's robust test (which we use) is closed at `tnear`, so the Embree layer
//! moves `tnear` up by one float when it measures that; obvhs is inclusive at both ends, so its
//! layer moves `tfar` up by one float and rejects `t ≤ tnear` itself. A hit exactly at `tfar`
//! counts on both back ends and a hit exactly at `tnear` on neither.
//! Rays are built by the one offset policy in [`crate::offset`], so neither back end offsets.
//!
//! The back end is chosen at run time ([`Backend`]), so that one binary can trace the same rays
//! on both and compare them ([`crate::verify::crosscheck`]).

pub mod bvh;
#[cfg(feature = "embree")]
pub mod embree;

use glam::Vec3;

use crate::error::Error;
use crate::scene::Scene;

/// A ray with the interval `(tnear, tfar]` in units of `dir`'s length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Lower bound of the interval, excluded.
    pub tnear: f32,
    /// Direction; need not be normalised, but must be finite and non-zero.
    pub dir: Vec3,
    /// Upper bound of the interval, included; may be `f32::INFINITY`.
    pub tfar: f32,
}

impl Ray {
    /// A ray over `(tnear, tfar]`.
    pub fn new(origin: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> Self {
        Self {
            origin,
            tnear,
            dir,
            tfar,
        }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// The closest hit of a ray, or a miss.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit; `f32::INFINITY` on a miss.
    pub t: f32,
    /// Index of the hit triangle in [`Scene::triangles`]; [`Hit::NONE`] on a miss.
    pub prim: u32,
    /// Barycentric coordinate of the triangle's second vertex (Embree's `u`).
    pub u: f32,
    /// Barycentric coordinate of the triangle's third vertex (Embree's `v`).
    pub v: f32,
}

impl Hit {
    /// The primitive id of a miss.
    pub const NONE: u32 = u32::MAX;
    /// A miss.
    pub const MISS: Hit = Hit {
        t: f32::INFINITY,
        prim: Hit::NONE,
        u: 0.0,
        v: 0.0,
    };

    /// Whether the ray hit a triangle.
    pub fn is_hit(&self) -> bool {
        self.prim != Hit::NONE
    }
}

impl Default for Hit {
    fn default() -> Self {
        Hit::MISS
    }
}

/// A ray tracer over one immutable scene, safe to share between threads.
///
/// Calls are batched: callers pass slices of rays (typically 64–1024) and get one answer per ray.
/// The calls are infallible; every error is reported when the tracer is built.
pub trait Tracer: Send + Sync {
    /// Which back end this is.
    fn backend(&self) -> Backend;
    /// Closest hit of every ray. `hits.len()` must equal `rays.len()`.
    fn intersect(&self, rays: &[Ray], hits: &mut [Hit]);
    /// Whether anything blocks each ray in its interval. `occluded.len()` must equal `rays.len()`.
    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]);
}

/// The ray tracing back end, chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// Intel Embree (system library, through bindgen).
    Embree,
    /// The pure-Rust compressed wide BVH of the obvhs crate.
    Bvh,
}

impl Backend {
    /// Every back end, Embree first.
    pub const ALL: [Backend; 2] = [Backend::Embree, Backend::Bvh];

    /// The back ends this build has, Embree first.
    pub fn available() -> Vec<Backend> {
        Backend::ALL
            .into_iter()
            .filter(|b| *b == Backend::Bvh || cfg!(feature = "embree"))
            .collect()
    }

    /// The default: Embree when built with it, else the BVH.
    pub fn default_available() -> Backend {
        if cfg!(feature = "embree") {
            Backend::Embree
        } else {
            Backend::Bvh
        }
    }

    /// The back end's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Embree => "embree",
            Backend::Bvh => "bvh",
        }
    }

    /// What it is, for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            Backend::Embree => "the system's Embree 3 or 4",
            Backend::Bvh => "the pure-Rust obvhs CWBVH",
        }
    }

    /// Other names it goes by.
    pub fn aliases(self) -> &'static [&'static str] {
        match self {
            Backend::Embree => &[],
            Backend::Bvh => &["obvhs"],
        }
    }
}

crate::choice::named_choice!(Backend, "back end");

/// Build the tracer of `backend` over `scene`.
///
/// Fails when the back end was not compiled in or when it reports an error while building.
pub fn build(backend: Backend, scene: &Scene) -> Result<Box<dyn Tracer>, Error> {
    match backend {
        #[cfg(feature = "embree")]
        Backend::Embree => Ok(Box::new(embree::EmbreeTracer::new(scene)?)),
        #[cfg(not(feature = "embree"))]
        Backend::Embree => Err(Error::BackendUnavailable(
            "this build has no Embree: rebuild with the default feature 'embree' \
             (needs `apt-get install -y libembree-dev libclang-dev`)"
                .into(),
        )),
        Backend::Bvh => Ok(Box::new(bvh::BvhTracer::new(scene)?)),
    }
}
