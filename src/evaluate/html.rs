//! `index.html`: one page with the stability table, per scene the charts, the equal-quality
//! tables and the figure, and every run. Images are referenced by relative paths, so the
//! output folder can be moved or served as it is.

use super::Evaluation;
use super::figure::Figure;
use super::frontier::short;
use super::runs::Run;
use super::suite::Suite;
use super::tables::{EqualQuality, Stability, WorstPixels};

/// What the page shows of one scene.
#[derive(Clone, Debug)]
pub struct SceneSection {
    /// Scene name.
    pub name: String,
    /// Chart stems (`charts/<scene>-<reference>-<cost>`; `.png` shown, `.svg` linked).
    pub charts: Vec<String>,
    /// Equal-quality tables.
    pub tables: Vec<EqualQuality>,
    /// The figure, when the scene's reference exists.
    pub figure: Option<Figure>,
}

/// `s` with `&`, `<`, `>` and `"` escaped.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn opt(x: Option<f64>, f: impl Fn(f64) -> String) -> String {
    x.map_or("–".into(), f)
}

fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

fn sci(x: f64) -> String {
    format!("{x:.3e}")
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:1400px;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em}\
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right;font-size:14px}\
th{background:#f3f3f3}td.l,th.l{text-align:left}\
.fail{background:#fdd;color:#b00000;font-weight:bold}\
img.px{image-rendering:pixelated;width:256px}\
img.strip{width:256px;height:14px;display:block}\
.charts img{width:600px;margin:4px}\
code{background:#f3f3f3;padding:0 3px}";

/// On load, `data-images-shown="k/n"` on the body: k of the page's n images decoded. A browser
/// test (tests/evaluate.rs, headless Chromium) reads it to check that the page shows every
/// image it names.
const SHOWN: &str = "<script>addEventListener('load',()=>{const i=[...document.images];\
document.body.dataset.imagesShown=i.filter(x=>x.complete&&x.naturalWidth>0).length+'/'+i.length})\
</script>\n";

fn equal_quality(t: &EqualQuality) -> String {
    let mut s = format!(
        "<h4>Equal quality {}</h4>\n<table><tr><th>target relative MSE</th>",
        t.reference_name()
    );
    for m in &t.methods {
        s += &format!("<th>{}</th>", escape(m));
    }
    s += "</tr>\n";
    for (i, (target, _)) in t.rows.iter().enumerate() {
        s += &format!("<tr><td>{target:.0e}</td>");
        for j in 0..t.methods.len() {
            s += &format!("<td>{}</td>", escape(&t.cell(i, j)));
        }
        s += "</tr>\n";
    }
    s + "</table>\n"
}

fn figure(f: &Figure) -> String {
    let mut s = format!(
        "<h4>Side by side at relative MSE ≈ {} against brute force</h4>\n<table>\
         <tr><th class=\"l\">method (rung)</th><th>image</th>\
         <th>relative error against brute force<img class=\"strip\" src=\"{}\" alt=\"error scale\">\
         0 … ≥ {:.0} %</th>\
         <th>shadow rays per pixel<img class=\"strip\" src=\"{}\" alt=\"rays scale\">0 … ≥ {}</th></tr>\n",
        short(f.target),
        escape(&f.error_scale.0),
        100.0 * f.error_scale.1,
        escape(&f.rays_scale.0),
        f.rays_scale.1
    );
    s += &format!(
        "<tr><td class=\"l\">brute force (reference)</td><td><img class=\"px\" src=\"{}\" \
         alt=\"reference\"></td><td></td><td></td></tr>\n",
        escape(&f.reference)
    );
    if let Some(t) = &f.truth {
        s += &format!(
            "<tr><td class=\"l\">path-traced truth</td><td><img class=\"px\" src=\"{}\" \
             alt=\"truth\"></td><td></td><td></td></tr>\n",
            escape(t)
        );
    }
    for p in &f.panels {
        let r = &p.run;
        s += &format!(
            "<tr><td class=\"l\">{} ({})<br>relative MSE {}<br>{:.1} rays/pixel, {} s</td>\
             <td><img class=\"px\" src=\"{}\" alt=\"{} image\"></td>\
             <td><img class=\"px\" src=\"{}\" alt=\"{} error\"></td>\
             <td><img class=\"px\" src=\"{}\" alt=\"{} rays\"></td></tr>\n",
            escape(&r.method),
            escape(&r.label),
            opt(r.relmse_brute, sci),
            r.rays_mean,
            short(r.seconds),
            escape(&p.image),
            escape(&r.method),
            escape(&p.error),
            escape(&r.method),
            escape(&p.rays),
            escape(&r.method),
        );
    }
    s += "</table>\n";
    for m in &f.missing {
        s += &format!("<p>Not shown: {}</p>\n", escape(m));
    }
    s
}

fn runs_table(runs: &[Run]) -> String {
    let mut s = String::from(
        "<table><tr><th class=\"l\">scene</th><th class=\"l\">method</th><th>rung</th>\
         <th class=\"l\">parameters</th><th class=\"l\">status</th><th>seconds</th>\
         <th>tree s</th><th>gather s</th><th>VPL s</th><th>rays/pixel</th><th>p95</th>\
         <th>rel. MSE (brute)</th><th>RMSE (brute)</th><th>&gt; 5 %</th><th>&gt; 20 %</th>\
         <th>rel. MSE (truth)</th><th>&gt; 20 % (truth)</th><th>failed slices</th>\
         <th class=\"l\">diagnostics</th></tr>\n",
    );
    for r in runs {
        let class = if r.ok() { "" } else { " class=\"fail\"" };
        s += &format!(
            "<tr{class}><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}{}</td><td class=\"l\">{}</td>\
             <td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1}</td><td>{:.0}</td>\
             <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"l\">{}</td></tr>\n",
            escape(&r.scene),
            escape(&r.method),
            r.rung,
            if r.default_rung { " (default)" } else { "" },
            escape(&r.label),
            escape(&r.status),
            short(r.seconds),
            short(r.tree_seconds),
            short(r.gather_seconds),
            short(r.vpl_seconds),
            r.rays_mean,
            r.rays_p95,
            opt(r.relmse_brute, sci),
            opt(r.rmse_brute, sci),
            opt(r.off5_brute, pct),
            opt(r.off20_brute, pct),
            opt(r.relmse_truth, sci),
            opt(r.off20_truth, pct),
            r.failed_slices.map_or("–".into(), |f| f.to_string()),
            escape(&r.diagnostics),
        );
    }
    s + "</table>\n"
}

/// A table of a row per scene and a column per method; `cell` gives each cell's attributes
/// (` class=...`) and text.
fn scene_table<C>(
    methods: &[String],
    rows: &[(String, Vec<C>)],
    cell: impl Fn(&C) -> (String, String),
) -> String {
    let mut s = String::from("<table><tr><th class=\"l\">scene</th>");
    for m in methods {
        s += &format!("<th>{}</th>", escape(m));
    }
    s += "</tr>\n";
    for (scene, cells) in rows {
        s += &format!("<tr><td class=\"l\">{}</td>", escape(scene));
        for c in cells {
            let (attributes, text) = cell(c);
            s += &format!("<td{attributes}>{}</td>", escape(&text));
        }
        s += "</tr>\n";
    }
    s + "</table>\n"
}

fn stability(t: &Stability) -> String {
    scene_table(&t.methods, &t.rows, |c| {
        let class = if c.fails() { " class=\"fail\"" } else { "" };
        let title = match c {
            super::tables::Verdict::RunFailed(why) => format!(" title=\"{}\"", escape(why)),
            _ => String::new(),
        };
        (format!("{class}{title}"), c.text(false))
    })
}

fn worst_pixels(t: &WorstPixels) -> String {
    let table = scene_table(&t.methods, &t.rows, |c| {
        let class = match c {
            super::tables::Match::Unmatched { .. } => " class=\"fail\"",
            _ => "",
        };
        (class.to_string(), c.text())
    });
    format!("<p>{}</p>\n{table}", escape(&t.caption()))
}

/// The whole page.
pub fn page(
    suite: &Suite,
    evaluation: &Evaluation,
    scenes: &[SceneSection],
    stability_table: &Stability,
    worst: &WorstPixels,
) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>manylights evaluation: {name}</title><style>{STYLE}</style></head><body>\n\
         <h1>Evaluation: {name}{quick}</h1>\n<p>Suite <code>{file}</code>, back end {backend}, \
         renderer code <code>{code}</code>. Main method: {main}. Files: \
         <a href=\"runs.csv\">runs.csv</a>, <a href=\"runs.json\">runs.json</a>, \
         <a href=\"equal-quality.md\">equal-quality.md</a>, \
         <a href=\"stability.md\">stability.md</a>.</p>\n",
        name = escape(&suite.name),
        quick = if evaluation.quick { " (--quick)" } else { "" },
        file = escape(&evaluation.suite_file),
        backend = escape(&evaluation.backend),
        code = &evaluation.code[..12.min(evaluation.code.len())],
        main = escape(suite.main.name()),
    );
    if !evaluation.notes.is_empty() {
        s += "<ul>\n";
        for n in &evaluation.notes {
            s += &format!("<li>{}</li>\n", escape(n));
        }
        s += "</ul>\n";
    }
    let failed = evaluation.runs.iter().filter(|r| !r.ok()).count();
    if failed > 0 {
        s += &format!(
            "<p class=\"fail\">{failed} of {} runs failed (red rows below).</p>\n",
            evaluation.runs.len()
        );
    }
    s += "<h2>Stability</h2>\n<p>Share of pixels off by more than 20 % (relative luminance, \
          against brute force) at each method's default setting; a method fails a scene (red) \
          above 1 %. – : no default rung in the suite.</p>\n";
    s += &stability(stability_table);
    s += "<h3>Equal error and worst pixels</h3>\n";
    s += &worst_pixels(worst);
    for sc in scenes {
        s += &format!("<h2>{}</h2>\n", escape(&sc.name));
        for r in evaluation.references.iter().filter(|r| r.scene == sc.name) {
            s += &format!(
                "<p>Reference {}: {} spp, {} s{}, {:.1} rays/pixel, key <code>{}</code>.</p>\n",
                escape(&r.info.kind),
                r.info.spp,
                short(r.info.seconds),
                if r.info.cached {
                    " (from the cache)"
                } else {
                    ""
                },
                r.info.rays_per_pixel,
                &r.info.key[..12.min(r.info.key.len())]
            );
        }
        s += "<div class=\"charts\">\n";
        for c in &sc.charts {
            s += &format!(
                "<a href=\"{c}.svg\"><img src=\"{c}.png\" alt=\"{c}\"></a>\n",
                c = escape(c)
            );
        }
        s += "</div>\n<p>Lines join each method's rungs in ladder order; thick lines and filled \
              markers are its Pareto frontier, hollow markers rungs off it; dashed lines are the \
              target errors. Seconds against brute force are the method's and its light \
              tree's; against the truth, the whole render's.</p>\n";
        for t in &sc.tables {
            s += &equal_quality(t);
        }
        if let Some(f) = &sc.figure {
            s += &figure(f);
        }
    }
    s += "<h2>Every run</h2>\n";
    s += &runs_table(&evaluation.runs);
    s + SHOWN + "</body></html>\n"
}
