//! `cdp serve` as installed: the binary copied out of the build tree and started from an
//! empty directory (no `web/` anywhere near it) answers `/` with the viewer's page and
//! `/static/...` with every file of the viewer, byte for byte the repository's `web/`.
mod common;

use common::*;
use std::path::{Path, PathBuf};

/// GET `path` from `addr`: status and body.
fn get(addr: &str, path: &str) -> (u16, Vec<u8>) {
    let (status, _, body) = http_get(addr, path, &[]);
    (status, body)
}

/// Every file below `dir`, as paths relative to it.
fn files(dir: &Path, under: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir.join(under)).unwrap() {
        let e = e.unwrap();
        let rel = under.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            files(dir, &rel, out);
        } else {
            out.push(rel);
        }
    }
}

#[test]
fn installed_cdp_serves_the_viewer_from_an_empty_directory() {
    let tmp = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let (bin, empty) = (tmp.path().join("bin"), tmp.path().join("empty"));
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(&empty).unwrap();
    let cdp_bin = bin.join("cdp");
    std::fs::copy(env!("CARGO_BIN_EXE_cdp"), &cdp_bin).unwrap();
    let file = tmp.path().join("valley.cdp");
    ok(&cdp(&[
        "build",
        s(&data("valley.tif")),
        "--levels",
        "20",
        "-o",
        s(&file),
    ]));

    let (_server, addr, before) = start_serve(&cdp_bin, &[&file], &empty);
    for line in before {
        assert!(!line.contains("web viewer from"), "{line}");
    }
    assert!(std::fs::read_dir(&empty).unwrap().next().is_none());

    let web = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web");
    let (status, page) = get(&addr, "/");
    assert_eq!(status, 200);
    let index = std::fs::read(web.join("index.html")).unwrap();
    assert!(page == index, "/ is web/index.html");
    let text = String::from_utf8(index).unwrap();
    assert!(text.contains("src=\"/static/viewer.js\""));

    let mut all = Vec::new();
    files(&web.join("static"), Path::new(""), &mut all);
    assert!(all.iter().any(|f| f.ends_with("three.module.min.js")));
    for f in &all {
        let url = format!("/static/{}", f.to_str().unwrap());
        let (status, body) = get(&addr, &url);
        assert_eq!(status, 200, "{url}");
        assert!(
            body == std::fs::read(web.join("static").join(f)).unwrap(),
            "{url} is web/static/{}",
            f.display()
        );
    }
    assert_eq!(get(&addr, "/static/no-such.js").0, 404);
}
