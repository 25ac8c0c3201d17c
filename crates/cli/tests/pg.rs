//! `cdp` with a PostgreSQL + PostGIS database as the pyramid's place, against the real
//! server of `scripts/with-pg.sh` (`CDP_TEST_PG_URL`; skipped without it outside CI, a
//! failure under CI): `cdp build -o postgresql://...` (password from PGPASSWORD, never
//! printed), then `info`, `extract`, `height` and `validate` on the URL answer what they
//! answer on the SQLite file of the same build, and `cdp list` lists the pyramid; `cdp
//! serve` serves such a pyramid beside a file, and a rebuild while 16 clients read it
//! gives every client whole answers of the old or of the new version.

mod common;
#[path = "../../store/tests/pgserver/mod.rs"]
mod pgserver;

use common::{data, fails, json, ok, run_with_env, s, stdout};
use pgserver::{server, split};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// `cdp ARGS` with `PGPASSWORD` set to `pw`.
fn cdp_pw(pw: &str, args: &[&str]) -> Output {
    run_with_env(
        None,
        args,
        None,
        &[
            ("PGPASSWORD", Some(pw)),
            ("PGPASSFILE", Some("/nonexistent")),
        ],
    )
}

/// `cdp info --json` without what differs between two writes of one pyramid.
fn info_of(o: &Output) -> serde_json::Value {
    let mut v = json(o);
    for k in ["file", "file_size", "created_at"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

#[test]
fn a_pyramid_built_into_postgresql_reads_as_its_sqlite_file_and_validates() {
    let Some(url) = server() else { return };
    let (bare, pw) = split(&url);
    let target = format!("{bare}?pyramid=valley_cli");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("valley.cdp");
    let input = data("valley.tif");
    let lines = data("valley-breaklines.geojson");
    let build = |out: &str| {
        cdp_pw(
            &pw,
            &[
                "build",
                s(&input),
                "--breaklines",
                s(&lines),
                "-o",
                out,
                "--force",
                "--threads",
                "2",
            ],
        )
    };
    let built = ok(&build(&target));
    assert!(built.contains(&format!("wrote {target}")), "{built}");
    assert!(!built.contains(&pw));
    ok(&build(s(&file)));

    let f = s(&file);
    let t = target.as_str();
    assert_eq!(
        info_of(&cdp_pw(&pw, &["info", t, "--json"])),
        info_of(&cdp_pw(&pw, &["info", f, "--json"]))
    );
    let levels = json(&cdp_pw(&pw, &["info", f, "--json"]))["levels"]
        .as_array()
        .unwrap()
        .len();
    for k in 0..levels {
        let k = k.to_string();
        for bbox in [None, Some("500500,5200500,501500,5201500")] {
            let mut args = vec!["extract", "--level", &k, "--format", "json"];
            if let Some(b) = bbox {
                args.extend(["--bbox", b]);
            }
            let from = |p: &str| {
                let mut a = args.clone();
                a.insert(1, p);
                ok(&cdp_pw(&pw, &a))
            };
            assert_eq!(from(t), from(f), "level {k} window {bbox:?}");
        }
        let height = |p: &str| {
            ok(&cdp_pw(
                &pw,
                &["height", p, "--level", &k, "501000", "5201000"],
            ))
        };
        assert_eq!(height(t), height(f));
    }
    ok(&cdp_pw(&pw, &["validate", t]));
    // A password in the URL is used and never printed.
    let with_pw = format!("{url}?pyramid=valley_cli");
    for args in [
        vec!["validate", &with_pw],
        vec!["validate", &with_pw, "--json"],
        vec!["info", &with_pw],
        vec!["fidelity", &with_pw, "--breaklines", s(&lines)],
    ] {
        let o = cdp_pw("", &args);
        let out = ok(&o);
        assert!(
            !out.contains(&pw) && !common::stderr(&o).contains(&pw),
            "{out}"
        );
    }

    let listed = ok(&cdp_pw(&pw, &["list", &bare]));
    assert!(
        listed.lines().any(|l| l.starts_with("valley_cli\t")),
        "{listed}"
    );
    assert!(!listed.contains(&pw));
}

#[test]
fn a_wrong_password_or_an_unreachable_server_fails_before_the_build() {
    let Some(url) = server() else { return };
    let (bare, pw) = split(&url);
    let target = format!("{bare}?pyramid=never_written");
    let input = data("valley.tif");
    let e = fails(
        &cdp_pw("wrong-password", &["build", s(&input), "-o", &target]),
        1,
    );
    assert!(e.contains("password authentication failed"), "{e}");
    assert!(e.contains(&target) && !e.contains("wrong-password"), "{e}");

    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let nowhere = format!("postgresql://postgres@127.0.0.1:{port}/cdp_test?pyramid=x");
    let e = fails(&cdp_pw(&pw, &["info", &nowhere]), 1);
    assert!(e.contains(&nowhere) && !e.contains(&pw), "{e}");
    let e = fails(&cdp_pw(&pw, &["build", s(&input), "-o", &nowhere]), 1);
    assert!(e.contains(&nowhere), "{e}");
    assert!(!Path::new("x").exists());

    let listed = stdout(&cdp_pw(&pw, &["list", &bare]));
    assert!(!listed.contains("never_written"), "{listed}");
}

/// GET `path` from `addr` (HTTP/1.1, connection closed after): status, the
/// `X-Cdp-Version` header (empty if none) and body.
fn get(addr: &str, path: &str) -> (u16, String, Vec<u8>) {
    let (status, head, body) = common::http_get(addr, path, &[]);
    let version = head
        .lines()
        .find_map(|l| l.strip_prefix("x-cdp-version:"))
        .map_or(String::new(), |v| v.trim().to_owned());
    (status, version, body)
}

/// A `cdp serve` process, killed when the test ends, passed or not.
struct Serve(Child);

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `cdp serve ARGS --addr 127.0.0.1:0` with `PGPASSWORD`; the server and its
/// address.
fn serve(pw: &str, args: &[&str]) -> (Serve, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_cdp"))
        .arg("serve")
        .args(args)
        .args(["--addr", "127.0.0.1:0"])
        .env("PGPASSWORD", pw)
        .env("PGPASSFILE", "/nonexistent")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut server = Serve(child);
    let mut lines = BufReader::new(server.0.stderr.take().unwrap()).lines();
    let mut said = String::new();
    let addr = loop {
        let line = match lines.next() {
            Some(l) => l.unwrap(),
            None => panic!("cdp serve stopped: {said}"),
        };
        assert!(!line.contains(pw), "{line}");
        if let Some(rest) = line.strip_prefix("web viewer at http://") {
            break rest.trim_end_matches('/').to_string();
        }
        said.push_str(&line);
        said.push('\n');
    };
    // The rest of its messages, drained so that it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (server, addr)
}

#[test]
fn a_postgresql_pyramid_rebuilt_while_16_clients_read_it_through_cdp_serve_answers_each_from_one_version(
) {
    let Some(url) = server() else { return };
    let (bare, pw) = split(&url);
    let name = "served_rebuilt";
    let target = format!("{bare}?pyramid={name}");
    let dir = tempfile::tempdir().unwrap();
    let input = data("valley.tif");
    let lines = data("valley-breaklines.geojson");
    // Version A without the breaklines, version B with them: their levels differ.
    let build = |out: &str, breaklines: bool| {
        let mut args = vec!["build", s(&input), "-o", out, "--force", "--threads", "1"];
        if breaklines {
            args.extend(["--breaklines", s(&lines)]);
        }
        ok(&cdp_pw(&pw, &args));
    };
    build(&target, false);
    // A file served side by side, from the same server.
    let file = dir.path().join("valley.cdp");
    build(s(&file), false);
    let (_server, addr) = serve(&pw, &[&target, s(&file)]);

    let (status, _, listed) = get(&addr, "/api/pyramids");
    assert_eq!(status, 200);
    let listed: serde_json::Value = serde_json::from_slice(&listed).unwrap();
    let names: Vec<&str> = listed
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, [name, "valley"]);
    let file_version = listed[1]["version"].as_str().unwrap();
    assert!(file_version.starts_with("file-"), "{listed}");
    // The file's answers are its own (the same build as version A).
    let (status, v, info) = get(&addr, &format!("/api/pyramids/{name}"));
    assert_eq!(status, 200);
    assert!(v.starts_with("pg-"), "{v}");
    let info: serde_json::Value = serde_json::from_slice(&info).unwrap();
    let levels = info["levels"].as_array().unwrap().len().min(4);
    let b = &info["bounds"];
    let (x0, y0) = (b["min_x"].as_f64().unwrap(), b["min_y"].as_f64().unwrap());
    let (x1, y1) = (b["max_x"].as_f64().unwrap(), b["max_y"].as_f64().unwrap());
    let at = |f: f64, g: f64| (x0 + f * (x1 - x0), y0 + g * (y1 - y0));
    let mut paths = Vec::new();
    for k in 0..levels {
        for (f, g, h) in [(0.1, 0.2, 0.5), (0.4, 0.3, 0.8), (0.0, 0.0, 1.0)] {
            let (ax, ay) = at(f, g);
            let (bx, by) = at(h, h);
            paths.push(format!(
                "/api/pyramids/{name}/levels/{k}/triangles?bbox={ax},{ay},{bx},{by}"
            ));
        }
        let (hx, hy) = at(0.37, 0.61);
        paths.push(format!(
            "/api/pyramids/{name}/height?x={hx}&y={hy}&level={k}"
        ));
    }
    paths.push(format!("/api/pyramids/{name}/triangles/0/children"));
    let answers = |addr: &str| -> (String, Vec<Vec<u8>>) {
        let mut version = None;
        let bodies = paths
            .iter()
            .map(|p| {
                let (status, v, body) = get(addr, p);
                assert_eq!(status, 200, "{p}: {}", String::from_utf8_lossy(&body));
                assert_eq!(version.get_or_insert_with(|| v.clone()), &v, "{p}");
                body
            })
            .collect();
        (version.unwrap(), bodies)
    };
    let (va, a) = answers(&addr);
    let file_path = |p: &str| p.replace(&format!("/pyramids/{name}/"), "/pyramids/valley/");
    for (p, body) in paths.iter().zip(&a) {
        let (status, v, from_file) = get(&addr, &file_path(p));
        assert_eq!((status, v.as_str()), (200, file_version), "{p}");
        assert!(
            &from_file == body,
            "{p}: the file and version A answer alike"
        );
    }

    // 16 clients read, each through the paths from its own place, until told to stop.
    let stop = Arc::new(AtomicBool::new(false));
    let clients: Vec<_> = (0..16)
        .map(|c| {
            let (addr, paths, stop) = (addr.clone(), paths.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut seen = Vec::new();
                let mut i = c;
                while !stop.load(Ordering::Relaxed) {
                    let (status, v, body) = get(&addr, &paths[i % paths.len()]);
                    seen.push((i % paths.len(), status, v, body));
                    i += 1;
                }
                seen
            })
        })
        .collect();
    std::thread::sleep(std::time::Duration::from_millis(300));
    build(&target, true);
    // Reading on after the publish, until the server has answered from the new version.
    let t0 = std::time::Instant::now();
    while get(&addr, &format!("/api/pyramids/{name}")).1 == va {
        assert!(t0.elapsed().as_secs() < 30, "the new version is not served");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let seen: Vec<_> = clients
        .into_iter()
        .flat_map(|c| c.join().unwrap())
        .collect();
    let (vb, b) = answers(&addr);
    assert_ne!(va, vb);
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert!(
        differ * 2 > paths.len(),
        "versions A and B answer alike to {} of {} requests: the test would not tell them apart",
        paths.len() - differ,
        paths.len()
    );
    let (mut of_a, mut of_b) = (0, 0);
    for (i, status, v, body) in &seen {
        assert_eq!(
            *status,
            200,
            "{}: {}",
            paths[*i],
            String::from_utf8_lossy(body)
        );
        let expected = if *v == va {
            of_a += 1;
            &a[*i]
        } else if *v == vb {
            of_b += 1;
            &b[*i]
        } else {
            panic!("{}: version {v:?}, neither {va} nor {vb}", paths[*i]);
        };
        assert!(
            body == expected,
            "{}: the answer of version {v} is not that version's",
            paths[*i]
        );
    }
    assert!(of_a > 0 && of_b > 0, "{of_a} answers of A, {of_b} of B");
    eprintln!(
        "{} answers during the rebuild: {of_a} of version {va}, {of_b} of {vb}",
        seen.len()
    );
}

#[test]
fn serve_refuses_a_postgresql_url_with_no_pyramid_or_an_unreachable_server_clearly() {
    for (url, says) in [
        (
            "postgresql://u:secret@127.0.0.1:1/db?pyramid=x",
            "127.0.0.1:1",
        ),
        ("postgresql://u:secret@127.0.0.1:1/db", "no pyramid"),
    ] {
        let e = fails(&common::cdp(&["serve", url]), 1);
        let shown = url.replace(":secret", "");
        assert!(e.contains(&shown) && e.contains(says), "{e}");
        assert!(!e.contains("secret"), "{e}");
    }
}
