//! The test cluster of `scripts/with-pg.sh`, for the PostgreSQL tests of cdp-store and of
//! the CLI (which includes this file by path).
#![allow(dead_code)]

/// The cluster's superuser URL from `CDP_TEST_PG_URL`; `None` (the test is skipped) only
/// outside CI: under CI (`CI` set) a missing URL fails the test.
pub fn server() -> Option<String> {
    match std::env::var("CDP_TEST_PG_URL") {
        Ok(u) => Some(u),
        Err(_) if std::env::var_os("CI").is_some() => {
            panic!("CDP_TEST_PG_URL is not set under CI: run the tests through scripts/test.sh (scripts/with-pg.sh)")
        }
        Err(_) => {
            eprintln!("skipped: CDP_TEST_PG_URL is not set (run through scripts/with-pg.sh)");
            None
        }
    }
}

/// `postgresql://USER:PASSWORD@HOST...` as the URL without its password, and the password.
pub fn split(url: &str) -> (String, String) {
    let (scheme, rest) = url.split_once("://").unwrap();
    let (userinfo, hosts) = rest.split_once('@').unwrap();
    let (user, pw) = userinfo.split_once(':').unwrap();
    (format!("{scheme}://{user}@{hosts}"), pw.to_owned())
}
