//! Speed: tracer throughput on the rays a render traces, per back end and thread count, and the
//! methods side by side on one scene.
//!
//! The tracers are timed on the three ray sets of [`crate::verify::ray_sets`]. Each set is
//! traced `repeats` times per configuration and the best time counts, since this machine is
//! shared: compare ratios measured in one run, not absolute numbers across runs.

use std::time::Instant;

use serde::Serialize;

use crate::accel::{Backend, Tracer};
use crate::scene::Scene;
use crate::verify::ray_sets::{RayKind, RaySets, trace};

/// Best rays/s of `repeats` runs of `f` over `rays` rays.
pub fn best_rate(rays: usize, repeats: usize, mut f: impl FnMut() -> usize) -> (f64, usize) {
    let mut best = f64::INFINITY;
    let mut answer = 0;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        answer = std::hint::black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    (rays as f64 / best, answer)
}

/// One measurement.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    /// Back end; "embree-layer" and "embree-raw" are our layer and bare Embree calls on one
    /// thread without rayon, measured interleaved.
    pub backend: String,
    /// Ray kind.
    pub kind: RayKind,
    /// Threads.
    pub threads: usize,
    /// Rays traced per run.
    pub rays: usize,
    /// Best rays per second.
    pub rays_per_second: f64,
    /// Hits or occluded rays (equal across back ends up to edge grazes).
    pub answer: usize,
}

/// A whole tracer benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct TracerBench {
    /// Scene file.
    pub scene: String,
    /// Triangles.
    pub triangles: usize,
    /// Build seconds per back end (all threads).
    pub build_seconds: Vec<(String, f64)>,
    /// Every measurement.
    pub measurements: Vec<Measurement>,
}

impl TracerBench {
    /// Rays/s of a configuration, if measured.
    pub fn rate(&self, backend: &str, kind: RayKind, threads: usize) -> Option<f64> {
        self.measurements
            .iter()
            .find(|m| m.backend == backend && m.kind == kind && m.threads == threads)
            .map(|m| m.rays_per_second)
    }

    /// A plain-text table with the ratios the targets name.
    pub fn table(&self) -> String {
        let mut s = format!("{} ({} triangles)\n", self.scene, self.triangles);
        for (b, t) in &self.build_seconds {
            s += &format!("build {b}: {t:.2} s\n");
        }
        s += &format!(
            "{:<12} {:<8} {:>7} {:>10} {:>12}\n",
            "backend", "rays", "threads", "rays", "Mrays/s"
        );
        for m in &self.measurements {
            s += &format!(
                "{:<12} {:<8} {:>7} {:>10} {:>12.3}\n",
                m.backend,
                m.kind.name(),
                m.threads,
                m.rays,
                m.rays_per_second / 1e6
            );
        }
        let mut threads: Vec<usize> = self.measurements.iter().map(|m| m.threads).collect();
        threads.sort_unstable();
        threads.dedup();
        for &t in &threads {
            for kind in RayKind::ALL {
                if let (Some(e), Some(b)) =
                    (self.rate("embree", kind, t), self.rate("bvh", kind, t))
                {
                    s += &format!(
                        "embree / bvh, {} rays, {t} thread(s): {:.2}x\n",
                        kind.name(),
                        e / b
                    );
                }
            }
        }
        if let (Some(&lo), Some(&hi)) = (threads.first(), threads.last())
            && hi > lo
        {
            for backend in ["embree", "bvh"] {
                for kind in RayKind::ALL {
                    if let (Some(a), Some(b)) =
                        (self.rate(backend, kind, lo), self.rate(backend, kind, hi))
                    {
                        s += &format!(
                            "{backend} scaling {lo} → {hi} threads, {} rays: {:.2}x\n",
                            kind.name(),
                            b / a
                        );
                    }
                }
            }
        }
        for kind in [RayKind::Primary, RayKind::Shadow] {
            if let (Some(l), Some(r)) = (
                self.rate("embree-layer", kind, 1),
                self.rate("embree-raw", kind, 1),
            ) {
                s += &format!(
                    "embree layer / raw embree, {} rays, 1 thread: {:.1} %\n",
                    kind.name(),
                    100.0 * l / r
                );
            }
        }
        s
    }
}

/// Benchmark the back ends in `backends` on `scene` at each thread count in `threads`.
pub fn run_tracers(
    scene: &Scene,
    backends: &[Backend],
    threads: &[usize],
    repeats: usize,
    shadow_per_point: usize,
) -> crate::error::Result<TracerBench> {
    let mut tracers = Vec::new();
    let mut build_seconds = Vec::new();
    for &b in backends {
        let t = Instant::now();
        tracers.push(crate::accel::build(b, scene)?);
        build_seconds.push((b.name().to_string(), t.elapsed().as_secs_f64()));
    }
    let sets = RaySets::new(scene, tracers[0].as_ref(), shadow_per_point);
    let pools = threads
        .iter()
        .map(|&n| crate::config::thread_pool(Some(n)).map(|p| (n, p)))
        .collect::<crate::error::Result<Vec<_>>>()?;
    // Every configuration once per round, best of the rounds: load on this shared machine then
    // falls on all configurations alike.
    let mut measurements = Vec::new();
    for (n, pool) in &pools {
        for tracer in &tracers {
            for kind in RayKind::ALL {
                let rays = sets.get(kind);
                let answer = pool.install(|| trace(tracer.as_ref(), kind, rays));
                measurements.push(Measurement {
                    backend: tracer.backend().name().into(),
                    kind,
                    threads: *n,
                    rays: rays.len(),
                    rays_per_second: 0.0,
                    answer,
                });
            }
        }
    }
    for _ in 0..repeats.max(1) {
        let mut m = measurements.iter_mut();
        for (_, pool) in &pools {
            for tracer in &tracers {
                for kind in RayKind::ALL {
                    let rays = sets.get(kind);
                    let (rate, _) = pool.install(|| {
                        best_rate(rays.len(), 1, || trace(tracer.as_ref(), kind, rays))
                    });
                    let slot = m.next().expect("one slot per configuration");
                    slot.rays_per_second = slot.rays_per_second.max(rate);
                }
            }
        }
    }
    #[cfg(feature = "embree")]
    if backends.contains(&Backend::Embree) {
        measurements.extend(raw_embree(scene, &sets, repeats)?);
    }
    Ok(TracerBench {
        scene: scene.source.display().to_string(),
        triangles: scene.triangles.len(),
        build_seconds,
        measurements,
    })
}

/// Our Embree layer against bare Embree calls on the same rays, one thread, interleaved so that
/// both see the same machine load.
#[cfg(feature = "embree")]
fn raw_embree(
    scene: &Scene,
    sets: &RaySets,
    repeats: usize,
) -> crate::error::Result<Vec<Measurement>> {
    use crate::accel::embree::{EmbreeTracer, RawPrimaryBatch, RawShadowBatch};
    let tracer = EmbreeTracer::new(scene)?;
    let shadow = RawShadowBatch::new(&sets.shadow);
    let primary = RawPrimaryBatch::new(&sets.primary);
    let mut out = Vec::new();
    let (mut layer_s, mut raw_s) = ((0.0f64, 0), (0.0f64, 0));
    let (mut layer_p, mut raw_p) = ((0.0f64, 0), (0.0f64, 0));
    let mut occluded = vec![false; sets.shadow.len()];
    let mut hits = vec![crate::accel::Hit::MISS; sets.primary.len()];
    // Warm up (page in both copies of the rays), then interleave layer and raw calls.
    shadow.occluded_raw(&tracer);
    primary.intersect_raw(&tracer);
    for _ in 0..repeats.max(1) {
        let r = best_rate(sets.shadow.len(), 1, || {
            tracer.occluded(&sets.shadow, &mut occluded);
            occluded.iter().filter(|&&o| o).count()
        });
        layer_s = if r.0 > layer_s.0 { r } else { layer_s };
        let r = best_rate(sets.shadow.len(), 1, || shadow.occluded_raw(&tracer));
        raw_s = if r.0 > raw_s.0 { r } else { raw_s };
        let r = best_rate(sets.primary.len(), 1, || {
            tracer.intersect(&sets.primary, &mut hits);
            hits.iter().filter(|h| h.is_hit()).count()
        });
        layer_p = if r.0 > layer_p.0 { r } else { layer_p };
        let r = best_rate(sets.primary.len(), 1, || primary.intersect_raw(&tracer));
        raw_p = if r.0 > raw_p.0 { r } else { raw_p };
    }
    for (backend, kind, rays, (rate, answer)) in [
        ("embree-layer", RayKind::Shadow, sets.shadow.len(), layer_s),
        ("embree-raw", RayKind::Shadow, sets.shadow.len(), raw_s),
        (
            "embree-layer",
            RayKind::Primary,
            sets.primary.len(),
            layer_p,
        ),
        ("embree-raw", RayKind::Primary, sets.primary.len(), raw_p),
    ] {
        out.push(Measurement {
            backend: backend.into(),
            kind,
            threads: 1,
            rays,
            rays_per_second: rate,
            answer,
        });
    }
    Ok(out)
}

/// One method's row of a method comparison.
#[derive(Clone, Debug, Serialize)]
pub struct MethodRow {
    /// Method name.
    pub method: String,
    /// Wall-clock seconds of the method's own phases (gather points and VPLs excluded).
    pub seconds: f64,
    /// Shadow rays per pixel (mean), including the rays that built reduced matrices.
    pub shadow_rays_per_pixel: f64,
    /// Of those, the rays that built reduced matrices (LightSlice, MRCS), per pixel.
    pub matrix_rays_per_pixel: f64,
    /// Cut size per pixel (mean), for cut methods.
    pub cut_size_per_pixel: Option<f64>,
    /// Seconds the method's shadow rays alone would take at the scene's batched shadow-ray
    /// rate ([`MethodBench::shadow_rays_per_second`]): the least time a method that traces
    /// them can take.
    pub ray_limit_seconds: f64,
    /// For sampling-recovery, the steps that touch every one of the m × n entries of each
    /// reduced matrix (unshadowed values, prediction, shading), in nanoseconds per entry per
    /// thread: the step's share of the wall time × threads / Σ m·n over the slices.
    pub per_entry_ns: Vec<(String, f64)>,
    /// Error against the reference (the brute-force row), if there is one.
    pub error: Option<crate::report::ImageError>,
}

/// Nanoseconds per matrix entry per thread of the per-entry steps of a sampling-recovery
/// render (empty for other methods).
fn per_entry_ns(r: &crate::render::Rendered) -> Vec<(String, f64)> {
    use crate::methods::Diagnostics;
    let Diagnostics::SamplingRecovery(report) = &r.stats.diagnostics else {
        return Vec::new();
    };
    let entries: f64 = report
        .per_slice
        .iter()
        .map(|s| (s.rows * s.cut) as f64)
        .sum();
    if entries == 0.0 {
        return Vec::new();
    }
    ["unshadowed", "prediction", "shading"]
        .iter()
        .map(|&step| {
            let seconds: f64 = r
                .stats
                .method_phases
                .iter()
                .filter(|p| p.name == step)
                .map(|p| p.seconds)
                .sum();
            (
                step.to_string(),
                seconds * r.stats.threads as f64 / entries * 1e9,
            )
        })
        .collect()
}

/// A comparison of methods on one scene, with the same VPLs and gather points.
#[derive(Clone, Debug, Serialize)]
pub struct MethodBench {
    /// Scene file.
    pub scene: String,
    /// Back end.
    pub backend: String,
    /// Image size.
    pub resolution: [u32; 2],
    /// Samples per pixel.
    pub spp: u32,
    /// VPLs.
    pub vpls: usize,
    /// Shadow rays per second of this tracer on this scene, on the same threads, in batches
    /// of 256 (the shadow set of `bench tracers`, best of three, measured before the methods).
    pub shadow_rays_per_second: f64,
    /// One row per method, in the order asked.
    pub rows: Vec<MethodRow>,
}

impl MethodBench {
    /// A plain-text table, with time and rays as ratios to brute force, and each method's
    /// time as a multiple of its ray limit.
    pub fn table(&self) -> String {
        let brute = self.rows.iter().find(|r| r.method == "brute");
        let mut s = format!(
            "{} ({}x{}, {} spp, {} VPLs, {}; shadow rays at {:.2} Mrays/s)\n{:<16} {:>9} {:>9} {:>9} {:>12} {:>10} {:>10} {:>11} {:>9}\n",
            self.scene,
            self.resolution[0],
            self.resolution[1],
            self.spp,
            self.vpls,
            self.backend,
            self.shadow_rays_per_second / 1e6,
            "method",
            "seconds",
            "× limit",
            "speedup",
            "rays/pixel",
            "rays/bf",
            "cut/pixel",
            "rel. MSE",
            "≤ 2ε"
        );
        for r in &self.rows {
            let speedup = brute.map(|b| b.seconds / r.seconds.max(1e-9));
            let rays = brute.map(|b| r.shadow_rays_per_pixel / b.shadow_rays_per_pixel.max(1e-9));
            let limit = (r.ray_limit_seconds > 0.0).then(|| r.seconds / r.ray_limit_seconds);
            s += &format!(
                "{:<16} {:>9.3} {:>9} {:>9} {:>12.1} {:>10} {:>10} {:>11} {:>9}\n",
                r.method,
                r.seconds,
                limit.map_or("-".into(), |x| format!("{x:.1}")),
                speedup.map_or("-".into(), |x| format!("{x:.1}x")),
                r.shadow_rays_per_pixel,
                rays.map_or("-".into(), |x| format!("{:.2} %", 100.0 * x)),
                r.cut_size_per_pixel
                    .map_or("-".into(), |c| format!("{c:.1}")),
                r.error
                    .map_or("-".into(), |e| format!("{:.2e}", e.relative_mse)),
                r.error.map_or("-".into(), |e| format!(
                    "{:.2} %",
                    100.0 * e.within_tolerance
                )),
            );
        }
        s += "× limit: seconds over the seconds the method's shadow rays take at the batched \
              rate above (1 would be all ray tracing).\n";
        for r in self.rows.iter().filter(|r| !r.per_entry_ns.is_empty()) {
            let steps: Vec<String> = r
                .per_entry_ns
                .iter()
                .map(|(step, ns)| format!("{step} {ns:.1}"))
                .collect();
            s += &format!(
                "{}: ns per matrix entry per thread: {}\n",
                r.method,
                steps.join(", ")
            );
        }
        s
    }
}

/// Shadow rays per second of `tracer` on `scene` on the current threads: the shadow set of
/// the tracer benchmark (16 rays per gather point), in batches of 256, best of three.
pub fn shadow_rate(scene: &Scene, tracer: &dyn Tracer) -> f64 {
    let sets = RaySets::new(scene, tracer, 16);
    let rays = sets.get(RayKind::Shadow);
    best_rate(rays.len(), 3, || trace(tracer, RayKind::Shadow, rays)).0
}

/// Render `scene` with each of `methods` on one tracer and compare them with brute force
/// (when it is among them) at tolerance 2ε of the cut parameters.
pub fn run_methods(
    scene: &Scene,
    tracer: &dyn Tracer,
    methods: &[crate::methods::MethodKind],
    settings: &crate::config::RenderSettings,
) -> crate::error::Result<MethodBench> {
    use crate::methods::MethodKind;
    let tolerance = 2.0 * settings.cuts.epsilon as f64;
    let rate = shadow_rate(scene, tracer);
    let mut renders = Vec::new();
    for &m in methods {
        let s = crate::config::RenderSettings {
            method: m,
            ..settings.clone()
        };
        renders.push((m, crate::render::render_scene(scene, tracer, &s)?));
    }
    let reference = renders
        .iter()
        .find(|(m, _)| *m == MethodKind::Brute)
        .map(|(_, r)| r.image.clone());
    let rows = renders
        .iter()
        .map(|(m, r)| MethodRow {
            method: m.name().into(),
            seconds: r.stats.stages.method_and_tree(),
            shadow_rays_per_pixel: r.stats.shadow_rays_per_pixel.mean,
            matrix_rays_per_pixel: r.stats.rays.matrix as f64
                / (r.stats.width as f64 * r.stats.height as f64).max(1.0),
            cut_size_per_pixel: r.stats.cut_size_per_pixel.map(|c| c.mean),
            ray_limit_seconds: r.stats.rays.shadow as f64 / rate,
            per_entry_ns: per_entry_ns(r),
            error: reference
                .as_ref()
                .map(|b| crate::report::ImageError::between(&r.image, b, tolerance)),
        })
        .collect();
    Ok(MethodBench {
        scene: scene.source.display().to_string(),
        backend: tracer.backend().name().into(),
        resolution: [scene.camera.width, scene.camera.height],
        spp: settings.spp,
        // The path tracer makes none: the count of the methods that use them.
        vpls: renders.iter().map(|(_, r)| r.stats.vpls).max().unwrap_or(0),
        shadow_rays_per_second: rate,
        rows,
    })
}
