//! What `cdp-io` reads, as builder input (feature `io`): one conversion for the CLI, the
//! benchmarks and the tests.

use crate::breaklines::Line;
use crate::build::GridLayout;

impl From<cdp_io::Breakline> for Line {
    fn from(l: cdp_io::Breakline) -> Line {
        Line {
            id: l.id,
            vertices: l.vertices,
            closed: l.closed,
        }
    }
}

impl From<cdp_io::GridInfo> for GridLayout {
    fn from(g: cdp_io::GridInfo) -> GridLayout {
        GridLayout {
            cols: g.cols,
            rows: g.rows,
            geotransform: g.geotransform,
            pixel_is_point: g.pixel_is_point,
        }
    }
}
