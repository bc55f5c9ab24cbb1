//! Render settings, with their defaults, and their checks.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::accel::Backend;
use crate::error::{Error, Result};
use crate::light_tree::Builder;
use crate::methods::MethodKind;
use crate::scene::{DEPTHS, IMAGE_SIZES, Scene, VPL_COUNTS};

/// An interval of allowed values of a numeric parameter, open or closed at either end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    lo: f64,
    hi: f64,
    lo_open: bool,
    hi_open: bool,
}

impl Range {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: false,
            hi_open: false,
        }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: true,
            hi_open: true,
        }
    }

    /// `(lo, hi]`.
    pub const fn open_closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: true,
            hi_open: false,
        }
    }

    /// Whether `v` is in the interval (never for NaN).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        let below = if self.hi_open {
            v < self.hi
        } else {
            v <= self.hi
        };
        above && below
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}{}, {}{}",
            if self.lo_open { '(' } else { '[' },
            self.lo,
            self.hi,
            if self.hi_open { ')' } else { ']' }
        )
    }
}

/// A number a parameter may be: parsed from text and compared with a [`Range`].
pub trait Number: std::str::FromStr + Copy + Send + Sync + 'static {
    /// The value as f64, for the comparison.
    fn as_f64(self) -> f64;
}
macro_rules! number {
    ($($t:ty),*) => {$(
        impl Number for $t {
            fn as_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
number!(f32, f64, u32, u64, usize);

/// The command-line parser of a parameter of type `T` allowed in `range`: the one place each
/// parameter's range is written, used by clap and by [`check_fields`].
pub fn within<T: Number>(range: Range) -> impl Fn(&str) -> std::result::Result<T, String> + Clone {
    move |text: &str| {
        let v: T = text
            .trim()
            .parse()
            .map_err(|_| format!("must be a number in {range}, got '{text}'"))?;
        if range.contains(v.as_f64()) {
            Ok(v)
        } else {
            Err(format!("must be in {range}, got {text}"))
        }
    }
}

/// The defaults of a parameter struct: what its command line gives when no flag is set (the
/// one place each default is written).
pub fn defaults<T: clap::Args + clap::FromArgMatches>() -> T {
    let cmd = T::augment_args(clap::Command::new("defaults").no_binary_name(true));
    let matches = cmd
        .try_get_matches_from(std::iter::empty::<&str>())
        .expect("every parameter has a default");
    T::from_arg_matches(&matches).expect("every parameter has a default")
}

/// Check every field of `params` with its own command-line parser, so that a struct built in
/// code obeys the same ranges as the flags. Errors name the field (`what`: the struct).
pub fn check_fields<T: clap::Args + Serialize>(what: &str, params: &T) -> Result<()> {
    let cmd = T::augment_args(clap::Command::new("check").no_binary_name(true));
    let fields = serde_json::to_value(params).map_err(|e| Error::Param(e.to_string()))?;
    for arg in cmd.get_arguments() {
        let (id, Some(long)) = (arg.get_id().as_str(), arg.get_long()) else {
            continue;
        };
        let text = match fields.get(id) {
            Some(serde_json::Value::Number(n)) => n.to_string(),
            Some(serde_json::Value::String(s)) => s.clone(),
            // Switches have nothing to check; a NaN serialises as null.
            Some(serde_json::Value::Bool(_)) | None => continue,
            Some(_) => "NaN".into(),
        };
        if let Err(e) = cmd
            .clone()
            .try_get_matches_from([format!("--{long}={text}")])
        {
            let why =
                std::error::Error::source(&e).map_or_else(|| e.to_string(), |s| s.to_string());
            return Err(Error::Param(format!("{what}: {id} {why}")));
        }
    }
    Ok(())
}

/// Parameters of the light-cut methods (Lightcuts, Multidimensional Lightcuts).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(default, deny_unknown_fields)]
#[command(next_help_heading = "Lightcuts and MDLC")]
pub struct CutParams {
    /// Refine until every cut node's error bound is at most ε × the estimate (the Lightcuts
    /// paper's 2 %).
    #[arg(long, default_value_t = 0.02, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub epsilon: f32,
    /// Most nodes (gather × light pairs for MDLC) in a cut.
    #[arg(long, default_value_t = 1000, value_parser = within::<usize>(Range::closed(1.0, 1e6)))]
    pub max_cut: usize,
    /// How the light tree is built: bottom-up greedy merging, or top-down binned splits.
    #[arg(long = "light-tree", value_name = "BUILDER", value_enum, default_value_t = Builder::Agglomerative)]
    pub tree: Builder,
}

impl Default for CutParams {
    fn default() -> Self {
        defaults()
    }
}

/// Parameters of matrix sampling-and-recovery (Huo et al. 2015; methods.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(default, deny_unknown_fields)]
#[command(next_help_heading = "Sampling-recovery")]
pub struct RecoveryParams {
    /// α of the cut threshold Γ = α Σ Γ_j (supplement Eq. 2). The paper's 0.01 leaves 3×
    /// Lightcuts' clustering error with our Γ; 0.04 and above gives blocky shadows.
    #[arg(long, default_value_t = 0.0015, value_parser = within::<f32>(Range::open(0.0, 1.0)))]
    pub alpha: f32,
    /// Most rows per slice (a row is a gather point, or a pixel's points merged on one
    /// surface). Smaller slices fit each slice's cut closer to its rows for more cut work per
    /// row: at 128² with 10k VPLs 256 gave less error and fewer bad pixels in about the same
    /// time; at 256² with 100k VPLs about 1.5× the time for 1.5× less error (README).
    #[arg(long, default_value_t = 1024, value_parser = within::<usize>(Range::closed(1.0, 65536.0)))]
    pub slice_size: usize,
    /// Most columns of a slice's cut.
    #[arg(id = "slice_max_cut", long = "slice-max-cut", value_name = "SLICE_MAX_CUT",
          default_value_t = 4096, value_parser = within::<usize>(Range::closed(1.0, 65536.0)))]
    #[serde(rename = "slice_max_cut")]
    pub max_cut: usize,
    /// Probe rows per slice for Γ_j.
    #[arg(long, default_value_t = 16, value_parser = within::<usize>(Range::closed(1.0, 65536.0)))]
    pub probe_rows: usize,
    /// Nodes of the cut every slice starts from, the brightest split first.
    #[arg(long, default_value_t = 64, value_parser = within::<usize>(Range::closed(1.0, 65536.0)))]
    pub initial_cut: usize,
    /// Levels below a cut node whose representatives also stand for it when Γ_j borrows F_k
    /// (2: up to 7 representatives).
    #[arg(long, default_value_t = 2, value_parser = within::<usize>(Range::closed(0.0, 8.0)))]
    pub sub_depth: usize,
    /// Most list positions N(j) (supplement Eq. 1) reaches each way.
    #[arg(long, default_value_t = 8, value_parser = within::<usize>(Range::closed(0.0, 1024.0)))]
    pub max_walk: usize,
    /// ρ₀: share of each column traced at first, and added per adaptive round. More leaves
    /// fewer entries guessed: where a pixel is off by many small wrong guesses that add up (on
    /// the glossy floor, 128², 100k VPLs, two pixels 24–32 % off along the box's contact shadow
    /// at ρ₀ 0.02), 0.15 takes them out at about the same time (README, scale suite).
    #[arg(long, default_value_t = 0.08, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub sample_rate: f32,
    /// Fresh rows per column and round that validate the prediction (at least 1: the
    /// validation is the method's own check).
    #[arg(long, default_value_t = 32, value_parser = within::<usize>(Range::closed(1.0, 65536.0)))]
    pub validation_batch: usize,
    /// Share of a validation batch's unshadowed luminance (Σ U of its rows) that was wrongly
    /// predicted, above which a column gets more samples in the next round.
    #[arg(long, default_value_t = 0.03, value_parser = within::<f32>(Range::closed(0.0, 1.0)))]
    pub validation_threshold: f32,
    /// A slice is flagged, and repaired, when the error its validation batches estimate for its
    /// untraced entries exceeds this share of its radiance: Σ |wrong prediction| / Σ L, the
    /// luminance-weighted mean relative error of its pixels (the units of the image error; the
    /// Lightcuts ε of 2 %). At most ½: a larger one would switch the check off.
    #[arg(long, default_value_t = 0.02, value_parser = within::<f64>(Range::open_closed(0.0, 0.5)))]
    pub slice_error_threshold: f64,
    /// Whether a flagged slice is repaired (its worst columns traced whole until its estimated
    /// error is under the threshold). `--no-repair` keeps the flag but not the repair: an
    /// ablation switch, recorded with the parameters in the stats JSON.
    #[arg(long = "no-repair", action = clap::ArgAction::SetFalse)]
    pub repair: bool,
    /// Whether untraced entries whose traced neighbours disagree (a vote strictly between 0 and
    /// 1, or no traced neighbour at all) are traced rather than predicted: the shadow-boundary
    /// corrector. `--no-boundary-tracing` predicts them by the vote alone: an ablation switch,
    /// recorded with the parameters in the stats JSON.
    #[arg(long = "no-boundary-tracing", action = clap::ArgAction::SetFalse)]
    pub boundary_tracing: bool,
    /// The corrector also traces every untraced entry of a row whose own traced entries its
    /// neighbours mispredict (leave-one-out) by more than this share of their U: a row unlike
    /// its neighbours, as in a contact shadow or behind a lamp, is not predicted from them.
    #[arg(long, default_value_t = 0.02, value_parser = within::<f64>(Range::open_closed(0.0, 0.5)))]
    pub row_error_threshold: f64,
    /// ε_row of the per-row refinement of the slice cut (step 9, a [choice]): after shading, each
    /// row splits its cut nodes whose error bound exceeds ε_row × the rest of its radiance (less
    /// the node's own estimate), Lightcuts-style, a shadow ray per new node, and traces its
    /// guessed entries where the guessed U of the slice-cut node they come from exceeds ε_row ×
    /// its radiance. The slice cut itself already holds every split that one of its probe rows
    /// would make at this ε_row.
    /// 0.005: the largest value measured that keeps every stress scene's worst pixel within 2×
    /// Lightcuts' (0.0075 leaves 0.18 on the glossy floor against Lightcuts' 0.06).
    #[arg(long, default_value_t = 0.005, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub row_epsilon: f32,
    /// Most splits of one row's cut in the per-row refinement.
    #[arg(long, default_value_t = 1000, value_parser = within::<usize>(Range::closed(1.0, 1e6)))]
    pub row_max_splits: usize,
    /// Whether each row refines the slice cut by its own error bounds (step 9).
    /// `--no-row-refinement` shades every row with the slice's cut alone: an ablation switch,
    /// recorded with the parameters in the stats JSON.
    #[arg(long = "no-row-refinement", action = clap::ArgAction::SetFalse)]
    pub row_refinement: bool,
    /// Whether, with several gather points per pixel, a pixel's points on one surface share a
    /// row (their centroid, or the member nearest it, with their summed weight; see
    /// `methods/sampling_recovery/merge.rs`). `--no-sample-merging` gives every gather point
    /// its own row: an ablation switch, recorded with the parameters in the stats JSON.
    #[arg(long = "no-sample-merging", action = clap::ArgAction::SetFalse)]
    pub sample_merging: bool,
    /// With merged rows, a row's points trace shadow rays only to those of the row's 8
    /// largest columns whose visibility differs between the row and one of its this many
    /// nearest rows in the slice (about the ring of pixels around it, at 8); where the
    /// neighbourhood sees a column alike, the pixel's points are taken to see it alike too.
    /// 0, the default, checks every largest column. A speed knob for the cheap settings only:
    /// at 8 spp, 128², 10k VPLs, 8 against 0 at α 0.02, ε_row 0.3 saves 48 % of the Cornell
    /// box's shadow rays and 7 % of its time for a relative MSE 1.0 % higher, but at the
    /// defaults 3–11 % of the rays for a relative MSE up to 9 % higher, 77 % on the many small
    /// lights (the measurements: `methods/sampling_recovery/mod.rs`). Recorded with the
    /// parameters in the stats JSON.
    #[arg(long, default_value_t = 0, value_parser = within::<usize>(Range::closed(0.0, 24.0)))]
    pub check_neighbours: usize,
    /// Most adaptive sampling rounds (at least 1: the rounds are the method's validation, which
    /// the slice's flag and repair are measured from).
    #[arg(long, default_value_t = 4, value_parser = within::<usize>(Range::closed(1.0, 1024.0)))]
    pub max_rounds: usize,
    /// Most traced share of a column before its adaptive rounds stop.
    #[arg(long, default_value_t = 0.5, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub max_sample_rate: f32,
    /// Columns with at most this many non-zero entries are traced whole.
    #[arg(long, default_value_t = 8, value_parser = within::<usize>(Range::closed(0.0, 65536.0)))]
    pub exact_below: usize,
    /// Largest share of Σσ² the rank keeps; less where validation shows the predictions'
    /// noise is more than the rest.
    #[arg(long, default_value_t = 0.99, value_parser = within::<f64>(Range::open_closed(0.0, 1.0)))]
    pub energy: f64,
    /// Largest rank.
    #[arg(long, default_value_t = 32, value_parser = within::<usize>(Range::closed(1.0, 1024.0)))]
    pub max_rank: usize,
    /// Most separation iterations.
    #[arg(long, default_value_t = 30, value_parser = within::<u32>(Range::closed(0.0, 10000.0)))]
    pub max_iterations: u32,
    /// The separation stops when XY changes by less than this (relative) between iterations.
    #[arg(long, default_value_t = 1e-2, value_parser = within::<f64>(Range::open_closed(0.0, 1.0)))]
    pub tolerance: f64,
    /// Whether the paper's matrix separation runs (on the slices whose validation shows
    /// noisy predictions, kept where it predicts held-out entries better). Off by default:
    /// after the shadow-boundary corrector it changed no pixel of any stress scene or the
    /// Cornell box and took 29–55 % of the time where it ran (see
    /// `methods/sampling_recovery/mod.rs`). Recorded with the parameters in the stats JSON.
    #[arg(long = "separation", action = clap::ArgAction::SetTrue)]
    pub separation: bool,
    /// Separate only slices whose expected wrong-prediction energy (validation error × U² of
    /// the untraced entries) exceeds this share of ‖D‖².
    #[arg(long, default_value_t = 0.002, value_parser = within::<f64>(Range::closed(0.0, 1.0)))]
    pub min_noise: f64,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        defaults()
    }
}

/// Parameters of LightSlice (Ou & Pellacini 2011; methods.md A.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(default, deny_unknown_fields)]
#[command(next_help_heading = "LightSlice")]
pub struct LightSliceParams {
    /// Most slices of gather points, each with one seed row traced fully (the authors' seed
    /// count): the slices are the smallest the kd-tree makes without exceeding this many.
    #[arg(long, default_value_t = 300, value_parser = within::<usize>(Range::closed(1.0, 10000.0)))]
    pub slices: usize,
    /// Most clusters of VPLs per slice after the local refinement (the authors' budget).
    #[arg(long, default_value_t = 600, value_parser = within::<usize>(Range::closed(1.0, 1e6)))]
    pub slice_budget: usize,
    /// Share of the budget drawn as centres by the global clustering.
    #[arg(long, default_value_t = 0.3, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub global_share: f32,
    /// Slices whose seed rows refine a slice's clusters, the slice itself included.
    #[arg(long, default_value_t = 8, value_parser = within::<usize>(Range::closed(1.0, 64.0)))]
    pub neighbour_slices: usize,
}

impl Default for LightSliceParams {
    fn default() -> Self {
        defaults()
    }
}

/// Parameters of Matrix Row-Column Sampling (Hašan et al. 2007; methods.md A.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(default, deny_unknown_fields)]
#[command(next_help_heading = "Matrix Row-Column Sampling")]
pub struct MrcsParams {
    /// Rows (gather points, stratified over the image) traced fully.
    #[arg(long, default_value_t = 300, value_parser = within::<usize>(Range::closed(1.0, 10000.0)))]
    pub rows: usize,
    /// Clusters of VPLs, each shaded through one representative.
    #[arg(long, default_value_t = 600, value_parser = within::<usize>(Range::closed(1.0, 1e6)))]
    pub clusters: usize,
    /// Share of the clusters drawn as centres by the sampling-based clustering, before the
    /// top-down splitting makes the rest (the paper's c/2).
    #[arg(long, default_value_t = 0.5, value_parser = within::<f32>(Range::open_closed(0.0, 1.0)))]
    pub sampled_share: f32,
}

impl Default for MrcsParams {
    fn default() -> Self {
        defaults()
    }
}

/// Settings of a render that do not come from the scene file.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// The gathering method (default: the main method, sampling-recovery).
    pub method: MethodKind,
    /// Gather points per pixel (default 1, the pixel centre).
    pub spp: u32,
    /// Show progress bars.
    pub progress: bool,
    /// Parameters of the cut methods.
    pub cuts: CutParams,
    /// Parameters of matrix sampling-and-recovery.
    pub recovery: RecoveryParams,
    /// Most bytes the render may need by [`crate::memory::Estimate`] (default:
    /// [`crate::memory::default_limit`], 75 % of physical memory).
    pub max_memory: u64,
    /// Parameters of LightSlice.
    pub lightslice: LightSliceParams,
    /// Parameters of Matrix Row-Column Sampling.
    pub mrcs: MrcsParams,
    /// Side of the frame's grid tiles in pixels (default [`crate::tiles::DEFAULT_TILE_SIZE`]):
    /// each tile is rendered as its own problem, so any share of them renders the same pixels.
    pub tile_size: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            method: MethodKind::SamplingRecovery,
            spp: 1,
            progress: false,
            cuts: CutParams::default(),
            recovery: RecoveryParams::default(),
            max_memory: crate::memory::default_limit(),
            lightslice: LightSliceParams::default(),
            mrcs: MrcsParams::default(),
            tile_size: crate::tiles::DEFAULT_TILE_SIZE,
        }
    }
}

impl RenderSettings {
    /// Check ranges: `spp`, and every method's parameters ([`check_fields`]).
    pub fn check(&self) -> Result<()> {
        if !SPPS.contains(self.spp as f64) {
            return Err(Error::Param(format!(
                "spp must be in {SPPS}, got {}",
                self.spp
            )));
        }
        if !crate::tiles::TILE_SIZES.contains(self.tile_size as f64) {
            return Err(Error::Param(format!(
                "the tile size must be in {}, got {}",
                crate::tiles::TILE_SIZES,
                self.tile_size
            )));
        }
        check_fields("Lightcuts and MDLC", &self.cuts)?;
        check_fields("sampling-recovery", &self.recovery)?;
        check_fields("LightSlice", &self.lightslice)?;
        check_fields("MRCS", &self.mrcs)
    }
}

/// Changes to the scene file's settings, from the command line.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct SceneOverrides {
    /// Seed of every random stream [default: the scene file's `seed`, else 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Replace the resolution (width, height).
    #[arg(long, value_parser = parse_resolution, help = crate::memory::resolution_help())]
    pub resolution: Option<(u32, u32)>,
    /// Replace the VPL count.
    #[arg(long, value_parser = within::<usize>(VPL_COUNTS), help = crate::memory::vpls_help())]
    pub vpls: Option<usize>,
    /// Light-path vertices including the light; 1 = direct light only [default: the scene
    /// file's vpl.max_depth, else 4].
    #[arg(long, value_parser = within::<u32>(DEPTHS))]
    pub max_depth: Option<u32>,
    /// d_min, the clamping distance of the VPLs' geometry term 1 / max(d², d_min²), in scene
    /// units, finite and ≥ 0. Smaller takes out less of the light near each VPL (less bias
    /// against a path-traced truth) and lets in more of its noise (bright blotches near
    /// VPLs: raise --vpls with it); 0 clamps nothing [default: the scene file's
    /// vpl.clamp_distance, else 0.05 × half the diagonal of the box of what the camera sees and
    /// the lights]
    #[arg(long, value_parser = parse_clamp_distance)]
    pub clamp_distance: Option<f32>,
    /// Camera samples per pixel of the emitted light seen directly. Where more than --spp,
    /// the pixels that can see an emitter take this many stratified samples of it (primary
    /// rays only), and the gather points give only reflected light: small bright emitters
    /// in view stop aliasing at the gather points' rate [default: the scene file's
    /// camera.emission_spp, else 1, the gather points' own hits]
    #[arg(long, value_parser = within::<u32>(crate::scene::EMISSION_SPPS))]
    pub emission_spp: Option<u32>,
}

/// Parse a clamping distance: a finite number ≥ 0.
pub fn parse_clamp_distance(s: &str) -> std::result::Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(d) if d.is_finite() && d >= 0.0 => Ok(d),
        _ => Err(format!("must be a finite number ≥ 0, got '{s}'")),
    }
}

/// Parse `WIDTHxHEIGHT`, each in [`IMAGE_SIZES`].
pub fn parse_resolution(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got '{s}'"))?;
    let size = within::<u32>(IMAGE_SIZES);
    Ok((size(w)?, size(h)?))
}

impl SceneOverrides {
    /// Apply to `scene`, checking each value against the same ranges as the scene file's.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        let bad = |what: &str, range: Range, v: String| {
            Err(Error::Param(format!("{what} must be in {range}, got {v}")))
        };
        if let Some(seed) = self.seed {
            scene.seed = seed;
        }
        if let Some((w, h)) = self.resolution {
            if !IMAGE_SIZES.contains(w as f64) || !IMAGE_SIZES.contains(h as f64) {
                return bad(
                    "the resolution's width and height",
                    IMAGE_SIZES,
                    format!("{w}x{h}"),
                );
            }
            scene.camera.width = w;
            scene.camera.height = h;
        }
        if let Some(n) = self.vpls {
            if !VPL_COUNTS.contains(n as f64) {
                return bad("the VPL count", VPL_COUNTS, n.to_string());
            }
            scene.vpl.count = n;
        }
        if let Some(d) = self.max_depth {
            if !DEPTHS.contains(d as f64) {
                return bad("the light paths' depth", DEPTHS, d.to_string());
            }
            scene.vpl.max_depth = d;
        }
        if let Some(d) = self.clamp_distance {
            if !d.is_finite() || d < 0.0 {
                return Err(Error::Param(format!(
                    "the clamping distance must be finite and ≥ 0, got {d}"
                )));
            }
            scene.vpl.clamp_distance = Some(d);
        }
        if let Some(n) = self.emission_spp {
            if !crate::scene::EMISSION_SPPS.contains(n as f64) {
                return bad(
                    "the emitted light's samples per pixel",
                    crate::scene::EMISSION_SPPS,
                    n.to_string(),
                );
            }
            scene.camera.emission_spp = n;
        }
        Ok(())
    }
}

/// Everything `manylights render` needs.
#[derive(Clone, Debug)]
pub struct RenderConfig {
    /// The scene file.
    pub scene: PathBuf,
    /// Back end.
    pub backend: Backend,
    /// Worker threads; `None` = one per core.
    pub threads: Option<usize>,
    /// Method and sampling.
    pub settings: RenderSettings,
    /// Changes to the scene's settings.
    pub overrides: SceneOverrides,
    /// The linear EXR to write.
    pub out: PathBuf,
    /// The tonemapped PNG to write, if any.
    pub png: Option<PathBuf>,
    /// The stats JSON to write, if any.
    pub stats: Option<PathBuf>,
    /// The shadow-rays-per-pixel heatmap PNG to write, if any.
    pub heatmap: Option<PathBuf>,
    /// PNG exposure in stops.
    pub exposure: f32,
    /// The slice debug PNG to write, if any (sampling-recovery).
    pub debug_slices: Option<PathBuf>,
    /// Render only this share of the frame's tiles and write a part ([`crate::tiles`]): the
    /// EXR `out` and the stats JSON `stats`, nothing else.
    pub tile: Option<crate::tiles::Share>,
}

/// The largest exposure magnitude, in stops: f32's exponent range (2⁻¹²⁶ … 2¹²⁸), beyond
/// which every pixel is either black or saturated.
pub const MAX_EXPOSURE: f32 = 128.0;

impl RenderConfig {
    /// Every file the render may write, each with the flag that names it. The cut-size
    /// heatmap is listed whatever the method, so that no other output may take its name.
    pub fn outputs(&self) -> Vec<(&'static str, &Path)> {
        let mut out = vec![("--out", self.out.as_path())];
        if let Some(p) = &self.png {
            out.push(("--png", p));
        }
        if let Some(p) = &self.stats {
            out.push(("--stats", p));
        }
        if let Some(p) = &self.heatmap {
            out.push(("--heatmap", p));
        }
        if let Some(p) = &self.debug_slices {
            out.push(("--debug-slices", p));
        }
        out
    }

    /// Check the settings and every output path, before any work.
    pub fn check(&self) -> Result<()> {
        self.settings.check()?;
        check_threads(self.threads)?;
        if !(self.exposure.is_finite() && self.exposure.abs() <= MAX_EXPOSURE) {
            return Err(Error::Param(format!(
                "--exposure must be a finite number of stops in [-{MAX_EXPOSURE}, {MAX_EXPOSURE}], got {}",
                self.exposure
            )));
        }
        if self.debug_slices.is_some() && !self.settings.method.has_slices() {
            return Err(Error::Param(format!(
                "--debug-slices shows the slices of sampling-recovery or lightslice, but the \
                 method is {}: choose one of those or drop --debug-slices",
                self.settings.method
            )));
        }
        if let Some(share) = self.tile {
            let extra = [
                ("--png", self.png.is_some()),
                ("--heatmap", self.heatmap.is_some()),
                ("--debug-slices", self.debug_slices.is_some()),
            ];
            if let Some((flag, _)) = extra.iter().find(|(_, given)| *given) {
                return Err(Error::Param(format!(
                    "--tile {share} writes a part (its EXR and stats JSON) for `merge`, which \
                     writes the frame's PNG and heatmaps: drop {flag}"
                )));
            }
            if self.stats.is_none() {
                return Err(Error::Param(format!(
                    "--tile {share}: a part needs its stats JSON, which merge reads"
                )));
            }
        }
        let cut = self
            .heatmap
            .as_deref()
            .map(crate::output::cut_heatmap_beside);
        let mut outputs = self.outputs();
        if let Some(c) = &cut {
            outputs.push(("the cut-size heatmap (beside --heatmap)", c));
        }
        crate::output::prepare(&outputs)
    }
}

/// Check a thread count.
pub fn check_threads(threads: Option<usize>) -> Result<()> {
    match threads {
        Some(n) if !THREADS.contains(n as f64) => Err(Error::Param(format!(
            "the thread count must be in {THREADS}, got {n}"
        ))),
        _ => Ok(()),
    }
}

/// The allowed worker thread counts.
pub const THREADS: Range = Range::closed(1.0, 1024.0);

/// The allowed gather points per pixel.
pub const SPPS: Range = Range::closed(1.0, 1024.0);

/// A rayon pool with `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    check_threads(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::Param(format!("cannot start {threads:?} threads: {e}")))
}
