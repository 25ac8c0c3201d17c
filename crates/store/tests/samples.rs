//! Every query of a stored pyramid answers what the pyramid in memory answers, on the
//! sample data of `data/`: jacksboro with its streams, the valley with its breaklines and
//! the LAZ sample, all levels, many windows. The windows' expected triangles and edges come
//! from the brute-force filter of `common` (its own predicates); ids and children from
//! `cdp_pyramid::query::Index`.

mod common;

use cdp_pyramid::Pyramid;
use cdp_store::{write_pyramid, Store, WriteOptions};
use common::{assert_store_answers, pyramid_of};

fn assert_queries_match(name: &str, p: &Pyramid) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.cdp"));
    write_pyramid(&path, p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let s = Store::open(&path).unwrap();
    assert_store_answers(name, p, &s);
}

#[test]
fn jacksboro_with_streams_answers_as_in_memory() {
    let p = pyramid_of("jacksboro.tif", Some("jacksboro-streams.geojson"));
    assert!(!p.edges.is_empty());
    assert_queries_match("jacksboro", &p);
}

#[test]
fn valley_with_breaklines_answers_as_in_memory() {
    let p = pyramid_of("valley.tif", Some("valley-breaklines.geojson"));
    assert!(!p.edges.is_empty());
    assert_queries_match("valley", &p);
}

#[test]
fn laz_sample_answers_as_in_memory() {
    let p = pyramid_of("autzen_trim.laz", None);
    assert_queries_match("autzen", &p);
}
