//! `cdp` with a PostgreSQL + PostGIS database as the pyramid's place, against the real
//! server of `scripts/with-pg.sh` (`CDP_TEST_PG_URL`; skipped without it outside CI, a
//! failure under CI): `cdp build -o postgresql://...` (password from PGPASSWORD, never
//! printed), then `info`, `extract`, `height` and `validate` on the URL answer what they
//! answer on the SQLite file of the same build, and `cdp list` lists the pyramid.

mod common;
#[path = "../../store/tests/pgserver/mod.rs"]
mod pgserver;

use common::{data, fails, json, ok, run_with_env, s, stdout};
use pgserver::{server, split};
use std::path::Path;
use std::process::Output;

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

#[test]
fn serve_refuses_a_postgresql_url_clearly() {
    let url = "postgresql://u:secret@127.0.0.1:1/db?pyramid=x";
    let e = fails(&common::cdp(&["serve", url]), 1);
    assert!(
        e.contains("postgresql://u@127.0.0.1:1/db?pyramid=x") && e.contains("not served yet"),
        "{e}"
    );
    assert!(!e.contains("secret"), "{e}");
}
