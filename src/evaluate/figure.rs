//! The side-by-side figure (after Fig. 4 of Huo et al. 2015): per scene, for each method at
//! the run nearest to the figure's target error, its image, its error map against brute force
//! and its shadow rays per pixel, the maps of all methods on one shared colour scale. Written
//! as PNG files the HTML lays out; the colour scales are strips of the same palette with their
//! numbers in the HTML.

use std::path::Path;

use super::runs::{FAIL_ERROR, Run, load_files};
use crate::error::Result;
use crate::film::Image;
use crate::output;
use crate::report::relative_errors;

/// One method's row of the figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// The run shown.
    pub run: Run,
    /// Its tonemapped image, error map and rays heatmap, relative to the output folder.
    pub image: String,
    /// See `image`.
    pub error: String,
    /// See `image`.
    pub rays: String,
}

/// One scene's figure.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Scene name.
    pub scene: String,
    /// The target error (relative MSE against brute force).
    pub target: f64,
    /// The brute-force reference, tonemapped.
    pub reference: String,
    /// The path-traced truth, tonemapped, when there is one.
    pub truth: Option<String>,
    /// One panel per method.
    pub panels: Vec<Panel>,
    /// The error maps' colour strip; full scale is this relative error.
    pub error_scale: (String, f64),
    /// The rays heatmaps' colour strip; full scale is this many rays per pixel.
    pub rays_scale: (String, u64),
    /// Methods left out, and why.
    pub missing: Vec<String>,
}

/// The run of `runs` (successful, positive error against brute force) nearest to `target`
/// in log error.
pub fn nearest<'a>(runs: impl Iterator<Item = &'a Run>, target: f64) -> Option<&'a Run> {
    runs.filter(|r| r.ok() && r.relmse_brute.is_some_and(|e| e > 0.0) && !r.files.is_empty())
        .min_by(|a, b| {
            let d = |r: &Run| (r.relmse_brute.unwrap_or(1.0).ln() - target.ln()).abs();
            d(a).total_cmp(&d(b))
        })
}

fn strip(path: &Path, max: u64) -> Result<()> {
    let (w, h) = (256u32, 14u32);
    let counts: Vec<u64> = (0..h)
        .flat_map(|_| (0..w).map(move |x| (x as u64 * max) / (w as u64 - 1)))
        .collect();
    output::write_heatmap(path, w, h, &counts, Some(max))
}

/// Write the figure of `scene` into `out/fig/<scene>/`: `methods` in order, each at its run
/// nearest to `target`.
#[allow(clippy::too_many_arguments)]
pub fn write(
    out: &Path,
    scene: &str,
    methods: &[String],
    runs: &[Run],
    target: f64,
    brute: &Image,
    truth: Option<&Image>,
    exposure: f32,
) -> Result<Figure> {
    let rel = format!("fig/{scene}");
    let dir = out.join(&rel);
    std::fs::create_dir_all(&dir).map_err(|e| crate::error::Error::io(&dir, e))?;
    let reference = format!("{rel}/reference.png");
    output::write_png(&out.join(&reference), brute, exposure)?;
    let truth = match truth {
        Some(t) => {
            let p = format!("{rel}/truth.png");
            output::write_png(&out.join(&p), t, exposure)?;
            Some(p)
        }
        None => None,
    };
    let mut chosen = Vec::new();
    let mut missing = Vec::new();
    for m in methods.iter().filter(|m| m.as_str() != "brute") {
        let Some(run) = nearest(
            runs.iter().filter(|r| r.scene == scene && &r.method == m),
            target,
        ) else {
            missing.push(format!("{m}: no successful run"));
            continue;
        };
        match load_files(out, &run.files) {
            Ok((image, rays)) if image.pixels.len() == brute.pixels.len() => {
                chosen.push((run.clone(), image, rays))
            }
            Ok(_) => missing.push(format!("{m}: its image has another size")),
            Err(e) => missing.push(format!("{m}: {e}")),
        }
    }
    // One scale for all rays heatmaps: the largest 99th percentile (higher counts saturate).
    let rays_max = chosen
        .iter()
        .map(|(_, _, rays)| {
            let mut r = rays.clone();
            r.sort_unstable();
            r.get((r.len().saturating_sub(1)) * 99 / 100)
                .copied()
                .unwrap_or(1)
        })
        .max()
        .unwrap_or(1)
        .max(1);
    // Error maps: black 0 → red at FAIL_ERROR (and above), in steps of 0.1 % of it.
    let steps = 1000u64;
    let mut panels = Vec::new();
    for (run, image, rays) in chosen {
        let stem = format!("{rel}/{}", run.method);
        let (w, h) = (image.width, image.height);
        let image_png = format!("{stem}-image.png");
        output::write_png(&out.join(&image_png), &image, exposure)?;
        let error_png = format!("{stem}-error.png");
        let counts: Vec<u64> = relative_errors(&image, brute)
            .iter()
            .map(|&e| ((e / FAIL_ERROR) * steps as f64).clamp(0.0, steps as f64) as u64)
            .collect();
        output::write_heatmap(&out.join(&error_png), w, h, &counts, Some(steps))?;
        let rays_png = format!("{stem}-rays.png");
        output::write_heatmap(&out.join(&rays_png), w, h, &rays, Some(rays_max))?;
        panels.push(Panel {
            run,
            image: image_png,
            error: error_png,
            rays: rays_png,
        });
    }
    let error_strip = format!("{rel}/error-scale.png");
    strip(&out.join(&error_strip), steps)?;
    let rays_strip = format!("{rel}/rays-scale.png");
    strip(&out.join(&rays_strip), rays_max)?;
    Ok(Figure {
        scene: scene.into(),
        target,
        reference,
        truth,
        panels,
        error_scale: (error_strip, FAIL_ERROR),
        rays_scale: (rays_strip, rays_max),
        missing,
    })
}
