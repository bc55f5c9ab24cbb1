//! Gathering methods: which entries of the lighting matrix get a shadow ray.
//!
//! Every method reads the same [`Context`] (scene, tracer, gather points, VPLs, shading
//! constants) and returns the same [`MethodOutput`] (radiance per gather point, shadow rays per
//! gather point, phase timings, diagnostics). They all shade with [`crate::shading`], so two
//! methods differ only in the entries they trace and how they estimate the rest.

pub mod brute_force;
pub mod column_clustering;
pub mod lightcuts;
pub mod lightslice;
pub mod md_lightcuts;
pub mod mrcs;
pub mod path_tracer;
pub mod refine;
pub mod sampling_recovery;
pub mod slicing;

use glam::Vec3;

use crate::accel::Tracer;
use crate::config::RenderSettings;
use crate::error::{Error, Result};
use crate::gather::GatherPoints;
use crate::light_tree::LightTree;
use crate::progress::Progress;
use crate::scene::Scene;
use crate::shading::Shading;
use crate::stats::Phase;
use crate::vpl::Vpl;

/// What a method reads.
pub struct Context<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The ray tracer.
    pub tracer: &'a dyn Tracer,
    /// The rows of the lighting matrix.
    pub gather: &'a GatherPoints,
    /// The columns (empty for a method that needs none, [`Method::needs_vpls`]).
    pub vpls: &'a [Vpl],
    /// The light tree over `vpls`, for methods that asked for one ([`Method::needs_tree`]).
    pub tree: Option<&'a LightTree>,
    /// `d_min²` and the ray offset.
    pub shading: Shading,
    /// Seed of the method's random streams.
    pub seed: u64,
    /// Progress reporting.
    pub progress: &'a Progress,
}

impl Context<'_> {
    /// The light tree; an error for a method that did not ask for one.
    pub fn tree(&self) -> Result<&LightTree> {
        self.tree
            .ok_or_else(|| Error::Param("internal: this method needs the light tree".into()))
    }
}

/// What a method returns.
#[derive(Clone, Debug, Default)]
pub struct MethodOutput {
    /// Reflected radiance at each gather point (not yet weighted into pixels).
    pub radiance: Vec<Vec3>,
    /// Shadow rays traced for each gather point, including any rays spent on shared work
    /// (attributed to the gather points that work served).
    pub shadow_rays: Vec<u32>,
    /// Of the rays in `shadow_rays`, those that built reduced matrices (LightSlice's seed rows,
    /// MRCS's rows); 0 for methods without.
    pub matrix_rays: u64,
    /// For cut methods, the number of (gather, light) pairs in each gather point's cut (a
    /// pixel-wide cut is counted on the pixel's first gather point); empty otherwise.
    pub cut_size: Vec<u32>,
    /// For methods that group gather points (slices), each point's group; empty otherwise.
    pub point_labels: Vec<u32>,
    /// Groups flagged as failed (and repaired).
    pub flagged_labels: Vec<u32>,
    /// The method's steps and their wall-clock seconds, in order.
    pub phases: Vec<Phase>,
    /// What the method reports about its own work.
    pub diagnostics: Diagnostics,
}

/// What a method reports about its own work, for the stats JSON (each method's own struct,
/// written as that struct's fields).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum Diagnostics {
    /// Nothing to report (brute force).
    #[default]
    None,
    /// Lightcuts and Multidimensional Lightcuts.
    Cuts(lightcuts::CutReport),
    /// Matrix sampling-and-recovery.
    SamplingRecovery(Box<sampling_recovery::Report>),
    /// LightSlice.
    LightSlice(lightslice::Report),
    /// Matrix Row-Column Sampling.
    Mrcs(mrcs::Report),
    /// The path tracer.
    Path(path_tracer::Report),
}

impl Diagnostics {
    /// The report of a frame from those of its tiles, given with each tile's gather points:
    /// counts summed, slices and rows listed in tile order, means over every slice (or gather
    /// point), the parameters of the first tile. `None` for no tiles.
    pub fn merge(tiles: Vec<(Diagnostics, usize)>) -> Diagnostics {
        let mut it = tiles.into_iter();
        let Some((first, first_points)) = it.next() else {
            return Diagnostics::None;
        };
        it.fold((first, first_points), combine).0
    }
}

/// Two reports (each with its gather points) as one.
fn combine((a, na): (Diagnostics, usize), (b, nb): (Diagnostics, usize)) -> (Diagnostics, usize) {
    let merged = match (a, b) {
        (Diagnostics::Cuts(mut x), Diagnostics::Cuts(y)) => {
            x.capped_cuts += y.capped_cuts;
            Diagnostics::Cuts(x)
        }
        (Diagnostics::SamplingRecovery(x), Diagnostics::SamplingRecovery(y)) => {
            let mut slices = x.per_slice;
            slices.extend(y.per_slice);
            Diagnostics::SamplingRecovery(Box::new(sampling_recovery::Report::new(
                x.params, slices,
            )))
        }
        (Diagnostics::LightSlice(mut x), Diagnostics::LightSlice(y)) => {
            let total = (x.slices + y.slices).max(1) as f64;
            x.mean_clusters =
                (x.mean_clusters * x.slices as f64 + y.mean_clusters * y.slices as f64) / total;
            x.slices += y.slices;
            x.largest_slice = x.largest_slice.max(y.largest_slice);
            x.matrix_rays += y.matrix_rays;
            x.global_clusters += y.global_clusters;
            x.per_slice.extend(y.per_slice);
            Diagnostics::LightSlice(x)
        }
        (Diagnostics::Mrcs(mut x), Diagnostics::Mrcs(y)) => {
            x.rows += y.rows;
            x.row_pixels.extend(y.row_pixels);
            x.matrix_rays += y.matrix_rays;
            x.clusters += y.clusters;
            x.sampled_clusters += y.sampled_clusters;
            x.zero_columns += y.zero_columns;
            x.largest_cluster = x.largest_cluster.max(y.largest_cluster);
            Diagnostics::Mrcs(x)
        }
        (Diagnostics::Path(mut x), Diagnostics::Path(y)) => {
            let add = |a: &mut Vec<u64>, b: &[u64]| {
                a.resize(a.len().max(b.len()), 0);
                a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
            };
            x.bounce_rays += y.bounce_rays;
            x.bounce_rays_per_gather_point = x.bounce_rays as f64 / (na + nb).max(1) as f64;
            add(&mut x.paths_reaching_vertex, &y.paths_reaching_vertex);
            add(&mut x.bounce_rays_from_vertex, &y.bounce_rays_from_vertex);
            x.emitter_hits += y.emitter_hits;
            Diagnostics::Path(x)
        }
        (a, _) => a,
    };
    (merged, na + nb)
}

impl Diagnostics {
    /// Slices flagged as failed (and repaired), for the methods that check their slices.
    pub fn failed_slices(&self) -> Option<usize> {
        match self {
            Diagnostics::SamplingRecovery(r) => Some(r.failed_slices),
            _ => None,
        }
    }
}

/// A gathering method.
pub trait Method {
    /// Which method it is.
    fn kind(&self) -> MethodKind;
    /// Whether [`Context::tree`] must be built.
    fn needs_tree(&self) -> bool {
        false
    }
    /// Whether [`Context::vpls`] must be generated (all but the path tracer).
    fn needs_vpls(&self) -> bool {
        true
    }
    /// Compute the radiance of every gather point.
    fn render(&self, ctx: &Context) -> Result<MethodOutput>;
}

/// The methods selectable on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MethodKind {
    /// Every gather point × every VPL with visibility: the ground truth.
    Brute,
    /// Lightcuts (Walter et al. 2005).
    Lightcuts,
    /// Multidimensional Lightcuts (Walter et al. 2006).
    MdLightcuts,
    /// Matrix sampling-and-recovery (Huo et al. 2015).
    SamplingRecovery,
    /// LightSlice (Ou & Pellacini 2011).
    LightSlice,
    /// Matrix Row-Column Sampling (Hašan et al. 2007).
    Mrcs,
    /// A path tracer with next-event estimation, path length matched to the VPL depth.
    Path,
}

impl MethodKind {
    /// Every method.
    pub const ALL: [MethodKind; 7] = [
        MethodKind::Brute,
        MethodKind::Lightcuts,
        MethodKind::MdLightcuts,
        MethodKind::SamplingRecovery,
        MethodKind::LightSlice,
        MethodKind::Mrcs,
        MethodKind::Path,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            MethodKind::Brute => "brute",
            MethodKind::Lightcuts => "lightcuts",
            MethodKind::MdLightcuts => "md-lightcuts",
            MethodKind::SamplingRecovery => "sampling-recovery",
            MethodKind::LightSlice => "lightslice",
            MethodKind::Mrcs => "mrcs",
            MethodKind::Path => "path",
        }
    }

    /// What it is, for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            MethodKind::Brute => "every VPL with a shadow ray: the ground truth",
            MethodKind::Lightcuts => "Lightcuts (Walter et al. 2005)",
            MethodKind::MdLightcuts => {
                "Multidimensional Lightcuts (Walter et al. 2006); use with --spp 4 or more"
            }
            MethodKind::SamplingRecovery => {
                "matrix sampling-and-recovery (Huo et al. 2015), the main method"
            }
            MethodKind::LightSlice => "LightSlice (Ou & Pellacini 2011)",
            MethodKind::Mrcs => "Matrix Row-Column Sampling (Hašan et al. 2007)",
            MethodKind::Path => {
                "a path tracer with next-event estimation, no VPLs; --spp is its quality, \
                 --max-depth its path length"
            }
        }
    }

    /// Other names it goes by (none).
    pub fn aliases(self) -> &'static [&'static str] {
        &[]
    }

    /// Whether the method groups gather points into slices (which `--debug-slices` draws).
    pub fn has_slices(self) -> bool {
        matches!(self, MethodKind::SamplingRecovery | MethodKind::LightSlice)
    }

    /// The method with the parameters of `settings`.
    pub fn instance(self, settings: &RenderSettings) -> Box<dyn Method> {
        match self {
            MethodKind::Brute => Box::new(brute_force::BruteForce),
            MethodKind::Lightcuts => Box::new(lightcuts::Lightcuts {
                params: settings.cuts,
            }),
            MethodKind::MdLightcuts => Box::new(md_lightcuts::MdLightcuts {
                params: settings.cuts,
            }),
            MethodKind::SamplingRecovery => Box::new(sampling_recovery::SamplingRecovery {
                params: settings.recovery,
            }),
            MethodKind::LightSlice => Box::new(lightslice::LightSlice {
                params: settings.lightslice,
            }),
            MethodKind::Mrcs => Box::new(mrcs::Mrcs {
                params: settings.mrcs,
            }),
            MethodKind::Path => Box::new(path_tracer::PathTracer),
        }
    }
}

crate::choice::named_choice!(MethodKind, "method");
