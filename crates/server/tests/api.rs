//! Every route of `cdp serve`, against a real server on 127.0.0.1:0, checked against the
//! `Store` answering the same questions directly.

mod common;

use cdp_server::{decode_mesh_bin, App, Config};
use cdp_store::{EdgeKind, Store};
use common::*;
use serde_json::{json, Value};

fn config() -> Config {
    Config::new(vec![sample_file()])
}

/// Windows of the sample: a corner, the middle, a thin strip, a point, the whole.
fn windows(store: &Store) -> Vec<[f64; 4]> {
    let b = store.info().bounds;
    let (w, h) = (b.max_x - b.min_x, b.max_y - b.min_y);
    vec![
        [b.min_x, b.min_y, b.min_x + w / 4.0, b.min_y + h / 4.0],
        [
            b.min_x + w * 0.3,
            b.min_y + h * 0.35,
            b.min_x + w * 0.6,
            b.min_y + h * 0.7,
        ],
        [b.min_x, b.min_y + h / 2.0, b.max_x, b.min_y + h / 2.0 + 1.0],
        [
            b.min_x + w / 2.0,
            b.min_y + h / 2.0,
            b.min_x + w / 2.0,
            b.min_y + h / 2.0,
        ],
        [
            b.min_x - 10.0,
            b.min_y - 10.0,
            b.max_x + 10.0,
            b.max_y + 10.0,
        ],
        [
            b.max_x + 100.0,
            b.max_y + 100.0,
            b.max_x + 200.0,
            b.max_y + 200.0,
        ],
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lists_and_describes_the_pyramids() {
    let s = start(config()).await;
    let store = Store::open(&sample_file()).unwrap();
    let info = store.info();
    let list = s.get_json("/api/pyramids").await;
    // The file's version: its device, inode, mtime (ns) and size.
    let version = {
        use std::os::unix::fs::MetadataExt;
        let md = std::fs::metadata(sample_file()).unwrap();
        let mtime = md.mtime() as i128 * 1_000_000_000 + md.mtime_nsec() as i128;
        format!("file-{}.{}.{mtime}.{}", md.dev(), md.ino(), md.len())
    };
    assert_eq!(
        list,
        json!([{
            "name": "valley",
            "version": version,
            "levels": info.levels.len(),
            "bounds": serde_json::to_value(info.bounds).unwrap(),
            "crs": info.meta.crs,
        }])
    );
    assert_eq!(list[0]["crs"], "EPSG:32633");
    assert_eq!(list[0]["levels"], 6);

    // Exactly `cdp info --json`.
    let a = s.get("/api/pyramids/valley").await;
    assert_eq!(a.status, 200);
    assert_eq!(a.content_type(), "application/json");
    assert_eq!(a.headers["x-cdp-version"], version.as_str());
    assert_eq!(
        std::str::from_utf8(&a.body).unwrap(),
        cdp_server::info_json(info)
    );
    let j = a.json();
    assert_eq!(j["levels"].as_array().unwrap().len(), 6);
    assert_eq!(j["totals"]["triangles"], info.counts.triangles);
    assert_eq!(j["file"], sample_file().display().to_string());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn triangles_are_the_stores_window_in_json_and_binary() {
    let s = start(config()).await;
    let store = Store::open(&sample_file()).unwrap();
    let mut nonempty = 0;
    for level in 0..store.info().levels.len() as u32 {
        for b in windows(&store) {
            let q = format!(
                "/api/pyramids/valley/levels/{level}/triangles?bbox={}",
                bbox_query(b)
            );
            let want = store.level_window(level, Some(b)).unwrap();
            let got = s.get_json(&q).await;
            assert_eq!(got, expected_mesh(&store, level, b), "{q}");
            assert_eq!(
                got["triangles"].as_array().unwrap().len(),
                want.triangles.len()
            );
            if !want.triangles.is_empty() {
                nonempty += 1;
            }
            // Same JSON with format=json.
            assert_eq!(s.get_json(&format!("{q}&format=json")).await, got);

            // Binary, by parameter and by Accept.
            let bin = s.get(&format!("{q}&format=bin")).await;
            assert_eq!(bin.status, 200);
            assert_eq!(bin.content_type(), "application/octet-stream");
            let by_accept = s.request("GET", &q, Some("application/octet-stream")).await;
            assert_eq!(by_accept.body, bin.body);
            let d = decode_mesh_bin(&bin.body).unwrap();
            assert_eq!(d.level, level);
            assert_eq!(d.epsilon.to_bits(), want.epsilon.to_bits());
            assert_eq!(d.max_error.to_bits(), want.max_error.to_bits());
            assert_eq!(d.vertices.len(), want.vertices.len());
            for (v, (id, p)) in d.vertices.iter().zip(&want.vertices) {
                assert_eq!((v.0, v.1, v.2, v.3), (*id, p.x, p.y, p.z as f32));
            }
            let ids: Vec<[u32; 3]> = d
                .triangles
                .iter()
                .map(|t| t.map(|i| d.vertices[i as usize].0))
                .collect();
            let want_ids: Vec<[u32; 3]> = want.triangles.iter().map(|t| t.1).collect();
            assert_eq!(ids, want_ids);
            let cons: Vec<(u32, u32, u8)> = d
                .constraints
                .iter()
                .map(|c| (d.vertices[c.0 as usize].0, d.vertices[c.1 as usize].0, c.2))
                .collect();
            let want_cons: Vec<(u32, u32, u8)> = want
                .constraints
                .iter()
                .map(|c| {
                    (
                        c.0,
                        c.1,
                        match c.2 {
                            EdgeKind::Real => 1,
                            EdgeKind::Generalized => 2,
                        },
                    )
                })
                .collect();
            assert_eq!(cons, want_cons);
        }
    }
    assert!(nonempty >= 20, "{nonempty} non-empty windows");
    // The breaklines show up as constraints of both kinds somewhere.
    let b = store.info().bounds;
    let whole = format!(
        "/api/pyramids/valley/levels/5/triangles?bbox={}",
        bbox_query([b.min_x, b.min_y, b.max_x, b.max_y])
    );
    let j = s.get_json(&whole).await;
    let kinds: Vec<&str> = j["constraints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c[2].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"real") && kinds.contains(&"generalized"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heights_levels_and_children() {
    let s = start(config()).await;
    let store = Store::open(&sample_file()).unwrap();
    let b = store.info().bounds;

    // Height, inside and at a vertex.
    for level in [0u32, 2, 5] {
        for (fx, fy) in [(0.5, 0.5), (0.13, 0.77), (0.9, 0.2)] {
            let x = b.min_x + fx * (b.max_x - b.min_x);
            let y = b.min_y + fy * (b.max_y - b.min_y);
            let z = store.height(level, x, y).unwrap().unwrap();
            let j = s
                .get_json(&format!(
                    "/api/pyramids/valley/height?x={x}&y={y}&level={level}"
                ))
                .await;
            assert_eq!(j, json!({"x": x, "y": y, "level": level, "z": z}));
        }
    }
    // Outside the hull: 404 with the point.
    let a = s
        .get(&format!(
            "/api/pyramids/valley/height?x={}&y={}&level=1",
            b.max_x + 5.0,
            b.min_y
        ))
        .await;
    let e = a.error(404);
    assert!(e["error"].as_str().unwrap().contains("outside"), "{e}");
    assert_eq!(e["level"], 1);

    // Level for a resolution: the coarsest level with ε ≤ tolerance × units per pixel.
    let eps: Vec<f64> = store.info().levels.iter().map(|l| l.epsilon).collect();
    let bb = bbox_query([b.min_x, b.min_y, b.max_x, b.max_y]);
    let w = b.max_x - b.min_x;
    for (width, tol) in [
        (100.0, 1.0),
        (800.0, 1.0),
        (800.0, 0.5),
        (5000.0, 2.0),
        (1e7, 1.0),
    ] {
        let upp: f64 = w / width;
        let want = eps
            .iter()
            .position(|&e| e <= tol * upp)
            .unwrap_or(eps.len() - 1);
        let j = s
            .get_json(&format!(
                "/api/pyramids/valley/level-for?bbox={bb}&width={width}&tolerance={tol}"
            ))
            .await;
        assert_eq!(
            j,
            json!({"level": want, "epsilon": eps[want], "units_per_pixel": upp}),
            "width {width} tolerance {tol}"
        );
    }
    // The default tolerance is one pixel; a huge window gives the coarsest level, a tiny
    // one the finest.
    let j = s
        .get_json(&format!(
            "/api/pyramids/valley/level-for?bbox={bb}&width=800"
        ))
        .await;
    assert_eq!(
        j["level"],
        eps.iter().position(|&e| e <= w / 800.0).unwrap()
    );
    let j = s
        .get_json("/api/pyramids/valley/level-for?bbox=0,0,1e9,1e9&width=10")
        .await;
    assert_eq!(j["level"], 0);
    let j = s
        .get_json("/api/pyramids/valley/level-for?bbox=0,0,0.001,0.001&width=1000")
        .await;
    assert_eq!(j["level"], eps.len() - 1);

    // Children: a triangle of level 0 that is replaced, and one that lives to the end.
    let mut checked_with_children = 0;
    let mut checked_leaf = 0;
    for id in (0..store.info().counts.triangles as u32).step_by(97) {
        let (t, _) = store.triangle(id).unwrap().unwrap();
        let kids = store.children(id).unwrap();
        let j = s
            .get_json(&format!("/api/pyramids/valley/triangles/{id}/children"))
            .await;
        let want_kids: Vec<Value> = kids
            .iter()
            .map(|&c| {
                let (ct, p) = store.triangle(c).unwrap().unwrap();
                json!({
                    "id": c,
                    "vertices": p.map(|p| [p.x, p.y, p.z]),
                    "first_level": ct.first_level,
                    "last_level": ct.last_level,
                })
            })
            .collect();
        assert_eq!(
            j,
            json!({"triangle": id, "level_range": [t.first_level, t.last_level], "children": want_kids})
        );
        for k in &want_kids {
            assert_eq!(k["first_level"], t.last_level + 1);
        }
        if kids.is_empty() {
            checked_leaf += 1;
        } else {
            checked_with_children += 1;
        }
    }
    assert!(checked_with_children > 5 && checked_leaf > 5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn openapi_describes_every_route() {
    let s = start(config()).await;
    let j = s.get_json("/openapi.json").await;
    assert!(j["openapi"].as_str().unwrap().starts_with("3."));
    let paths = j["paths"].as_object().unwrap();
    for p in [
        "/api/pyramids",
        "/api/pyramids/{name}",
        "/api/pyramids/{name}/levels/{level}/triangles",
        "/api/pyramids/{name}/height",
        "/api/pyramids/{name}/level-for",
        "/api/pyramids/{name}/triangles/{id}/children",
        "/openapi.json",
        "/",
        "/static/{path}",
        "/tiles/{name}/layer.json",
        "/tiles/{name}/{z}/{x}/{y}.terrain",
    ] {
        assert!(paths[p]["get"]["responses"]["200"].is_object(), "{p}");
    }
    // Every $ref resolves.
    fn refs(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    if k == "$ref" {
                        out.push(x.as_str().unwrap().to_string());
                    } else {
                        refs(x, out);
                    }
                }
            }
            Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(&j, &mut all);
    assert!(!all.is_empty());
    for r in all {
        let ptr = r.strip_prefix('#').unwrap();
        assert!(j.pointer(ptr).is_some(), "dangling {r}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serves_the_viewer_files_and_nothing_else() {
    let root = tempfile::tempdir().unwrap();
    let web = root.path().join("web");
    std::fs::create_dir_all(web.join("js")).unwrap();
    std::fs::create_dir_all(web.join("static")).unwrap();
    std::fs::write(web.join("index.html"), "<html>viewer</html>").unwrap();
    std::fs::write(web.join("js/app.js"), "console.log(1)").unwrap();
    std::fs::write(web.join("static/style.css"), "body{}").unwrap();
    std::fs::write(web.join(".env"), "SECRET").unwrap();
    std::fs::write(root.path().join("secret.txt"), "SECRET").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(root.path().join("secret.txt"), web.join("link.txt")).unwrap();

    let mut c = config();
    c.web_dir = Some(web.clone());
    let s = start(c).await;
    let a = s.get("/").await;
    assert_eq!(a.status, 200);
    assert_eq!(a.content_type(), "text/html; charset=utf-8");
    assert_eq!(&a.body[..], b"<html>viewer</html>");
    let a = s.get("/static/js/app.js").await;
    assert_eq!(a.status, 200);
    assert_eq!(a.content_type(), "text/javascript; charset=utf-8");
    assert_eq!(&a.body[..], b"console.log(1)");
    // /static/P falls back to DIR/static/P.
    let a = s.get("/static/style.css").await;
    assert_eq!((a.status.as_u16(), &a.body[..]), (200, &b"body{}"[..]));
    // Edited files are served as they are now (no restart, no embedding).
    std::fs::write(web.join("js/app.js"), "console.log(2)").unwrap();
    assert_eq!(
        &s.get("/static/js/app.js").await.body[..],
        b"console.log(2)"
    );

    for bad in [
        "/static/../secret.txt",
        "/static/..%2fsecret.txt",
        "/static/%2e%2e/secret.txt",
        "/static/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd",
        "/static/js/../../secret.txt",
        "/static/./index.html",
        "/static//etc/passwd",
        "/static/%2Fetc%2Fpasswd",
        "/static/.env",
        "/static/link.txt",
        "/static/js",
        "/static/missing.js",
        "/static/..\\secret.txt",
        "/static/js%00.js",
    ] {
        let a = s.get(bad).await;
        assert!(
            a.status == 404 || a.status == 400,
            "{bad}: {} {}",
            a.status,
            String::from_utf8_lossy(&a.body)
        );
        assert!(
            !String::from_utf8_lossy(&a.body).contains("SECRET"),
            "{bad}"
        );
        a.json();
    }

    // Without --web: the viewer built into the binary, byte for byte the repository's
    // web/ (this test runs from crates/server, where there is no web/ directory).
    assert!(!std::path::Path::new("web").exists());
    let web = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web");
    let s2 = start(config()).await;
    let a = s2.get("/").await;
    assert_eq!(a.status, 200);
    assert_eq!(a.body, std::fs::read(web.join("index.html")).unwrap());
    for (rel, kind) in [
        ("viewer.js", "text/javascript"),
        ("style.css", "text/css"),
        ("vendor/three.module.min.js", "text/javascript"),
    ] {
        let a = s2.get(&format!("/static/{rel}")).await;
        assert_eq!(a.status, 200, "{rel}");
        assert_eq!(
            a.body,
            std::fs::read(web.join("static").join(rel)).unwrap(),
            "{rel}"
        );
        assert!(
            a.content_type().starts_with(kind),
            "{rel}: {}",
            a.content_type()
        );
    }
    for bad in [
        "/static/app.js",
        "/static/../index.html",
        "/static/vendor/../viewer.js",
        "/static/.gitignore",
        "/static/vendor",
    ] {
        let a = s2.get(bad).await;
        assert!(a.status == 404 || a.status == 400, "{bad}: {}", a.status);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_json_errors() {
    let mut c = config();
    c.max_triangles = 500;
    let s = start(c).await;
    let store = Store::open(&sample_file()).unwrap();
    let b = store.info().bounds;
    let whole = bbox_query([b.min_x, b.min_y, b.max_x, b.max_y]);
    let t = |level: &str, q: &str| format!("/api/pyramids/valley/levels/{level}/triangles?{q}");

    // Unknown pyramid: 404, on every route.
    for p in [
        "/api/pyramids/nope".to_string(),
        "/api/pyramids/nope/levels/0/triangles?bbox=0,0,1,1".to_string(),
        "/api/pyramids/nope/height?x=0&y=0&level=0".to_string(),
        "/api/pyramids/nope/level-for?bbox=0,0,1,1&width=10".to_string(),
        "/api/pyramids/nope/triangles/0/children".to_string(),
    ] {
        let e = s.get(&p).await.error(404);
        assert!(e["error"].as_str().unwrap().contains("valley"), "{p}: {e}");
    }

    // Level out of range: 400 with the valid range.
    let e = s.get(&t("6", &format!("bbox={whole}"))).await.error(400);
    assert!(e["error"].as_str().unwrap().contains("0 to 5"), "{e}");
    assert_eq!(
        (e["level"].clone(), e["levels"].clone()),
        (json!(6), json!(6))
    );
    let e = s
        .get("/api/pyramids/valley/height?x=500100&y=5200100&level=99")
        .await
        .error(400);
    assert!(e["error"].as_str().unwrap().contains("0 to 5"), "{e}");
    for level in ["-1", "x", "1.5", "99999999999", "%20"] {
        s.get(&t(level, "bbox=0,0,1,1")).await.error(400);
    }

    // Malformed, inverted, non-finite and missing windows.
    for (q, says) in [
        ("", "missing parameter bbox"),
        ("bbox=", "expected 4"),
        ("bbox=1,2,3", "expected 4"),
        ("bbox=1,2,3,4,5", "expected 4"),
        ("bbox=a,2,3,4", "MINX"),
        ("bbox=1,2,3,NaN", "finite"),
        ("bbox=1,2,inf,4", "finite"),
        ("bbox=-inf,2,3,4", "finite"),
        ("bbox=1,2,3,1e999", "finite"),
        ("bbox=3,2,1,4", "MINX 3 is greater than MAXX 1"),
        ("bbox=1,4,3,2", "MINY 4 is greater than MAXY 2"),
    ] {
        let e = s.get(&t("1", q)).await.error(400);
        assert!(e["error"].as_str().unwrap().contains(says), "{q}: {e}");
    }
    let e = s
        .get(&t("1", "bbox=500000,5200000,500100,5200100&format=xml"))
        .await
        .error(400);
    assert!(e["error"].as_str().unwrap().contains("json or bin"));
    // Bytes that are not UTF-8 in the query.
    s.get(&t("1", "bbox=%FF%FE")).await.error(400);

    // Too large a window: 413 with the count.
    let e = s.get(&t("5", &format!("bbox={whole}"))).await.error(413);
    let count = store
        .count_window(5, [b.min_x, b.min_y, b.max_x, b.max_y])
        .unwrap();
    assert!(count > 500);
    assert_eq!(
        (e["count"].clone(), e["max"].clone()),
        (json!(count), json!(500))
    );
    // ... but a coarse level of the same window is fine.
    s.get_json(&t("0", &format!("bbox={whole}"))).await;

    // Height and level-for parameters.
    for (route, q, says) in [
        ("height", "y=1&level=0", "missing parameter x"),
        ("height", "x=1&level=0", "missing parameter y"),
        ("height", "x=1&y=1", "missing parameter level"),
        ("height", "x=abc&y=1&level=0", "not a number"),
        ("height", "x=1&y=NaN&level=0", "finite"),
        ("height", "x=1&y=1&level=-2", "level"),
        ("level-for", "width=100", "missing parameter bbox"),
        ("level-for", "bbox=0,0,1,1", "missing parameter width"),
        ("level-for", "bbox=0,0,1,1&width=0", "positive"),
        ("level-for", "bbox=0,0,1,1&width=-3", "positive"),
        ("level-for", "bbox=0,0,1,1&width=wide", "not a number"),
        (
            "level-for",
            "bbox=0,0,1,1&width=10&tolerance=-1",
            "negative",
        ),
        ("level-for", "bbox=0,0,1,1&width=10&tolerance=inf", "finite"),
        ("level-for", "bbox=1,0,0,1&width=10", "greater"),
    ] {
        let e = s
            .get(&format!("/api/pyramids/valley/{route}?{q}"))
            .await
            .error(400);
        assert!(
            e["error"].as_str().unwrap().contains(says),
            "{route}?{q}: {e}"
        );
    }

    // Children: bad and unknown ids.
    for id in ["x", "-1", "1.0", "4294967296"] {
        s.get(&format!("/api/pyramids/valley/triangles/{id}/children"))
            .await
            .error(400);
    }
    let n = store.info().counts.triangles;
    let e = s
        .get(&format!("/api/pyramids/valley/triangles/{n}/children"))
        .await
        .error(404);
    assert!(e["error"].as_str().unwrap().contains(&n.to_string()));
    s.get("/api/pyramids/valley/triangles/4294967295/children")
        .await
        .error(404);

    // Unknown routes and methods.
    s.get("/api/nothing").await.error(404);
    s.get("/api/pyramids/valley/levels/0").await.error(404);
    s.request("POST", "/api/pyramids", None).await.error(405);
    s.request("DELETE", "/api/pyramids/valley", None)
        .await
        .error(405);

    // The server is still up and answering.
    s.get_json("/api/pyramids").await;
}

#[test]
fn duplicate_stems_and_bad_files_are_refused_at_start() {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir(d.path().join("other")).unwrap();
    let copy = d.path().join("other/valley.cdp");
    std::fs::copy(sample_file(), &copy).unwrap();
    let err = App::new(&Config::new(vec![sample_file(), copy.clone()]))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("both be served as \"valley\""), "{err}");

    let junk = d.path().join("junk.cdp");
    std::fs::write(&junk, "not a pyramid").unwrap();
    let err = App::new(&Config::new(vec![junk]))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("not a cdp pyramid"), "{err}");
    assert!(App::new(&Config::new(vec![d.path().join("missing.cdp")])).is_err());
    assert!(App::new(&Config::new(vec![])).is_err());

    let mut c = Config::new(vec![copy]);
    c.web_dir = Some(d.path().join("no-such-dir"));
    assert!(App::new(&c).is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serves_several_pyramids() {
    let d = tempfile::tempdir().unwrap();
    let other = d.path().join("valley3.cdp");
    write(&other, &valley(LEVELS_B));
    let s = start(Config::new(vec![sample_file(), other.clone()])).await;
    let list = s.get_json("/api/pyramids").await;
    let names: Vec<(&str, u64)> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["name"].as_str().unwrap(), p["levels"].as_u64().unwrap()))
        .collect();
    assert_eq!(names, vec![("valley", 6), ("valley3", 3)]);
    let store = Store::open(&other).unwrap();
    let b = store.info().bounds;
    let bb = [b.min_x, b.min_y, b.min_x + 500.0, b.min_y + 500.0];
    let j = s
        .get_json(&format!(
            "/api/pyramids/valley3/levels/2/triangles?bbox={}",
            bbox_query(bb)
        ))
        .await;
    assert_eq!(j, expected_mesh(&store, 2, bb));
    s.get(&format!(
        "/api/pyramids/valley3/levels/3/triangles?bbox={}",
        bbox_query(bb)
    ))
    .await
    .error(400);
}

/// The terrain routes are fetched cross-origin (CesiumJS on a site of its own): every answer,
/// errors included, is readable by any origin, and a preflight is answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn terrain_answers_any_origin_errors_and_preflights_included() {
    let s = start(config()).await;
    let origin = [("origin", "http://cesium.example")];
    let layer = s
        .request_with("GET", "/tiles/valley/layer.json", &origin)
        .await;
    assert_eq!(layer.status, 200);
    let available = layer.json()["available"].clone();
    let zoom1 = &available[1][0];
    let beyond = zoom1["endX"].as_u64().unwrap() + 1;
    for (path, status) in [
        ("/tiles/valley/layer.json".to_string(), 200),
        ("/tiles/valley/0/1/0.terrain".to_string(), 200),
        // A column outside zoom 1's available range, an unknown pyramid, a bad tile name.
        (format!("/tiles/valley/1/{beyond}/0.terrain"), 404),
        ("/tiles/nosuch/layer.json".to_string(), 404),
        ("/tiles/nosuch/0/0/0.terrain".to_string(), 404),
        ("/tiles/valley/0/0/0.png".to_string(), 404),
        ("/tiles/valley/z/0/0.terrain".to_string(), 400),
    ] {
        let a = s.request_with("GET", &path, &origin).await;
        assert_eq!(a.status.as_u16(), status, "GET {path}");
        assert_eq!(a.headers["access-control-allow-origin"], "*", "GET {path}");
        assert_eq!(
            a.headers["access-control-expose-headers"], "x-cdp-version",
            "GET {path}"
        );
        if status != 200 {
            a.error(status);
        }
    }
    for path in ["/tiles/valley/layer.json", "/tiles/valley/3/8/5.terrain"] {
        let a = s
            .request_with(
                "OPTIONS",
                path,
                &[
                    ("origin", "http://cesium.example"),
                    ("access-control-request-method", "GET"),
                    ("access-control-request-headers", "authorization, x-app"),
                ],
            )
            .await;
        assert_eq!(a.status, 204, "OPTIONS {path}");
        assert_eq!(a.headers["access-control-allow-origin"], "*");
        let methods = a.headers["access-control-allow-methods"].to_str().unwrap();
        assert!(methods.split(", ").any(|m| m == "GET"), "{methods}");
        assert_eq!(
            a.headers["access-control-allow-headers"],
            "authorization, x-app"
        );
        assert!(a.body.is_empty());
    }
}
