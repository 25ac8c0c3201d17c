//! The PostgreSQL + PostGIS backend against a real server: `scripts/with-pg.sh` (run by
//! `scripts/test.sh`) starts a throwaway cluster and sets `CDP_TEST_PG_URL` to its
//! superuser's URL. Without it the tests are skipped on a developer's machine and fail
//! under CI (`CI` set).
//!
//! A pyramid written to PostgreSQL answers every query as the pyramid in memory and the
//! SQLite file of the same build do; its level views are what QGIS reads; bad URLs,
//! refused connections, wrong passwords, a database without PostGIS and a missing pyramid
//! are clear errors that name the URL without its password; a read-only role reads.

mod common;
mod pgserver;

use cdp_pyramid::Pyramid;
use cdp_store::pg::list_pyramids;
use cdp_store::{
    write_pyramid, write_pyramid_to, Location, PgLocation, Store, StoreError, WriteOptions,
};
use common::{assert_store_answers, pyramid_of};
use pgserver::{server, split};
use postgres::{Client, NoTls};

fn at(url: &str, pyramid: &str) -> PgLocation {
    PgLocation::parse(&format!("{url}?pyramid={pyramid}")).unwrap()
}

fn admin(url: &str) -> Client {
    Client::connect(url, NoTls).unwrap()
}

fn write(at: &PgLocation, p: &Pyramid, force: bool) -> Result<(), StoreError> {
    write_with(at, p, force, false)
}

/// [`write`], with the triangle views if `triangle_views`.
fn write_with(
    at: &PgLocation,
    p: &Pyramid,
    force: bool,
    triangle_views: bool,
) -> Result<(), StoreError> {
    write_pyramid_to(
        &Location::Pg(Box::new(at.clone())),
        p,
        &WriteOptions {
            force,
            triangle_views,
        },
        &mut |_, _, _| {},
    )
}

/// The URL with its password (`postgresql://USER:PASSWORD@...`) replaced.
fn with_password(url: &str, password: &str) -> String {
    let (scheme, rest) = url.split_once("://").unwrap();
    let (userinfo, hosts) = rest.split_once('@').unwrap();
    let user = userinfo.split(':').next().unwrap();
    format!("{scheme}://{user}:{password}@{hosts}")
}

fn password(url: &str) -> String {
    split(url).1
}

#[test]
fn valley_in_postgresql_answers_as_in_memory_and_as_its_sqlite_file() {
    let Some(url) = server() else { return };
    let p = pyramid_of("valley.tif", Some("valley-breaklines.geojson"));
    assert!(!p.edges.is_empty());
    let loc = at(&url, "valley_answers");
    write(&loc, &p, true).unwrap();
    let pg = Store::open_pg(&loc).unwrap();
    assert_store_answers("valley in PostgreSQL", &p, &pg);

    // And exactly what the SQLite file of the same pyramid answers.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("valley.cdp");
    write_pyramid(&file, &p, &WriteOptions::default(), &mut |_, _, _| {}).unwrap();
    let lite = Store::open(&file).unwrap();
    let (a, b) = (lite.info(), pg.info());
    assert_eq!(
        (&a.levels, &a.bounds, &a.meta, a.counts),
        (&b.levels, &b.bounds, &b.meta, b.counts)
    );
    assert!(b.file_size > 0);
    let bb = p.bounds;
    let (w, h) = (bb.max_x - bb.min_x, bb.max_y - bb.min_y);
    for k in 0..p.levels.len() as u32 {
        assert_eq!(
            lite.level_window(k, None).unwrap(),
            pg.level_window(k, None).unwrap()
        );
        for i in 0..20 {
            let f = i as f64 / 20.0;
            let win = [
                bb.min_x + f * w * 0.8,
                bb.min_y + (1.0 - f) * h * 0.7,
                bb.min_x + f * w * 0.8 + w * 0.2,
                bb.min_y + (1.0 - f) * h * 0.7 + h * 0.3,
            ];
            assert_eq!(
                lite.level_window(k, Some(win)).unwrap(),
                pg.level_window(k, Some(win)).unwrap(),
                "level {k} window {win:?}"
            );
            assert_eq!(
                lite.count_window(k, win).unwrap(),
                pg.count_window(k, win).unwrap()
            );
            assert_eq!(
                lite.count_window_blocks(k, win).unwrap(),
                pg.count_window_blocks(k, win).unwrap()
            );
            let (x, y) = (win[0] + 0.37 * w * 0.2, win[1] + 0.61 * h * 0.3);
            assert_eq!(
                lite.height(k, x, y).unwrap().map(f64::to_bits),
                pg.height(k, x, y).unwrap().map(f64::to_bits)
            );
        }
    }
    assert!(list_pyramids(&loc)
        .unwrap()
        .iter()
        .any(|(n, _)| n == "valley_answers"));
}

/// The sum of the 2D areas of the triangles of level `k`.
fn level_area(p: &Pyramid, k: u32) -> f64 {
    p.triangles
        .iter()
        .filter(|t| t.first_level <= k && k <= t.last_level)
        .map(|t| {
            let [a, b, c] = t.v.map(|v| p.points[v as usize]);
            ((b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y)).abs() / 2.0
        })
        .sum()
}

#[test]
fn level_views_are_polygons_and_lines_with_the_crs_srid() {
    let Some(url) = server() else { return };
    let mut p = pyramid_of("valley.tif", Some("valley-breaklines.geojson"));
    p.meta.crs = Some("EPSG:32633".into());
    let mut c = admin(&url);
    // Without the option: the edge views only, no triangle table.
    let loc = at(&url, "valley_views");
    write(&loc, &p, true).unwrap();
    let r = c
        .query_one(
            "SELECT to_regclass('cdp_valley_views.level_0_triangles') IS NULL,
                    to_regclass('cdp_valley_views.level_0_edges') IS NOT NULL",
            &[],
        )
        .unwrap();
    assert!(r.get::<_, bool>(0) && r.get::<_, bool>(1));
    write_with(&loc, &p, true, true).unwrap();
    for k in 0..p.levels.len() as u32 {
        let r = c
            .query_one(
                &format!(
                    "SELECT count(*), sum(ST_Area(geom)), min(ST_SRID(geom)), max(ST_SRID(geom)),
                            bool_and(GeometryType(geom) = 'POLYGON' AND ST_NDims(geom) = 3)
                     FROM cdp_valley_views.level_{k}_triangles"
                ),
                &[],
            )
            .unwrap();
        let (n, area): (i64, f64) = (r.get(0), r.get(1));
        assert_eq!(n as u64, p.levels[k as usize].triangles, "level {k}");
        let want = level_area(&p, k);
        assert!(
            (area - want).abs() <= 1e-9 * want,
            "level {k}: ST_Area sums to {area}, the level's area is {want}"
        );
        assert_eq!((r.get::<_, i32>(2), r.get::<_, i32>(3)), (32633, 32633));
        assert!(r.get::<_, bool>(4));
        let r = c
            .query_one(
                &format!(
                    "SELECT count(*), count(*) FILTER (WHERE kind = 'real'),
                            bool_and(GeometryType(geom) = 'LINESTRING' AND ST_SRID(geom) = 32633)
                     FROM cdp_valley_views.level_{k}_edges"
                ),
                &[],
            )
            .unwrap();
        let li = &p.levels[k as usize];
        assert_eq!(
            r.get::<_, i64>(0) as u64,
            li.real_constraints + li.generalized_constraints
        );
        assert_eq!(r.get::<_, i64>(1) as u64, li.real_constraints);
        assert!(r.get::<_, Option<bool>>(2).unwrap_or(true));
    }
}

#[test]
fn a_rebuild_replaces_the_pyramid_only_with_force_and_drops_the_old_version() {
    let Some(url) = server() else { return };
    let p = common::quadtree(3, 4, 3, 0.5);
    let loc = at(&url, "replaced");
    write(&loc, &p, true).unwrap();
    let old = list_pyramids(&loc).unwrap();
    let e = write(&loc, &p, false).unwrap_err();
    assert!(matches!(e, StoreError::Exists(_)), "{e}");
    assert!(e.to_string().contains("pyramid=replaced"), "{e}");
    write(&loc, &p, true).unwrap();
    let new = list_pyramids(&loc).unwrap();
    let schema_of = |l: &[(String, String)]| {
        l.iter()
            .find(|(n, _)| n == "replaced")
            .map(|x| x.1.clone())
            .unwrap()
    };
    assert_ne!(schema_of(&old), schema_of(&new));
    let gone: bool = admin(&url)
        .query_one(
            "SELECT NOT EXISTS (SELECT 1 FROM pg_namespace WHERE nspname = $1)",
            &[&schema_of(&old)],
        )
        .unwrap()
        .get(0);
    assert!(gone, "the previous version's schema is dropped");
    let s = Store::open_pg(&loc).unwrap();
    assert_eq!(s.read_pyramid().unwrap(), p);
}

/// Version schemas that the catalog does not list: none at any time (a version is made
/// and published by one transaction, and the one it replaces dropped by it), whatever
/// the other tests write meanwhile.
fn orphan_versions(url: &str) -> i64 {
    admin(url)
        .query_one(
            "SELECT count(*) FROM pg_namespace n WHERE n.nspname LIKE 'cdpdata\\_%'
             AND NOT EXISTS (SELECT 1 FROM cdp.pyramids p WHERE p.schema = n.nspname)",
            &[],
        )
        .unwrap()
        .get(0)
}

#[test]
fn a_failed_write_leaves_the_live_version_and_nothing_else() {
    let Some(url) = server() else { return };
    let p = common::quadtree(5, 4, 3, 0.5);
    let loc = at(&url, "kept");
    write(&loc, &p, true).unwrap();
    let mut bad = p.clone();
    bad.triangles[0].v[0] = bad.points.len() as u32;
    assert!(matches!(
        write(&loc, &bad, true),
        Err(StoreError::Invalid(_))
    ));
    assert_eq!(orphan_versions(&url), 0);
    assert_eq!(Store::open_pg(&loc).unwrap().read_pyramid().unwrap(), p);

    // A failure at the very end, once every row and index of the new version is written:
    // the catalog row is locked by another session, and the publish gives up waiting.
    let mut holder = admin(&url);
    let mut tx = holder.transaction().unwrap();
    tx.execute(
        "SELECT 1 FROM cdp.pyramids WHERE name = 'kept' FOR UPDATE",
        &[],
    )
    .unwrap();
    let impatient = PgLocation::parse(&format!(
        "{url}?options=-c%20lock_timeout%3D300&pyramid=kept"
    ))
    .unwrap();
    let q = common::quadtree(6, 4, 3, 0.5);
    let e = write(&impatient, &q, true).unwrap_err();
    assert!(e.to_string().contains("lock timeout"), "{e}");
    tx.rollback().unwrap();
    assert_eq!(orphan_versions(&url), 0);
    assert_eq!(Store::open_pg(&loc).unwrap().read_pyramid().unwrap(), p);
}

/// The message of an error, checked to name the URL without its password.
fn message(e: StoreError, pw: &str) -> String {
    let m = e.to_string();
    assert!(
        pw.is_empty() || !m.contains(pw),
        "the message shows the password: {m}"
    );
    m
}

#[test]
fn bad_urls_refused_connections_wrong_passwords_and_missing_pyramids_are_clear_errors() {
    let Some(url) = server() else { return };
    let pw = password(&url);

    let m = message(
        PgLocation::parse(&format!("{url}?pyramid=Robert');DROP")).unwrap_err(),
        &pw,
    );
    assert!(m.contains("invalid pyramid name"), "{m}");

    // A port nothing listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let refused = format!("postgresql://postgres:{pw}@127.0.0.1:{port}/cdp_test?pyramid=x");
    let m = message(
        Store::open_pg(&PgLocation::parse(&refused).unwrap()).unwrap_err(),
        &pw,
    );
    assert!(
        m.contains(&format!("postgresql://postgres@127.0.0.1:{port}/cdp_test"))
            && m.to_lowercase().contains("refused"),
        "{m}"
    );

    let wrong = at(&with_password(&url, "not-the-password"), "x");
    let e = Store::open_pg(&wrong).unwrap_err();
    let m = message(e, "not-the-password");
    assert!(m.contains("password authentication failed"), "{m}");
    assert!(m.contains("postgresql://postgres@127.0.0.1"), "{m}");

    let e = Store::open_pg(&at(&url, "no_such_pyramid")).unwrap_err();
    assert!(matches!(e, StoreError::NoSuchPyramid { .. }), "{e}");
    let m = message(e, &pw);
    assert!(m.contains("no pyramid no_such_pyramid"), "{m}");

    let e = Store::open_pg(&PgLocation::parse(&url).unwrap()).unwrap_err();
    assert!(message(e, &pw).contains("?pyramid=NAME"));
}

#[test]
fn a_database_without_postgis_is_refused_and_nothing_is_written() {
    let Some(url) = server() else { return };
    let pw = password(&url);
    let mut c = admin(&url);
    c.batch_execute("DROP DATABASE IF EXISTS cdp_no_postgis")
        .unwrap();
    c.batch_execute("CREATE DATABASE cdp_no_postgis").unwrap();
    let base = url.rsplit_once('/').unwrap().0;
    let plain = format!("{base}/cdp_no_postgis");
    let e = write(&at(&plain, "v"), &common::square(), true).unwrap_err();
    assert!(matches!(e, StoreError::NoPostgis { .. }), "{e}");
    let m = message(e, &pw);
    assert!(
        m.contains("/cdp_no_postgis?pyramid=v") && m.contains("CREATE EXTENSION postgis"),
        "{m}"
    );
    let schemas: i64 = admin(&plain)
        .query_one(
            "SELECT count(*) FROM pg_namespace WHERE nspname LIKE 'cdp%'",
            &[],
        )
        .unwrap()
        .get(0);
    assert_eq!(schemas, 0);
}

#[test]
fn a_read_only_role_reads_and_cannot_write() {
    let Some(url) = server() else { return };
    let mut c = admin(&url);
    c.batch_execute(&format!(
        "{}
         DO $$ BEGIN
           IF NOT EXISTS (SELECT 1 FROM pg_roles WHERE rolname = 'cdp_reader') THEN
             CREATE ROLE cdp_reader LOGIN PASSWORD 'reader-pw';
           END IF;
         END $$;
         GRANT CONNECT ON DATABASE cdp_test TO cdp_reader;
         GRANT USAGE ON SCHEMA cdp TO cdp_reader;
         GRANT SELECT ON cdp.pyramids TO cdp_reader;",
        include_str!("../src/pg/catalog.sql")
    ))
    .unwrap();
    let p = common::quadtree(7, 4, 3, 0.5);
    write_with(&at(&url, "shared"), &p, true, true).unwrap();
    let reader = with_password(&url, "reader-pw").replacen("postgres:", "cdp_reader:", 1);
    let s = Store::open_pg(&at(&reader, "shared")).unwrap();
    assert_eq!(s.read_pyramid().unwrap(), p);
    assert!(s.check_index().unwrap().is_empty());
    let e = write(&at(&reader, "shared"), &p, true).unwrap_err();
    assert!(e.to_string().contains("permission denied"), "{e}");
    let mut rc = Client::connect(&reader, NoTls).unwrap();
    let n: i64 = rc
        .query_one("SELECT count(*) FROM cdp_shared.level_0_triangles", &[])
        .unwrap()
        .get(0);
    assert_eq!(n as u64, p.levels[0].triangles);
}

#[test]
fn a_store_of_a_replaced_version_fails_clearly_and_a_new_one_reads_the_new_version() {
    let Some(url) = server() else { return };
    let (p, q) = (
        common::quadtree(11, 4, 3, 0.5),
        common::quadtree(12, 4, 3, 0.5),
    );
    assert_ne!(p, q);
    let loc = at(&url, "swapped");
    write(&loc, &p, true).unwrap();
    let old = Store::open_pg(&loc).unwrap();
    assert_eq!(old.read_pyramid().unwrap(), p);
    let v = old.pg_version().unwrap();
    assert_eq!(old.pg_live_version().unwrap(), Some(v));
    write(&loc, &q, true).unwrap();
    // The old store still reads its version's number, and sees a newer one live.
    assert_eq!(old.pg_version(), Some(v));
    let live = old.pg_live_version().unwrap().unwrap();
    assert!(live > v, "{live} after {v}");
    let e = old.level_window(0, None).unwrap_err();
    assert!(matches!(e, StoreError::VersionGone { .. }), "{e:?}");
    let m = message(e, &password(&url));
    assert!(
        m.contains("pyramid=swapped")
            && m.contains(&format!("cdpdata_{v}"))
            && m.contains("replaced by a newer one"),
        "{m}"
    );
    let new = Store::open_pg(&loc).unwrap();
    assert_eq!(new.pg_version(), Some(live));
    assert_eq!(new.read_pyramid().unwrap(), q);
}
