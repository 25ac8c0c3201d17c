//! Part 5 of `cdp-bench breaklines`: the SVG pictures of one coarse level per sample,
//! generalized (the code's defaults) and plain, with a line each in the summary.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use cdp_pyramid::fidelity::{fidelity, FidelityOptions};
use serde_json::json;

use super::builds::{build_one, Config, Sample};
use super::format::{g4, json_line};
use super::svg::level_picture;
use super::LEVELS;

/// Builds each sample generalized and plain and writes the picture of its
/// [`Sample::picture_level`] to `docs`.
pub fn write_pictures(
    md: &mut String,
    samples: &[Sample],
    docs: &Path,
    fopts: &FidelityOptions,
) -> Result<()> {
    writeln!(md, "### Pictures\n")?;
    for s in samples {
        let k = s.picture_level;
        for (tag, c) in [("generalized", Config::DEFAULT_ON), ("plain", Config::Off)] {
            let p = build_one(s, c, LEVELS)?;
            let f = fidelity(&p, &s.lines, fopts);
            let name = format!("{}-level{k}-{tag}.svg", s.name);
            let path = docs.join(&name);
            let svg = level_picture(s, &p, k, c, &f[k]);
            std::fs::write(&path, &svg).with_context(|| format!("writing {}", path.display()))?;
            writeln!(
                md,
                "- `docs/{name}`: {}, level {k} (ε {}), {} triangles, {} real + {} generalized \
                 edges, RMS dev {}, max dev {}",
                c.name(),
                g4(f[k].epsilon),
                f[k].triangles,
                f[k].real_constraints,
                f[k].generalized_constraints,
                g4(f[k].rms_deviation),
                g4(f[k].max_deviation),
            )?;
            json_line(json!({
                "case": "breaklines_svg",
                "file": path.display().to_string(),
                "bytes": svg.len(),
                "sample": s.name,
                "level": k,
                "config": c.key(),
            }));
        }
    }
    Ok(())
}
