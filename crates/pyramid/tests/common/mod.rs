//! Shared by the pyramid's test files.
#![allow(dead_code)]

use cdp_pyramid::{check, Pyramid};

pub fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(name)
}

/// The pyramid passes its check (the first violations in the message otherwise).
#[track_caller]
pub fn assert_checks(p: &Pyramid, what: &str) {
    let v = check(p);
    assert!(
        v.is_empty(),
        "{what}: {} violations: {:#?}",
        v.len(),
        &v[..v.len().min(10)]
    );
}
