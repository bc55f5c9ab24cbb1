//! `run(config)`: load → accel → gather → VPLs (for methods that use them) → method → film →
//! output.

use std::time::Instant;

use crate::accel::{self, Backend, Tracer};
use crate::config::{RenderConfig, RenderSettings, thread_pool};
use crate::error::Result;
use crate::film::Image;
use crate::gather;
use crate::light_tree::LightTree;
use crate::memory::Estimate;
use crate::methods::{Context, MethodKind};
use crate::output;
use crate::progress::Progress;
use crate::scene::{self, Scene};
use crate::shading::Shading;
use crate::stats::{self, Phase, RayCounts, RayRates, RenderStats, Summary};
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

/// Render `scene` with `tracer`: gather points, VPLs, the method, the film.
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
    let mut phases = Vec::new();
    let mut warnings = scene.warnings.clone();
    if settings.method == MethodKind::MdLightcuts && settings.spp == 1 {
        warnings.push(
            "md-lightcuts at 1 spp: each pixel's gather tree is a single point, so the method \
             is Lightcuts with extra work; use --spp 4 or more (or --method lightcuts)"
                .into(),
        );
    }
    let (w, h) = (scene.camera.width, scene.camera.height);

    let t = Instant::now();
    let gather = gather::generate(scene, tracer, settings.spp, scene.seed);
    phases.push(Phase {
        name: "gather points".into(),
        seconds: t.elapsed().as_secs_f64(),
    });
    if gather.points.is_empty() {
        warnings.push("no primary ray hit the scene: the image is black (check the camera)".into());
    }

    let method = settings.method.instance(settings);
    let t = Instant::now();
    let vpls = if method.needs_vpls() {
        let bar = progress.bar(scene.vpl.count as u64, "VPLs");
        let vpls = vpl::generate_with_progress(scene, tracer, &scene.vpl, scene.seed, &|n| {
            bar.set_position(n as u64)
        });
        bar.finish_and_clear();
        vpls
    } else {
        vpl::VplSet::default()
    };
    warnings.extend(vpls.warnings.iter().cloned());
    phases.push(Phase {
        name: "vpls".into(),
        seconds: t.elapsed().as_secs_f64(),
    });

    if method.needs_vpls() {
        // d_min clamps VPL contributions only.
        warnings.extend(shading.warning());
    }
    let tree = if method.needs_tree() {
        let t = Instant::now();
        let tree = LightTree::build(
            &vpls.vpls,
            settings.cuts.tree,
            vpl::extent(&vpls.vpls),
            scene.seed,
        );
        phases.push(Phase {
            name: "light tree".into(),
            seconds: t.elapsed().as_secs_f64(),
        });
        Some(tree)
    } else {
        None
    };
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
    let t = Instant::now();
    let out = method.render(&ctx)?;
    let method_seconds = t.elapsed().as_secs_f64();
    phases.extend(out.phases.iter().map(|(name, seconds)| Phase {
        name: name.clone(),
        seconds: *seconds,
    }));

    let mut image = Image::from_gather(w, h, &gather, &out.radiance);
    let (nonfinite, first) = image.sanitize();
    if let Some((x, y)) = first {
        warnings.push(format!(
            "{nonfinite} pixel(s) were not finite and are written black (first at x = {x}, y = {y})"
        ));
    }
    if !gather.points.is_empty() && image.pixels.iter().all(|p| *p == glam::Vec3::ZERO) {
        warnings.push(scene.black_image_warning());
    }
    let per_pixel = Image::per_pixel_sum(w, h, &gather, &out.shadow_rays);
    let cut_per_pixel =
        (!out.cut_size.is_empty()).then(|| Image::per_pixel_sum(w, h, &gather, &out.cut_size));
    let groups = (!out.point_labels.is_empty()).then(|| {
        let mut per_pixel = vec![u32::MAX; w as usize * h as usize];
        for (gp, &label) in gather.points.iter().zip(&out.point_labels).rev() {
            per_pixel[gp.pixel as usize] = label;
        }
        (per_pixel, out.flagged_labels.clone())
    });
    let shadow: u64 = per_pixel.iter().sum();
    let per_pixel_f: Vec<f64> = per_pixel.iter().map(|&c| c as f64).collect();
    let rate = |n: u64, s: f64| if s > 0.0 { n as f64 / s } else { 0.0 };
    let stats = RenderStats {
        scene: scene.source.display().to_string(),
        method: method.name().into(),
        backend: tracer.backend().name().into(),
        threads: rayon::current_num_threads(),
        seed: scene.seed,
        width: w,
        height: h,
        spp: settings.spp,
        gather_points: gather.points.len(),
        triangles: scene.triangles.len(),
        vpls: vpls.vpls.len(),
        emitter_vpls: vpls.emitter_count,
        indirect_vpls: vpls.indirect_count,
        vpl_paths: vpls.paths,
        total_seconds: phases.iter().map(|p| p.seconds).sum(),
        rays_per_second: RayRates {
            primary: rate(gather.primary_rays, phases[0].seconds),
            vpl_path: rate(vpls.rays, phases[1].seconds),
            shadow: rate(shadow, method_seconds),
        },
        phases,
        rays: RayCounts {
            primary: gather.primary_rays,
            vpl_path: vpls.rays,
            shadow,
            matrix: out.matrix_rays,
        },
        shadow_rays_per_pixel: Summary::of(&per_pixel_f),
        cut_size_per_pixel: cut_per_pixel
            .as_ref()
            .map(|c| Summary::of(&c.iter().map(|&v| v as f64).collect::<Vec<_>>())),
        peak_memory_bytes: stats::peak_memory_bytes(),
        nonfinite_pixels: nonfinite,
        warnings,
        diagnostics: out.diagnostics,
    };
    Ok(Rendered {
        image,
        stats,
        shadow_rays_per_pixel: per_pixel,
        cut_size_per_pixel: cut_per_pixel,
        groups,
    })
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
        let t = Instant::now();
        let mut scene = scene::load_limited(&config.scene, config.settings.max_memory)?;
        config.overrides.apply(&mut scene)?;
        check_before_work(&scene, Some(config.backend), &config.settings)?;
        let load = Phase {
            name: "load".into(),
            seconds: t.elapsed().as_secs_f64(),
        };

        let t = Instant::now();
        let tracer = accel::build(config.backend, &scene)?;
        let build = Phase {
            name: "accel build".into(),
            seconds: t.elapsed().as_secs_f64(),
        };

        let mut rendered = render_scene(&scene, tracer.as_ref(), &config.settings)?;
        rendered.stats.total_seconds += load.seconds + build.seconds;
        rendered.stats.phases.splice(0..0, [load, build]);

        output::write_exr(&config.out, &rendered.image)?;
        if let Some(png) = &config.png {
            output::write_png(png, &rendered.image, config.exposure)?;
        }
        if let Some(path) = &config.heatmap {
            let (w, h) = (rendered.image.width, rendered.image.height);
            output::write_heatmap(path, w, h, &rendered.shadow_rays_per_pixel, None)?;
            if let Some(cuts) = &rendered.cut_size_per_pixel {
                let cut = RenderConfig::cut_heatmap(path);
                output::write_heatmap(&cut, w, h, cuts, None)?;
            }
        }
        if let (Some(path), Some((labels, flagged))) = (&config.debug_slices, &rendered.groups) {
            let (w, h) = (rendered.image.width, rendered.image.height);
            output::write_png_rgb8(path, w, h, &output::group_colours(labels, flagged))?;
        }
        if let Some(path) = &config.stats {
            output::write_json(path, &rendered.stats)?;
        }
        Ok(rendered)
    })
}
