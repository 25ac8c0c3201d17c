//! The pictures of `cdp-bench breaklines`: one level of a pyramid as an SVG, with its
//! breaklines and constraint edges and a title with the level's fidelity figures.

use std::fmt::Write as _;

use cdp_pyramid::build::DEFAULT_RIVER_TOLERANCE;
use cdp_pyramid::fidelity::LevelFidelity;
use cdp_pyramid::{EdgeKind, Pyramid};

use super::builds::{Config, Sample};
use super::format::g4;

/// Escapes text for XML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The page's width, margin and the height of the title and legend above the map (px).
const WIDTH: f64 = 900.0;
const MARGIN: f64 = 10.0;
const HEADER: f64 = 114.0;
/// The number of height shades of the triangles.
const SHADES: usize = 16;

/// Where the terrain goes on the page: its bounds, the scale, and for longitude and latitude
/// the shortening of x by cos(latitude), so that shapes are right.
struct Page {
    bounds: cdp_pyramid::Bounds,
    /// Whether x and y are longitude and latitude.
    geographic: bool,
    mid_lat: f64,
    kx: f64,
    scale: f64,
    height: f64,
}

impl Page {
    fn new(s: &Sample, p: &Pyramid) -> Page {
        Page::of(s.crs.as_deref(), p)
    }

    fn of(crs: Option<&str>, p: &Pyramid) -> Page {
        let b = p.bounds;
        let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
        let geographic = crs
            .is_some_and(|c| c == "EPSG:4326" || c.contains("CRS84") || c.starts_with("GEOGCS"))
            && b.min_x >= -180.0
            && b.max_x <= 180.0
            && b.min_y >= -90.0
            && b.max_y <= 90.0;
        let mid_lat = (b.min_y + b.max_y) / 2.0;
        let kx = if geographic {
            mid_lat.to_radians().cos()
        } else {
            1.0
        };
        let scale = (WIDTH - 2.0 * MARGIN) / (w * kx);
        let height = (HEADER + h * scale + MARGIN).ceil();
        Page {
            bounds: b,
            geographic,
            mid_lat,
            kx,
            scale,
            height,
        }
    }

    fn px(&self, x: f64) -> f64 {
        MARGIN + (x - self.bounds.min_x) * self.kx * self.scale
    }

    fn py(&self, y: f64) -> f64 {
        HEADER + (self.bounds.max_y - y) * self.scale
    }

    /// The start of the page's SVG document, on a white ground.
    fn open(&self) -> String {
        let height = self.height;
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{height}\" \
             viewBox=\"0 0 {WIDTH} {height}\" font-family=\"sans-serif\">\n\
             <rect width=\"{WIDTH}\" height=\"{height}\" fill=\"white\"/>\n"
        )
    }

    /// The range of heights (never 0).
    fn z_range(&self) -> f64 {
        (self.bounds.max_z - self.bounds.min_z).max(f64::MIN_POSITIVE)
    }

    /// Where vertex `v` of `p` goes.
    fn xy(&self, p: &Pyramid, v: u32) -> (f64, f64) {
        let q = p.points[v as usize];
        (self.px(q.x), self.py(q.y))
    }
}

/// A picture of level `k` of `p`: the triangles shaded by height with thin grey edges, the
/// input breaklines in blue, real constraint edges in black, generalized ones in red; a title
/// with the level's figures. About 900 px wide, y up.
pub fn level_picture(s: &Sample, p: &Pyramid, k: usize, c: Config, f: &LevelFidelity) -> String {
    let page = Page::new(s, p);
    let mut out = page.open();
    triangles(&mut out, &page, p, k);
    lines_and_edges(&mut out, &page, s, p, k);
    title_and_legend(&mut out, &page, s, p, k, c, f);
    out.push_str("</svg>\n");
    out
}

/// A picture of level `k` of `p` with a footprint (`cdp-bench footprint`): the triangles
/// shaded by height, the level's rings (its real constraint edges in black, its generalized
/// ones in red), a title with the level's figures.
pub fn footprint_picture(name: &str, crs: Option<&str>, p: &Pyramid, k: usize) -> String {
    let page = Page::of(crs, p);
    let mut out = page.open();
    triangles(&mut out, &page, p, k);
    for (kind, colour) in [
        (EdgeKind::Generalized, "#d62728"),
        (EdgeKind::Real, "black"),
    ] {
        let d = edge_path(&page, p, k, kind);
        let _ = writeln!(
            out,
            "<path fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\" stroke-linecap=\"round\" d=\"{d}\"/>"
        );
    }
    let info = &p.levels[k];
    let lines = [
        format!(
            "{name} — level {k}, ε = {} ({:.2}% of the z range)",
            g4(info.epsilon),
            100.0 * info.epsilon / page.z_range()
        ),
        format!(
            "{} triangles, {} vertices; the level's rings: real edges black, generalized ones (within γ of the ring they skip) red; white: outside the surface",
            info.triangles, info.vertices
        ),
    ];
    title(&mut out, &lines);
    out.push_str("</svg>\n");
    out
}

/// The triangles of level `k`, filled by height, with their edges.
fn triangles(out: &mut String, page: &Page, p: &Pyramid, k: usize) {
    let b = page.bounds;
    let (h, scale, zr) = (b.max_y - b.min_y, page.scale, page.z_range());
    let xy = |v: u32| page.xy(p, v);
    let k32 = k as u32;
    // Triangles, grouped by shade of their mean height.
    let mut groups = vec![String::new(); SHADES];
    for t in p.level_triangles(k32) {
        let v = p.triangles[t as usize].v;
        let z = v.iter().map(|&i| p.points[i as usize].z).sum::<f64>() / 3.0;
        let shade = (((z - b.min_z) / zr) * SHADES as f64).floor() as usize;
        let g = &mut groups[shade.min(SHADES - 1)];
        let [(x0, y0), (x1, y1), (x2, y2)] = v.map(xy);
        let _ = write!(g, "M{x0:.1} {y0:.1}L{x1:.1} {y1:.1}L{x2:.1} {y2:.1}Z");
    }
    // Thinner edges where the triangles are small on the page.
    let triangles = p.levels[k].triangles.max(1) as f64;
    let side = ((WIDTH - 2.0 * MARGIN) * h * scale / triangles).sqrt();
    let stroke = if side < 20.0 { 0.25 } else { 0.4 };
    let _ = writeln!(
        out,
        "<g stroke=\"#8c8c8c\" stroke-width=\"{stroke}\" stroke-linejoin=\"round\">"
    );
    for (i, d) in groups.iter().enumerate() {
        if d.is_empty() {
            continue;
        }
        // Light hypsometric tints: pale green (low), pale yellow, pale brown (high).
        let u = (i as f64 + 0.5) / SHADES as f64;
        const STOPS: [[f64; 3]; 3] = [
            [196.0, 226.0, 186.0],
            [240.0, 236.0, 196.0],
            [226.0, 204.0, 176.0],
        ];
        let (a, c, t) = if u < 0.5 {
            (STOPS[0], STOPS[1], 2.0 * u)
        } else {
            (STOPS[1], STOPS[2], 2.0 * u - 1.0)
        };
        let mix = |j: usize| (a[j] + (c[j] - a[j]) * t).round() as u8;
        let _ = writeln!(
            out,
            "<path fill=\"#{:02x}{:02x}{:02x}\" d=\"{d}\"/>",
            mix(0),
            mix(1),
            mix(2)
        );
    }
    let _ = writeln!(out, "</g>");
}

/// The constraint edges of `kind` of level `k`, as an SVG path.
fn edge_path(page: &Page, p: &Pyramid, k: usize, kind: EdgeKind) -> String {
    let k32 = k as u32;
    let mut d = String::new();
    for e in p
        .edges
        .iter()
        .filter(|e| e.kind == kind && e.first_level <= k32 && k32 <= e.last_level)
    {
        let ((x0, y0), (x1, y1)) = (page.xy(p, e.a), page.xy(p, e.b));
        let _ = write!(d, "M{x0:.1} {y0:.1}L{x1:.1} {y1:.1}");
    }
    d
}

/// The constraint edges of level `k` and the input breaklines.
fn lines_and_edges(out: &mut String, page: &Page, s: &Sample, p: &Pyramid, k: usize) {
    let px = |x: f64| page.px(x);
    let py = |y: f64| page.py(y);
    let edges = |kind: EdgeKind| edge_path(page, p, k, kind);
    // Generalized edges (red, thick) under the input lines (blue) under real edges (black).
    let gen = edges(EdgeKind::Generalized);
    if !gen.is_empty() {
        let _ = writeln!(
            out,
            "<path fill=\"none\" stroke=\"#d62728\" stroke-width=\"2.6\" \
             stroke-linecap=\"round\" stroke-opacity=\"0.9\" d=\"{gen}\"/>"
        );
    }
    let mut d = String::new();
    for l in &s.lines {
        for (j, v) in l.vertices.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.1} {:.1}",
                if j == 0 { 'M' } else { 'L' },
                px(v[0]),
                py(v[1])
            );
        }
        if l.closed {
            d.push('Z');
        }
    }
    let _ = writeln!(
        out,
        "<path fill=\"none\" stroke=\"#1f6fd0\" stroke-width=\"1.1\" \
         stroke-linejoin=\"round\" d=\"{d}\"/>"
    );
    let real = edges(EdgeKind::Real);
    if !real.is_empty() {
        let _ = writeln!(
            out,
            "<path fill=\"none\" stroke=\"black\" stroke-width=\"1.5\" \
             stroke-linecap=\"round\" d=\"{real}\"/>"
        );
    }
}

/// The lines of a title, the first in bold.
fn title(out: &mut String, lines: &[String]) {
    for (i, t) in lines.iter().enumerate() {
        let _ = writeln!(
            out,
            "<text x=\"{MARGIN}\" y=\"{}\" font-size=\"{}\"{}>{}</text>",
            18 + 18 * i,
            if i == 0 { 14 } else { 12 },
            if i == 0 { " font-weight=\"bold\"" } else { "" },
            esc(t)
        );
    }
}

/// The title (the level's figures) and the key of the colours.
fn title_and_legend(
    out: &mut String,
    page: &Page,
    s: &Sample,
    p: &Pyramid,
    k: usize,
    c: Config,
    f: &LevelFidelity,
) {
    let (geographic, mid_lat, zr) = (page.geographic, page.mid_lat, page.z_range());
    let info = &p.levels[k];
    let pct_of = 100.0 * info.epsilon / zr;
    let gen_text = match c {
        Config::On {
            radius,
            gamma,
            line_tolerance,
        } => format!(
            "generalization on (radius {radius} h = {}, γ {gamma} h = {}, line tolerance \
             {line_tolerance} ε, river tolerance {DEFAULT_RIVER_TOLERANCE} ε)",
            g4(info.radius),
            g4(info.gamma)
        ),
        _ => "generalization off".into(),
    };
    let lines = [
        format!(
            "{} — level {k}, ε = {} ({pct_of:.2}% of the z range)",
            s.name,
            g4(info.epsilon)
        ),
        gen_text,
        format!(
            "{} triangles, {} vertices; constraint edges: {} real, {} generalized{}",
            info.triangles,
            info.vertices,
            f.real_constraints,
            f.generalized_constraints,
            if geographic {
                format!("; x (degrees) drawn × cos {mid_lat:.1}°")
            } else {
                String::new()
            }
        ),
        format!(
            "breakline fidelity: max deviation {}, RMS {}, covered {:.1}% (within γ = {}), \
             uphill steps {} (on {} falling lines)",
            g4(f.max_deviation),
            g4(f.rms_deviation),
            100.0 * f.covered_share,
            g4(f.gamma),
            f.uphill_steps,
            f.falling_lines
        ),
    ];
    title(out, &lines);
    let key = [
        ("#8c8c8c", 0.8, "triangles (fill: height)"),
        ("#1f6fd0", 1.5, "input breaklines"),
        ("black", 1.8, "real constraint edges"),
        ("#d62728", 3.0, "generalized edges"),
    ];
    let mut x = MARGIN;
    let y = 18.0 + 18.0 * lines.len() as f64 + 4.0;
    for (color, width, label) in key {
        let _ = writeln!(
            out,
            "<line x1=\"{x}\" y1=\"{:.1}\" x2=\"{}\" y2=\"{:.1}\" stroke=\"{color}\" \
             stroke-width=\"{width}\"/><text x=\"{}\" y=\"{y}\" font-size=\"12\">{}</text>",
            y - 4.0,
            x + 24.0,
            y - 4.0,
            x + 30.0,
            esc(label)
        );
        x += 30.0 + 7.0 * label.len() as f64 + 18.0;
    }
}
