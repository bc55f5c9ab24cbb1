//! `run(config)`: load → accel → gather → VPLs (for methods that use them) → method → film →
//! output.

use crate::accel::{self, Backend, Tracer};
use crate::config::{RenderConfig, RenderSettings, thread_pool};
use crate::error::Result;
use crate::film::Image;
use crate::gather;
use crate::light_tree::LightTree;
use crate::memory::Estimate;
use crate::methods::{Context, Method, MethodKind, MethodOutput};
use crate::output;
use crate::progress::Progress;
use crate::scene::{self, Scene};
use crate::shading::Shading;
use crate::stats::{self, RayCounts, RayRates, RenderStats, Stages, Summary, timed};
use crate::vpl;

/// Most gather points (pixels × samples per pixel) in one render.
pub const MAX_SAMPLES: u64 = 1 << 26;

/// A finished render.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The image (non-finite pixels already replaced and counted in the stats).
    pub image: Image,
    /// Statistics.
    pub stats: RenderStats,
    /// Shadow rays per pixel.
    pub shadow_rays_per_pixel: Vec<u64>,
    /// Cut size per pixel (gather × light pairs), for cut methods.
    pub cut_size_per_pixel: Option<Vec<u64>>,
    /// For methods that group gather points (slices): each pixel's group (of its first gather
    /// point; `u32::MAX` for none) and the groups flagged as failed.
    pub groups: Option<(Vec<u32>, Vec<u32>)>,
}

/// Render `scene` with `tracer`: gather points, VPLs, the light tree, the method, the film.
pub fn render_scene(
    scene: &Scene,
    tracer: &dyn Tracer,
    settings: &RenderSettings,
) -> Result<Rendered> {
    check_before_work(scene, Some(tracer.backend()), settings)?;
    // d_min (probed with a few camera rays) decides whether the scene's numbers can give a
    // finite image: check that before the work.
    let shading = Shading::new(scene, tracer);
    scene.check_radiance(shading.clamp_distance())?;
    let progress = Progress::new(settings.progress);
    let method = settings.method.instance(settings);
    let mut stages = Stages::default();

    let gather = timed(&mut stages.gather_points, || {
        gather::generate(scene, tracer, settings.spp, scene.seed)
    });
    let vpls = timed(&mut stages.vpls, || match method.needs_vpls() {
        true => generate_vpls(scene, tracer, &progress),
        false => vpl::VplSet::default(),
    });
    let tree = timed(&mut stages.light_tree, || {
        let c = vpl::extent(&vpls.vpls);
        method
            .needs_tree()
            .then(|| LightTree::build(&vpls.vpls, settings.cuts.tree, c, scene.seed))
    });
    let ctx = Context {
        scene,
        tracer,
        gather: &gather,
        vpls: &vpls.vpls,
        tree: tree.as_ref(),
        shading,
        seed: scene.seed,
        progress: &progress,
    };
    let out = timed(&mut stages.method, || method.render(&ctx))?;

    let film = Film::develop(scene, &gather, &out);
    let warnings = warnings(
        scene,
        settings,
        &gather,
        &vpls,
        &shading,
        method.as_ref(),
        &film,
    );
    let stats = RenderStats::of(
        scene, tracer, settings, &gather, &vpls, stages, out, &film, warnings,
    );
    Ok(Rendered {
        image: film.image,
        stats,
        shadow_rays_per_pixel: film.shadow_rays,
        cut_size_per_pixel: film.cut_size,
        groups: film.groups,
    })
}

/// The VPLs, with a progress bar.
fn generate_vpls(scene: &Scene, tracer: &dyn Tracer, progress: &Progress) -> vpl::VplSet {
    let bar = progress.bar(scene.vpl.count as u64, "VPLs");
    let vpls = vpl::generate_with_progress(scene, tracer, &scene.vpl, scene.seed, &|n| {
        bar.set_position(n as u64)
    });
    bar.finish_and_clear();
    vpls
}

/// What a method's per-gather-point output becomes per pixel.
struct Film {
    /// The image, non-finite pixels written black.
    image: Image,
    /// Non-finite pixels, and the first of them.
    nonfinite: (usize, Option<(u32, u32)>),
    /// Shadow rays per pixel.
    shadow_rays: Vec<u64>,
    /// Cut size per pixel, for cut methods.
    cut_size: Option<Vec<u64>>,
    /// Each pixel's slice (of its first gather point) and the flagged slices.
    groups: Option<(Vec<u32>, Vec<u32>)>,
}

impl Film {
    fn develop(scene: &Scene, gather: &gather::GatherPoints, out: &MethodOutput) -> Self {
        let (w, h) = (scene.camera.width, scene.camera.height);
        let mut image = Image::from_gather(w, h, gather, &out.radiance);
        let nonfinite = image.sanitize();
        let cut_size =
            (!out.cut_size.is_empty()).then(|| Image::per_pixel_sum(w, h, gather, &out.cut_size));
        let groups = (!out.point_labels.is_empty()).then(|| {
            let mut per_pixel = vec![u32::MAX; w as usize * h as usize];
            for (gp, &label) in gather.points.iter().zip(&out.point_labels).rev() {
                per_pixel[gp.pixel as usize] = label;
            }
            (per_pixel, out.flagged_labels.clone())
        });
        Self {
            image,
            nonfinite,
            shadow_rays: Image::per_pixel_sum(w, h, gather, &out.shadow_rays),
            cut_size,
            groups,
        }
    }
}

/// Everything worth telling the user about a render, the scene's own warnings first.
fn warnings(
    scene: &Scene,
    settings: &RenderSettings,
    gather: &gather::GatherPoints,
    vpls: &vpl::VplSet,
    shading: &Shading,
    method: &dyn Method,
    film: &Film,
) -> Vec<String> {
    let mut warnings = scene.warnings.clone();
    if settings.method == MethodKind::MdLightcuts && settings.spp == 1 {
        warnings.push(
            "md-lightcuts at 1 spp: each pixel's gather tree is a single point, so the method \
             is Lightcuts with extra work; use --spp 4 or more (or --method lightcuts)"
                .into(),
        );
    }
    if gather.points.is_empty() {
        warnings.push("no primary ray hit the scene: the image is black (check the camera)".into());
    }
    warnings.extend(vpls.warnings.iter().cloned());
    if method.needs_vpls() {
        // d_min clamps VPL contributions only.
        warnings.extend(shading.warning());
    }
    if let (n, Some((x, y))) = film.nonfinite {
        warnings.push(format!(
            "{n} pixel(s) were not finite and are written black (first at x = {x}, y = {y})"
        ));
    }
    if !gather.points.is_empty() && film.image.pixels.iter().all(|p| *p == glam::Vec3::ZERO) {
        warnings.push(scene.black_image_warning());
    }
    warnings
}

impl RenderStats {
    /// The stats of a render of `scene` on `tracer` with `settings`.
    #[allow(clippy::too_many_arguments)]
    fn of(
        scene: &Scene,
        tracer: &dyn Tracer,
        settings: &RenderSettings,
        gather: &gather::GatherPoints,
        vpls: &vpl::VplSet,
        stages: Stages,
        out: MethodOutput,
        film: &Film,
        warnings: Vec<String>,
    ) -> Self {
        let shadow: u64 = film.shadow_rays.iter().sum();
        let rate = |n: u64, s: f64| if s > 0.0 { n as f64 / s } else { 0.0 };
        let summary = |v: &[u64]| Summary::of(&v.iter().map(|&c| c as f64).collect::<Vec<_>>());
        RenderStats {
            scene: scene.source.display().to_string(),
            method: settings.method.name().into(),
            backend: tracer.backend().name().into(),
            threads: rayon::current_num_threads(),
            seed: scene.seed,
            width: scene.camera.width,
            height: scene.camera.height,
            spp: settings.spp,
            gather_points: gather.points.len(),
            triangles: scene.triangles.len(),
            vpls: vpls.vpls.len(),
            emitter_vpls: vpls.emitter_count,
            indirect_vpls: vpls.indirect_count,
            vpl_paths: vpls.paths,
            total_seconds: stages.total(),
            rays_per_second: RayRates {
                primary: rate(gather.primary_rays, stages.gather_points),
                vpl_path: rate(vpls.rays, stages.vpls),
                shadow: rate(shadow, stages.method),
            },
            stages,
            method_phases: out.phases,
            rays: RayCounts {
                primary: gather.primary_rays,
                vpl_path: vpls.rays,
                shadow,
                matrix: out.matrix_rays,
            },
            shadow_rays_per_pixel: summary(&film.shadow_rays),
            cut_size_per_pixel: film.cut_size.as_deref().map(summary),
            peak_memory_bytes: stats::peak_memory_bytes(),
            nonfinite_pixels: film.nonfinite.0,
            warnings,
            diagnostics: out.diagnostics,
        }
    }
}

/// The checks of a render that need neither work nor a tracer: the settings, the number of
/// gather points and the memory estimate (with the tracer of `backend`, when given).
/// [`render_scene`] also checks the scene's dynamic range ([`Scene::check_radiance`]), which
/// needs the clamping distance, and so the tracer.
pub fn check_before_work(
    scene: &Scene,
    backend: Option<Backend>,
    settings: &RenderSettings,
) -> Result<()> {
    settings.check()?;
    let samples = scene.camera.width as u64 * scene.camera.height as u64 * settings.spp as u64;
    if samples > MAX_SAMPLES {
        return Err(crate::error::Error::Param(format!(
            "{}x{} pixels × {} spp = {samples} gather points, more than the {MAX_SAMPLES} supported",
            scene.camera.width, scene.camera.height, settings.spp
        )));
    }
    Estimate::of(scene, settings, backend, rayon::current_num_threads()).check(settings.max_memory)
}

/// Load the scene, render it with the configured back end and threads, and write the outputs.
/// Every setting and output path is checked first, and the memory estimate before the tracer
/// is built.
pub fn run(config: &RenderConfig) -> Result<Rendered> {
    config.check()?;
    let pool = thread_pool(config.threads)?;
    pool.install(|| {
        let mut load = 0.0;
        let scene = timed(&mut load, || -> Result<Scene> {
            let mut scene = scene::load_limited(&config.scene, config.settings.max_memory)?;
            config.overrides.apply(&mut scene)?;
            check_before_work(&scene, Some(config.backend), &config.settings)?;
            Ok(scene)
        })?;
        let mut build = 0.0;
        let tracer = timed(&mut build, || accel::build(config.backend, &scene))?;
        let mut rendered = render_scene(&scene, tracer.as_ref(), &config.settings)?;
        let stats = &mut rendered.stats;
        (stats.stages.load, stats.stages.accel_build) = (load, build);
        stats.total_seconds = stats.stages.total();
        write_outputs(config, &rendered)?;
        Ok(rendered)
    })
}

/// Write every output `config` names.
fn write_outputs(config: &RenderConfig, r: &Rendered) -> Result<()> {
    let (w, h) = (r.image.width, r.image.height);
    output::write_exr(&config.out, &r.image)?;
    if let Some(png) = &config.png {
        output::write_png(png, &r.image, config.exposure)?;
    }
    if let Some(path) = &config.heatmap {
        output::write_heatmap(path, w, h, &r.shadow_rays_per_pixel, None)?;
        if let Some(cuts) = &r.cut_size_per_pixel {
            output::write_heatmap(&output::cut_heatmap_beside(path), w, h, cuts, None)?;
        }
    }
    if let (Some(path), Some((labels, flagged))) = (&config.debug_slices, &r.groups) {
        output::write_png_rgb8(path, w, h, &output::group_colours(labels, flagged))?;
    }
    if let Some(path) = &config.stats {
        output::write_json(path, &r.stats)?;
    }
    Ok(())
}
