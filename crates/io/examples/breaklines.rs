//! Prints the breaklines of a file: `cargo run -p cdp-io --example breaklines -- FILE...`.

fn main() {
    for arg in std::env::args().skip(1) {
        match cdp_io::read_breaklines(std::path::Path::new(&arg)) {
            Ok(set) => {
                println!(
                    "{}: {} lines, crs {:?}",
                    set.source,
                    set.lines.len(),
                    set.crs
                );
                for l in &set.lines {
                    println!(
                        "  feature {} part {} id {} label {:?}: {} vertices, has_z {}, closed {}",
                        l.feature_index,
                        l.part,
                        l.id,
                        l.label,
                        l.vertices.len(),
                        l.has_z,
                        l.closed
                    );
                }
            }
            Err(e) => println!("error: {e}"),
        }
    }
}
