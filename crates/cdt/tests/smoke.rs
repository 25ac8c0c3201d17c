mod common;
use cdp_cdt::{Cdt, Point};
use common::*;

#[test]
fn smoke_bulk_and_incremental() {
    let pts = uniform(1000, 1);
    let cdt = Cdt::bulk(pts.clone()).unwrap();
    assert_valid(&cdt, "bulk");
    assert_eq!(cdt.num_vertices(), 1000);
    let mut inc = Cdt::new();
    for p in &pts {
        inc.insert(*p, 0.0, None).unwrap();
    }
    assert_valid(&inc, "incremental");
    assert_eq!(our_triangles(&cdt), our_triangles(&inc));
}

#[test]
fn smoke_grid() {
    let cdt = Cdt::bulk(grid(30, 20)).unwrap();
    assert_valid(&cdt, "grid");
    assert_eq!(cdt.num_triangles(), 2 * 29 * 19);
    let mut inc = Cdt::new();
    for p in grid(30, 20) {
        inc.insert(p, 0.0, None).unwrap();
    }
    assert_valid(&inc, "grid incremental");
    let _ = Point::new(0.0, 0.0);
}
