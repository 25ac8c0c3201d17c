//! Reads a terrain file and prints a summary: `cargo run --release -p cdp-io --example read -- FILE [POLICY] [CLASSES]`.
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(file) = args.get(1) else {
        eprintln!("usage: read FILE [error|first|mean|min|max] [CLASS,CLASS...]");
        std::process::exit(2);
    };
    let mut opts = cdp_io::ReadOptions::default();
    if let Some(p) = args.get(2) {
        opts.duplicates = p.parse().unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(2)
        });
    }
    if let Some(c) = args.get(3) {
        opts.classes = Some(c.split(',').filter_map(|s| s.parse().ok()).collect());
    }
    let t = Instant::now();
    match cdp_io::read_points(Path::new(file), &opts) {
        Ok(pc) => {
            println!(
                "{}: {} points ({}), {} exact duplicates merged, {} conflicting merged, crs {:?}, grid {:?}, first {:?}, in {:.1} ms",
                pc.source,
                pc.points.len(),
                pc.format,
                pc.merged_duplicates,
                pc.merged_conflicts,
                pc.crs,
                pc.grid,
                pc.points.first(),
                t.elapsed().as_secs_f64() * 1e3
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
