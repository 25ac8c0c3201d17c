//! Output formatting shared by the commands: numbers, tables, the info summary (text and
//! JSON), progress bars.

use cdp_pyramid::footprint::area::LevelArea;
use cdp_store::{Store, StoredInfo};
use indicatif::{MultiProgress, ProgressDrawTarget};
use std::fmt::Write as _;
use std::io::IsTerminal;

/// An integer with thousands separators: `138,632`.
pub fn int(n: u64) -> String {
    let s = n.to_string();
    let head = match s.len() % 3 {
        0 => 3.min(s.len()),
        r => r,
    };
    let mut out = s[..head].to_string();
    for group in s.as_bytes()[head..].chunks(3) {
        out.push(',');
        out.push_str(std::str::from_utf8(group).expect("digits"));
    }
    out
}

/// A float with about 4 significant digits, fixed notation for ordinary magnitudes:
/// `42.00`, `0.8400`, `1076`, `1.2e-7`.
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-4..=9).contains(&mag) {
        return format!("{v:.3e}");
    }
    let decimals = (3 - mag).max(0) as usize;
    format!("{v:.decimals$}")
}

/// A byte count: `4.2 MiB (4,404,224 bytes)`.
pub fn bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if n < 1024 {
        return format!("{n} bytes");
    }
    let mut v = n as f64 / 1024.0;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {} ({} bytes)", UNITS[u], int(n))
}

/// Seconds, for timings.
pub fn secs(d: std::time::Duration) -> String {
    let s = d.as_secs_f64();
    if s < 10.0 {
        format!("{s:.2} s")
    } else {
        format!("{s:.1} s")
    }
}

/// A text table: the first column left-aligned, the others right-aligned, two spaces
/// between columns.
pub struct Table {
    rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Self {
        Table {
            rows: vec![header.iter().map(|s| s.to_string()).collect()],
        }
    }

    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    pub fn render(&self) -> String {
        let n = self.rows.iter().map(Vec::len).max().unwrap_or(0);
        let width: Vec<usize> = (0..n)
            .map(|c| {
                self.rows
                    .iter()
                    .filter_map(|r| r.get(c))
                    .map(|s| s.chars().count())
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let mut out = String::new();
        for r in &self.rows {
            let mut line = String::new();
            for (c, cell) in r.iter().enumerate() {
                let w = width[c];
                if c == 0 {
                    let _ = write!(line, "{cell:<w$}");
                } else {
                    let _ = write!(line, "  {cell:>w$}");
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out
    }
}

/// The JSON of `cdp info --json` (and `cdp build --json`): the server's
/// `GET /api/pyramids/{name}` answers the same.
pub fn info_json(
    info: &StoredInfo,
    areas: Option<&[LevelArea]>,
    flat: &[cdp_server::info::FlatAreaJson],
) -> String {
    cdp_server::info_json_with(info, areas, flat)
}

/// The replace areas (flat water) of `store` with their figures, empty without any.
pub fn flat_areas(store: &Store) -> anyhow::Result<Vec<cdp_server::info::FlatAreaJson>> {
    cdp_server::info::flat_areas(store).map_err(|e| {
        anyhow::Error::new(e).context(format!(
            "cannot measure the replace areas of {}",
            store.info().path.display()
        ))
    })
}

/// Per replace area: its height, area, rings and vertices, and the area each level covers
/// flat at its height (from the coarsest level).
pub fn flat_table(flat: &[cdp_server::info::FlatAreaJson]) -> String {
    let mut t = Table::new(&[
        "replace area",
        "height",
        "area",
        "rings",
        "vertices",
        "flat area per level",
    ]);
    for (k, a) in flat.iter().enumerate() {
        let per_level: Vec<String> = a.levels.iter().map(|l| num(l.flat_area)).collect();
        t.row(vec![
            k.to_string(),
            a.height.to_string(),
            num(a.area),
            a.rings.len().to_string(),
            int(a.rings.iter().map(|r| r.coordinates.len() as u64).sum()),
            per_level.join(", "),
        ]);
    }
    t.render()
}

/// The footprint areas of every level of `store` (measured from its triangles and rings), or
/// `None` without a footprint.
pub fn footprint_areas(store: &Store) -> anyhow::Result<Option<Vec<LevelArea>>> {
    if store.info().counts.footprint_rings == 0 {
        return Ok(None);
    }
    let p = store.read_pyramid()?;
    Ok(cdp_pyramid::footprint::area::level_areas(&p))
}

/// Per level, the area covered outside the footprint and the footprint's area left
/// uncovered.
pub fn footprint_table(areas: &[LevelArea]) -> String {
    let mut t = Table::new(&["level", "area outside the footprint", "footprint uncovered"]);
    for (k, a) in areas.iter().enumerate() {
        t.row(vec![k.to_string(), num(a.outside), num(a.uncovered)]);
    }
    t.render()
}

/// The vertices of the finest level: every point that is a vertex of some level.
fn finest_vertices(info: &StoredInfo) -> u64 {
    cdp_server::info::finest_vertices(info)
}

/// The per-level table with its totals row, as `cdp info` and `cdp build` print it.
pub fn levels_table(info: &StoredInfo) -> String {
    let b = info.bounds;
    let z_range = b.max_z - b.min_z;
    let mut t = Table::new(&[
        "level",
        "ε",
        "% of z range",
        "vertices",
        "triangles",
        "constraints",
        "real/generalized",
        "max error",
        "RMSE",
    ]);
    for (k, l) in info.levels.iter().enumerate() {
        let pct = if z_range > 0.0 {
            format!("{}%", num(l.epsilon / z_range * 100.0))
        } else {
            "-".into()
        };
        t.row(vec![
            k.to_string(),
            num(l.epsilon),
            pct,
            int(l.vertices),
            int(l.triangles),
            int(l.real_constraints + l.generalized_constraints),
            format!(
                "{}/{}",
                int(l.real_constraints),
                int(l.generalized_constraints)
            ),
            num(l.max_error),
            num(l.rmse),
        ]);
    }
    let c = info.counts;
    t.row(vec![
        "stored".into(),
        String::new(),
        String::new(),
        int(finest_vertices(info)),
        int(c.triangles),
        int(c.edges),
        String::new(),
        String::new(),
        String::new(),
    ]);
    let mut out = t.render();
    let level_tris: u64 = info.levels.iter().map(|l| l.triangles).sum();
    let _ = writeln!(
        out,
        "(stored: each triangle and constraint once for all its levels; {} triangles over all levels, {} links, {} data points)",
        int(level_tris),
        int(c.links),
        int(c.points)
    );
    out
}

/// The header lines of `cdp info`: file, sources, CRS, bounds, format.
pub fn info_header(info: &StoredInfo) -> String {
    let b = info.bounds;
    let mut out = String::new();
    let _ = writeln!(out, "file      {}", info.path.display());
    let _ = writeln!(out, "size      {}", bytes(info.file_size));
    let _ = writeln!(
        out,
        "format    cdp pyramid version {}, written {}{}",
        info.format_version,
        info.created_at,
        info.generator
            .as_deref()
            .map(|g| format!(" by {g}"))
            .unwrap_or_default()
    );
    if !info.meta.sources.is_empty() {
        let _ = writeln!(out, "sources   {}", info.meta.sources.join(", "));
    }
    let crs = info.meta.crs.as_deref().unwrap_or("unknown");
    let crs = match crs.lines().next() {
        Some(first) if crs.len() > 100 || crs.contains('\n') => {
            let short: String = first.chars().take(100).collect();
            format!("{short}…")
        }
        _ => crs.to_string(),
    };
    let _ = writeln!(out, "crs       {crs}");
    let _ = writeln!(
        out,
        "bounds    x {} .. {}, y {} .. {}, z {} .. {}",
        b.min_x, b.max_x, b.min_y, b.max_y, b.min_z, b.max_z
    );
    let _ = writeln!(out, "levels    {}", info.levels.len());
    if let Some(f) = footprint_line(info) {
        let _ = writeln!(out, "footprint {f}");
    }
    if let Some(f) = flat_line(info) {
        let _ = writeln!(out, "replace   {f}");
    }
    let params = &info.meta.build_params;
    if let (Some(size), Some(tiles)) = (params["tile_size"].as_u64(), params["tiles"].as_u64()) {
        let _ = writeln!(
            out,
            "tiling    {tiles} tile(s) of at most {size} × {size} points, merged level by level"
        );
    }
    out
}

/// The footprint in words, if the file has one.
pub fn footprint_line(info: &StoredInfo) -> Option<String> {
    let c = info.counts;
    (c.footprint_rings > 0).then(|| {
        format!(
            "{} ring(s), {} vertices at every level: the surface ends there (no-data cells, clipped and erased areas outside)",
            int(c.footprint_rings),
            int(c.footprint_vertices)
        )
    })
}

/// The replace areas (flat water) in words, if the file has some.
pub fn flat_line(info: &StoredInfo) -> Option<String> {
    (!info.flat.is_empty()).then(|| {
        let heights: Vec<String> = info.flat.iter().map(|a| a.height.to_string()).collect();
        format!(
            "{} area(s) flat at every level, at {}",
            int(info.flat.len() as u64),
            heights.join(", ")
        )
    })
}

/// Where a pyramid argument points: a file, or a `postgresql://` URL.
pub fn location(path: &std::path::Path) -> anyhow::Result<cdp_store::Location> {
    Ok(cdp_store::Location::from_path(path)?)
}

/// Opens a pyramid file or a PostgreSQL pyramid, with the file name (the URL without its
/// password) in the error.
pub fn open_store(path: &std::path::Path) -> anyhow::Result<Store> {
    let at = location(path)?;
    Store::open_location(&at).map_err(|e| {
        let shown = at.to_string();
        if e.to_string().contains(&shown) {
            anyhow::Error::new(e)
        } else {
            anyhow::Error::new(e).context(format!("cannot open pyramid {shown}"))
        }
    })
}

/// A progress-bar container drawing to stderr, hidden if stderr is not a terminal or
/// `quiet` is set.
pub fn progress(quiet: bool) -> MultiProgress {
    let target = if quiet || !std::io::stderr().is_terminal() {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    MultiProgress::with_draw_target(target)
}

/// Checks a level number against the file's levels, with the valid range in the error.
pub fn check_level(info: &StoredInfo, level: u32) -> anyhow::Result<()> {
    let n = info.levels.len();
    if (level as usize) < n {
        return Ok(());
    }
    if n == 0 {
        anyhow::bail!(
            "level {level} is out of range: {} has no levels",
            info.path.display()
        );
    }
    anyhow::bail!(
        "level {level} is out of range: {} has {n} level(s), 0 to {} (0 is the coarsest)",
        info.path.display(),
        n - 1
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers() {
        assert_eq!(int(0), "0");
        assert_eq!(int(999), "999");
        assert_eq!(int(1000), "1,000");
        assert_eq!(int(138632), "138,632");
        assert_eq!(int(1234567), "1,234,567");
        assert_eq!(num(42.0), "42.00");
        assert_eq!(num(0.84), "0.8400");
        assert_eq!(num(1076.0), "1076");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1.25e-7), "1.250e-7");
        assert_eq!(bytes(10), "10 bytes");
        assert_eq!(bytes(2048), "2.0 KiB (2,048 bytes)");
    }

    #[test]
    fn table_aligns() {
        let mut t = Table::new(&["a", "bb"]);
        t.row(vec!["long".into(), "1".into()]);
        assert_eq!(t.render(), "a     bb\nlong   1\n");
    }
}
