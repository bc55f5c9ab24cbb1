//! `manylights evaluate`: the quick suite end to end (CSV rows, charts as PNG and SVG, the
//! HTML's images, resuming with cached references), a failing scene among good ones, and the
//! reference cache's key.

use std::path::{Path, PathBuf};

use manylights::accel::Backend;
use manylights::evaluate::cache::{self, Key, Reference, ReferenceInfo, ReferenceKind};
use manylights::evaluate::suite::Suite;
use manylights::evaluate::{self, Options};
use manylights::film::Image;
use manylights::scene;

#[path = "../src/test_dir.rs"]
mod test_dir;

use test_dir::TempDir;

fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("evaluate-{name}"))
}

fn options(suite: &Path, out: &Path) -> Options {
    Options {
        suite: suite.to_path_buf(),
        out: out.to_path_buf(),
        cache: None,
        quick: false,
        scenes: Vec::new(),
        methods: Vec::new(),
        backend: Backend::default_available(),
        progress: false,
        max_memory: manylights::memory::default_limit(),
        repeats: None,
    }
}

/// A PNG that decodes, with its size.
fn decode_png(path: &Path) -> (u32, u32) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file)
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (info.width, info.height)
}

/// A small check that `text` is XML with an `<svg>` root: after the prolog the first element
/// is `svg`, every tag closes in order, and nothing follows the root.
fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text.as_str();
    let mut root = None;
    let mut closed_root = false;
    while let Some(start) = rest.find('<') {
        assert!(
            !closed_root || rest[..start].trim().is_empty(),
            "{}: text after the root",
            path.display()
        );
        rest = &rest[start..];
        let end = rest
            .find('>')
            .unwrap_or_else(|| panic!("{}: unclosed tag", path.display()));
        let tag = &rest[1..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack
                .pop()
                .unwrap_or_else(|| panic!("{}: stray </{name}>", path.display()));
            assert_eq!(open, name.trim(), "{}: mismatched tags", path.display());
            if stack.is_empty() {
                closed_root = true;
            }
            continue;
        }
        let name = tag
            .split(|c: char| c.is_whitespace() || c == '/')
            .next()
            .unwrap()
            .to_string();
        assert!(!closed_root, "{}: a second root", path.display());
        root.get_or_insert(name.clone());
        if !tag.ends_with('/') {
            stack.push(name);
        }
    }
    assert_eq!(root.as_deref(), Some("svg"), "{}: root", path.display());
    assert!(
        stack.is_empty() && closed_root,
        "{}: unclosed {stack:?}",
        path.display()
    );
}

/// Every `src="…"` and local `href="…"` of the page.
fn page_links(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for (i, _) in html.match_indices(attr) {
            let rest = &html[i + attr.len()..];
            out.push(rest[..rest.find('"').unwrap()].to_string());
        }
    }
    out
}

fn files_with_extension(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files_with_extension(&p, ext));
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
    out
}

/// Open `page` in headless Chromium and return its `data-images-shown` ("k/n": k of its n
/// images decoded, set by the page's script on load); `None` without a Chromium.
fn images_shown_in_chromium(page: &Path) -> Option<String> {
    let chromium = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .find(|p| Path::new(p).is_file())?;
    let o = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--allow-file-access-from-files",
            "--dump-dom",
        ])
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&o.stdout);
    let at = dom.find("data-images-shown=\"").unwrap_or_else(|| {
        panic!(
            "chromium's DOM has no data-images-shown: {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    let rest = &dom[at + "data-images-shown=\"".len()..];
    Some(rest[..rest.find('"').unwrap()].to_string())
}

#[test]
fn the_quick_suite_runs_end_to_end_and_resumes() {
    let suite_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("suites/quick.toml");
    let out = temp_dir("quick");
    let suite = Suite::load(&suite_path).unwrap();
    let evaluation = evaluate::run(&options(&suite_path, &out)).unwrap();

    // One row per scene × method × rung, each ok.
    let expected: usize = suite
        .scenes
        .iter()
        .map(|s| suite.methods_of(s).map(|m| m.rungs.len()).sum::<usize>())
        .sum();
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + expected, "{csv}");
    let (rows, bad) = evaluate::runs::from_csv(&csv);
    assert_eq!(bad, 0);
    assert_eq!(rows, evaluation.runs);
    for s in &suite.scenes {
        for m in suite.methods_of(s) {
            for r in &m.rungs {
                let n = rows
                    .iter()
                    .filter(|x| {
                        x.scene == s.name && x.method == m.kind.name() && x.label == r.label
                    })
                    .count();
                assert_eq!(n, 1, "{} {} {}", s.name, m.kind, r.label);
            }
        }
    }
    for r in &rows {
        assert!(r.ok(), "{r:?}");
        assert!(r.seconds > 0.0 && r.rays_mean > 0.0, "{r:?}");
        // One render: its time is the least and the most.
        assert_eq!(r.repeats, 1, "{r:?}");
        assert_eq!(
            (r.seconds_min, r.seconds_max),
            (r.seconds, r.seconds),
            "{r:?}"
        );
        assert!(r.relmse_brute.is_some() && r.off20_brute.is_some(), "{r:?}");
        if r.method == "brute" {
            assert_eq!(r.relmse_brute, Some(0.0), "brute force against itself");
        }
        if r.method == "sampling-recovery" {
            assert!(r.failed_slices.is_some(), "{r:?}");
        }
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("runs.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), expected);

    // Every chart is a valid PNG and SVG; each scene has its time and rays charts.
    let pngs = files_with_extension(&out.join("charts"), "png");
    let svgs = files_with_extension(&out.join("charts"), "svg");
    assert!(pngs.len() >= 2 * suite.scenes.len(), "{pngs:?}");
    assert_eq!(pngs.len(), svgs.len());
    for p in &pngs {
        assert_eq!(decode_png(p), evaluate::charts::SIZE);
    }
    for s in &svgs {
        check_svg(s);
    }
    for p in files_with_extension(&out.join("fig"), "png") {
        decode_png(&p);
    }

    // The page names every chart and figure image, and every file it names exists.
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let links = page_links(&html);
    for link in &links {
        assert!(
            out.join(link).is_file(),
            "index.html names {link}, which is missing"
        );
    }
    for p in pngs
        .iter()
        .chain(&svgs)
        .chain(&files_with_extension(&out.join("fig"), "png"))
    {
        let rel = p.strip_prefix(&out).unwrap().to_string_lossy().into_owned();
        assert!(links.contains(&rel), "index.html does not show {rel}");
    }
    for s in &suite.scenes {
        assert!(html.contains(&format!("<h2>{}</h2>", s.name)));
    }
    // And a browser shows every image the page names.
    let images = html.matches("<img ").count();
    match images_shown_in_chromium(&out.join("index.html")) {
        Some(shown) => assert_eq!(shown, format!("{images}/{images}")),
        None => {
            eprintln!("SKIPPED: no chromium on this machine; index.html not opened in a browser")
        }
    }
    let md = std::fs::read_to_string(out.join("equal-quality.md")).unwrap();
    assert!(md.contains("| target relative MSE |"), "{md}");
    let stability = std::fs::read_to_string(out.join("stability.md")).unwrap();
    assert!(stability.contains("| scene |"), "{stability}");
    // The main method against each baseline's default at its error and its worst pixels: a
    // row per scene, a cell per baseline (brute force, the reference, is none of them).
    let worst = stability
        .split("## Equal error and worst pixels")
        .nth(1)
        .unwrap_or_else(|| panic!("no worst-pixels table in {stability}"));
    for s in &suite.scenes {
        let row = worst
            .lines()
            .find(|l| l.starts_with(&format!("| {} |", s.name)))
            .unwrap_or_else(|| panic!("no row for {} in {worst}", s.name));
        assert!(row.contains(" s → "), "{row}");
    }
    assert!(!worst.contains("| brute |"), "{worst}");
    assert!(html.contains("<h3>Equal error and worst pixels</h3>"));

    // Run again: every run is found in the CSV and every reference in the cache.
    let again = evaluate::run(&options(&suite_path, &out)).unwrap();
    assert_eq!(again.runs, evaluation.runs);
    assert!(
        again.references.iter().all(|r| r.info.cached),
        "{:?}",
        again.references
    );
    assert!(evaluation.references.iter().all(|r| !r.info.cached));

    // Interrupted after the first few runs: the rest are run, the first are kept.
    let rows_before = evaluate::runs::to_csv(&evaluation.runs[..3]);
    std::fs::write(out.join("runs.csv"), rows_before).unwrap();
    let resumed = evaluate::run(&options(&suite_path, &out)).unwrap();
    assert_eq!(resumed.runs.len(), expected);
    assert_eq!(resumed.runs[..3], evaluation.runs[..3]);
}

#[test]
fn a_failing_scene_is_reported_and_the_rest_go_on() {
    let dir = temp_dir("failing");
    let cornell = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box/cornell-box.toml");
    let suite = dir.join("suite.toml");
    std::fs::write(
        &suite,
        format!(
            "[[scene]]\npath = \"missing.toml\"\n[[scene]]\npath = {:?}\nresolution = [16, 16]\nvpls = 300\n\
             [[method]]\nname = \"lightcuts\"\nladder = [{{ epsilon = 0.05 }}, {{}}]\n",
            cornell.to_str().unwrap()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let e = evaluate::run(&options(&suite, &out)).unwrap();
    assert_eq!(e.runs.len(), 4);
    assert!(
        e.runs[..2]
            .iter()
            .all(|r| !r.ok() && r.status.contains("missing.toml")),
        "{:?}",
        e.runs
    );
    assert!(e.runs[2..].iter().all(|r| r.ok()), "{:?}", e.runs);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("class=\"fail\""));
    let stability = std::fs::read_to_string(out.join("stability.md")).unwrap();
    assert!(stability.contains("**FAIL** run failed"), "{stability}");
}

#[test]
fn repeats_time_every_run_several_times_and_a_resume_asks_for_as_many() {
    let dir = temp_dir("repeats");
    let cornell = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box/cornell-box.toml");
    let write_suite = |repeats: i64| {
        let suite = dir.join(format!("suite-{repeats}.toml"));
        std::fs::write(
            &suite,
            format!(
                "repeats = {repeats}\n[[scene]]\npath = {:?}\nresolution = [16, 16]\nvpls = 300\n\
                 [[method]]\nname = \"lightcuts\"\nladder = [{{ epsilon = 0.05 }}, {{}}]\n\
                 [[method]]\nname = \"sampling-recovery\"\nladder = [{{}}]\n",
                cornell.to_str().unwrap()
            ),
        )
        .unwrap();
        suite
    };
    let out = dir.join("out");
    let suite = write_suite(2);
    let e = evaluate::run(&options(&suite, &out)).unwrap();
    assert_eq!(e.runs.len(), 3);
    for r in &e.runs {
        assert!(r.ok(), "{r:?}");
        // Of two renders the median is the quicker.
        assert_eq!((r.repeats, r.seconds), (2, r.seconds_min), "{r:?}");
        assert!(
            r.seconds_min > 0.0 && r.seconds_min <= r.seconds_max,
            "{r:?}"
        );
        assert!(
            (r.method_seconds + r.tree_seconds - r.seconds).abs() < 1e-9,
            "{r:?}"
        );
    }
    assert!(
        e.notes
            .iter()
            .any(|n| n.contains("median of its 2 renders")),
        "{:?}",
        e.notes
    );
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains(",repeats,seconds_min,seconds_max,")
    );
    // More repeats than the runs have: every run again; as many or fewer: none.
    let more = Options {
        repeats: Some(3),
        ..options(&suite, &out)
    };
    let e3 = evaluate::run(&more).unwrap();
    for r in &e3.runs {
        assert!(r.ok(), "{r:?}");
        assert_eq!(r.repeats, 3, "{r:?}");
        assert!(
            r.seconds_min <= r.seconds && r.seconds <= r.seconds_max,
            "{r:?}"
        );
    }
    // The same images: the errors are the first render's.
    for (a, b) in e.runs.iter().zip(&e3.runs) {
        assert_eq!(a.relmse_brute, b.relmse_brute);
    }
    let again = evaluate::run(&options(&suite, &out)).unwrap();
    assert_eq!(again.runs, e3.runs);
    // Impossible counts are errors, from the suite file and from the option alike.
    let zero = Options {
        repeats: Some(0),
        ..options(&suite, &out)
    };
    let err = evaluate::run(&zero).unwrap_err().to_string();
    assert!(err.contains("--repeats must be 1 to 100, got 0"), "{err}");
    let err = Suite::load(&write_suite(0)).unwrap_err().to_string();
    assert!(err.contains("repeats must be 1 to 100, got 0"), "{err}");
    let err = Suite::load(&write_suite(101)).unwrap_err().to_string();
    assert!(err.contains("got 101"), "{err}");
}

/// A copy of the Cornell box (scene, OBJs, MTL) in its own folder.
fn cornell_copy(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box");
    for f in [
        "cornell-box.toml",
        "room.obj",
        "blocks.obj",
        "cornell-box.mtl",
    ] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    dir.join("cornell-box.toml")
}

fn key_of(
    path: &Path,
    code: &str,
    spp: u32,
    backend: Backend,
    edit: impl Fn(&mut scene::Scene),
) -> Key {
    let mut s = scene::load(path).unwrap();
    edit(&mut s);
    cache::key(code, path, &s, spp, backend, ReferenceKind::Brute).unwrap()
}

#[test]
fn the_cache_key_changes_with_every_input_and_a_cached_reference_is_reused() {
    let dir = temp_dir("key");
    let path = cornell_copy(&dir);
    let base = key_of(&path, "code", 1, Backend::Bvh, |_| {});
    assert_eq!(
        base,
        key_of(&path, "code", 1, Backend::Bvh, |_| {}),
        "deterministic"
    );
    assert!(base.text.contains("file room.obj") && base.text.contains("file cornell-box.mtl"));

    // The renderer's code.
    assert_ne!(
        base.hex,
        key_of(&path, "other code", 1, Backend::Bvh, |_| {}).hex
    );
    // Every setting that changes the image.
    let changed = [
        key_of(&path, "code", 2, Backend::Bvh, |_| {}),
        key_of(&path, "code", 1, Backend::Embree, |_| {}),
        key_of(&path, "code", 1, Backend::Bvh, |s| s.camera.width += 1),
        key_of(&path, "code", 1, Backend::Bvh, |s| s.vpl.count += 1),
        key_of(&path, "code", 1, Backend::Bvh, |s| s.vpl.max_depth += 1),
        key_of(&path, "code", 1, Backend::Bvh, |s| s.seed += 1),
        key_of(&path, "code", 1, Backend::Bvh, |s| {
            s.vpl.clamp_distance = Some(7.0)
        }),
        key_of(&path, "code", 1, Backend::Bvh, |s| {
            s.camera.emission_spp = 64
        }),
    ];
    for k in &changed {
        assert_ne!(k.hex, base.hex, "{}", k.text);
    }
    let truth = {
        let s = scene::load(&path).unwrap();
        cache::key(
            "code",
            &path,
            &s,
            1,
            Backend::Bvh,
            ReferenceKind::Truth { spp: 64 },
        )
        .unwrap()
    };
    assert_ne!(truth.hex, base.hex);

    // One byte of a mesh, of its MTL, of the scene file (a comment: the loaded scene is the
    // same, the key still changes).
    for file in ["room.obj", "cornell-box.mtl", "cornell-box.toml"] {
        let p = dir.join(file);
        let bytes = std::fs::read(&p).unwrap();
        let mut edited = bytes.clone();
        edited.extend_from_slice(b"\n# x\n");
        std::fs::write(&p, &edited).unwrap();
        assert_ne!(
            key_of(&path, "code", 1, Backend::Bvh, |_| {}).hex,
            base.hex,
            "{file}"
        );
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(
            key_of(&path, "code", 1, Backend::Bvh, |_| {}).hex,
            base.hex,
            "{file}"
        );
    }

    // The cache: rendered once, reused while the key is the same.
    let cache_dir = dir.join("cache");
    let renders = std::cell::Cell::new(0);
    let render = || {
        renders.set(renders.get() + 1);
        let mut image = Image::new(2, 2);
        image.pixels[1] = glam::Vec3::new(0.25, 0.5, 1.0);
        Ok(Reference {
            image,
            info: ReferenceInfo {
                kind: "brute".into(),
                ..ReferenceInfo::default()
            },
        })
    };
    let first = cache::obtain(&cache_dir, &base, (2, 2), render).unwrap();
    assert!(!first.info.cached);
    let second = cache::obtain(&cache_dir, &base, (2, 2), render).unwrap();
    assert_eq!(renders.get(), 1, "the cached reference is reused");
    assert!(second.info.cached);
    assert_eq!(second.image, first.image);
    assert!(
        std::fs::read_to_string(cache_dir.join(format!("{}.key.txt", base.hex)))
            .unwrap()
            .contains("code code")
    );
    // Another key renders again; so does a cached image of the wrong size.
    cache::obtain(&cache_dir, &changed[0], (2, 2), render).unwrap();
    assert_eq!(renders.get(), 2);
    cache::obtain(&cache_dir, &base, (3, 2), render).unwrap_or_else(|_| unreachable!());
    assert_eq!(renders.get(), 3);
}

/// The names (without `.toml`) of the TOML files in `folder` of the project, sorted.
fn toml_stems(folder: &str) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(folder))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
            .collect();
    names.sort();
    names
}

#[test]
fn the_shipped_suites_load() {
    // Every suite in suites/ loads, and the seven the README documents are among them.
    let names = toml_stems("suites");
    for name in [
        "default", "quick", "scale", "spp8", "stress", "truth", "emission",
    ] {
        assert!(
            names.iter().any(|n| n == name),
            "suites/{name}.toml is missing"
        );
    }
    for name in &names {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("suites/{name}.toml"));
        let suite = Suite::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        for s in &suite.scenes {
            assert!(
                s.path.is_file() || s.path.ends_with("dragons.toml"),
                "{}",
                s.path.display()
            );
        }
    }
    // The emission suite gives every scene its emitted light's own samples.
    let emission =
        Suite::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("suites/emission.toml")).unwrap();
    assert!(emission.scenes.iter().all(|s| s.emission_spp == Some(256)));
    // The stress suite runs every method on every stress scene.
    let stress =
        Suite::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("suites/stress.toml")).unwrap();
    let scenes = toml_stems("scenes/stress");
    let mut listed: Vec<String> = stress.scenes.iter().map(|s| s.name.clone()).collect();
    listed.sort();
    assert_eq!(scenes, listed);
    for m in manylights::methods::MethodKind::ALL {
        assert!(
            stress.methods.iter().any(|x| x.kind == m),
            "{m} missing from the stress suite"
        );
    }
    for s in &stress.scenes {
        assert!(s.skip.is_empty());
    }
    // Every method has a default rung for the stability verdict, but the path tracer, whose
    // default (1 spp) is only noise: its verdict reads `–`.
    for m in stress.methods.iter().filter(|m| m.kind.name() != "path") {
        assert!(
            m.rungs.iter().any(|r| r.is_default),
            "{}: no default rung",
            m.kind
        );
    }
}
