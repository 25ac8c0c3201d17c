//! `cdp serve` as installed: the binary copied out of the build tree and started from an
//! empty directory (no `web/` anywhere near it) answers `/` with the viewer's page and
//! `/static/...` with every file of the viewer, byte for byte the repository's `web/`.
mod common;

use common::*;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Kills the server when the test ends, passed or not.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// GET `path` from `addr` (HTTP/1.1, connection closed after): status and body.
fn get(addr: &str, path: &str) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).unwrap();
    let end = answer
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP head");
    let head = String::from_utf8_lossy(&answer[..end]).to_string();
    assert!(
        !head
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked"),
        "{head}"
    );
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, answer[end + 4..].to_vec())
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

    let child = Command::new(&cdp_bin)
        .args(["serve", s(&file), "--addr", "127.0.0.1:0"])
        .current_dir(&empty)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut server = Server(child);
    let mut lines = BufReader::new(server.0.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines
            .next()
            .expect("cdp serve says where the viewer is")
            .unwrap();
        if let Some(rest) = line.strip_prefix("web viewer at http://") {
            break rest.trim_end_matches('/').to_string();
        }
        assert!(!line.contains("web viewer from"), "{line}");
    };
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
