//! A `postgresql://` location: its URL parsed (the `pyramid` parameter taken out), the
//! password found as libpq finds it, the URL shown without its password, and the
//! connection, with errors that name that URL.

use crate::StoreError;
use postgres::{Client, Config, NoTls};
use std::path::{Path, PathBuf};

/// The longest pyramid name: the version schema `cdp_NAME_VERSION` stays within
/// PostgreSQL's 63 bytes for an identifier.
pub const MAX_NAME: usize = 40;

/// A PostgreSQL database and, if the URL names one, a pyramid in it:
/// `postgresql://USER@HOST:PORT/DB?pyramid=NAME` (or `postgres://`), with the other
/// connection parameters of libpq's URLs (`connect_timeout`, `application_name`, ...).
#[derive(Clone)]
pub struct PgLocation {
    config: Config,
    pyramid: Option<String>,
    /// The URL as given, without its password.
    shown: String,
}

impl std::fmt::Debug for PgLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PgLocation({})", self.shown)
    }
}

impl std::fmt::Display for PgLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.shown)
    }
}

/// Whether `s` is a PostgreSQL URL rather than a path.
pub fn is_pg_url(s: &str) -> bool {
    s.starts_with("postgresql://") || s.starts_with("postgres://")
}

/// Checks a pyramid name: 1 to [`MAX_NAME`] characters of `a-z`, `0-9` and `_`, starting
/// with a letter (so that it is a PostgreSQL identifier that needs no quoting).
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME
        && name.as_bytes()[0].is_ascii_lowercase()
        && name
            .bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "invalid pyramid name {name:?}: expected 1 to {MAX_NAME} characters of a-z, 0-9 and _, starting with a letter"
        ))
    }
}

/// `url` with the password of its user information left out.
fn without_password(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_owned();
    };
    let end = rest.find(['/', '?']).unwrap_or(rest.len());
    let (authority, tail) = rest.split_at(end);
    match authority.rsplit_once('@') {
        Some((user, hosts)) => {
            let user = user.split_once(':').map_or(user, |(u, _)| u);
            format!("{scheme}://{user}@{hosts}{tail}")
        }
        None => url.to_owned(),
    }
}

impl PgLocation {
    /// Parses a `postgresql://` URL. The `pyramid` query parameter, if present, must be a
    /// valid name ([`check_name`]); the other parameters are libpq's.
    pub fn parse(url: &str) -> Result<PgLocation, StoreError> {
        let shown = without_password(url);
        let bad = |reason: String| StoreError::BadUrl {
            url: shown.clone(),
            reason,
        };
        if !is_pg_url(url) {
            return Err(bad(
                "expected postgresql://USER@HOST:PORT/DB?pyramid=NAME".into()
            ));
        }
        let (base, query) = url.split_once('?').unwrap_or((url, ""));
        let mut pyramid = None;
        let mut rest = Vec::new();
        for kv in query.split('&').filter(|kv| !kv.is_empty()) {
            match kv.split_once('=') {
                Some(("pyramid", v)) => {
                    check_name(v).map_err(bad)?;
                    if pyramid.replace(v.to_owned()).is_some() {
                        return Err(bad("the pyramid parameter is given twice".into()));
                    }
                }
                _ => rest.push(kv),
            }
        }
        let libpq = if rest.is_empty() {
            base.to_owned()
        } else {
            format!("{base}?{}", rest.join("&"))
        };
        let mut config: Config = libpq
            .parse()
            .map_err(|e: postgres::Error| bad(e.to_string()))?;
        if config.get_hosts().is_empty() {
            config.host("localhost");
        }
        if config.get_user().is_none() {
            let user = std::env::var("PGUSER")
                .or_else(|_| std::env::var("USER"))
                .map_err(|_| bad("no user: give USER@ in the URL (or set PGUSER)".into()))?;
            config.user(&user);
        }
        if config.get_dbname().is_none() {
            let user = config.get_user().expect("set above").to_owned();
            config.dbname(&user);
        }
        Ok(PgLocation {
            config,
            pyramid,
            shown,
        })
    }

    /// The pyramid the URL names (`?pyramid=NAME`), if any.
    pub fn pyramid(&self) -> Option<&str> {
        self.pyramid.as_deref()
    }

    /// The pyramid the URL names, or an error saying that one is needed.
    pub fn required_pyramid(&self) -> Result<&str, StoreError> {
        self.pyramid().ok_or_else(|| StoreError::BadUrl {
            url: self.shown.clone(),
            reason: "no pyramid: add ?pyramid=NAME".into(),
        })
    }

    /// The URL of the database, without its password and its parameters: the same for
    /// every pyramid of one database.
    pub fn database_url(&self) -> &str {
        self.shown.split_once('?').map_or(&*self.shown, |(b, _)| b)
    }

    /// The same database with another pyramid.
    pub fn with_pyramid(&self, name: &str) -> Result<PgLocation, StoreError> {
        check_name(name).map_err(|reason| StoreError::BadUrl {
            url: self.shown.clone(),
            reason,
        })?;
        let base = self.database_url();
        Ok(PgLocation {
            config: self.config.clone(),
            pyramid: Some(name.to_owned()),
            shown: format!("{base}?pyramid={name}"),
        })
    }

    /// An error of this location, with the URL (without its password) in it.
    pub(crate) fn error(&self, e: impl std::fmt::Display) -> StoreError {
        StoreError::Pg {
            url: self.shown.clone(),
            message: e.to_string(),
        }
    }

    /// Connects, with the password from the URL, else `PGPASSWORD`, else the password
    /// file (`PGPASSFILE`, or `~/.pgpass`, as libpq reads it).
    pub fn connect(&self) -> Result<Client, StoreError> {
        let mut config = self.config.clone();
        if config.get_password().is_none() {
            if let Some(pw) = self.password() {
                config.password(pw);
            }
        }
        config.connect(NoTls).map_err(|e| self.error(explain(&e)))
    }

    /// The password of libpq's rules when the URL has none.
    fn password(&self) -> Option<String> {
        if let Ok(pw) = std::env::var("PGPASSWORD") {
            return Some(pw);
        }
        let file = std::env::var_os("PGPASSFILE")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".pgpass")))?;
        let text = read_private(&file)?;
        let host = match self.config.get_hosts().first() {
            Some(postgres::config::Host::Tcp(h)) => h.clone(),
            #[cfg(unix)]
            Some(postgres::config::Host::Unix(p)) => p.display().to_string(),
            None => "localhost".into(),
        };
        let port = self.config.get_ports().first().copied().unwrap_or(5432);
        pgpass_lookup(
            &text,
            [
                &host,
                &port.to_string(),
                self.config.get_dbname().unwrap_or(""),
                self.config.get_user().unwrap_or(""),
            ],
        )
    }
}

/// The password file's text, unless it is readable by others than its owner (libpq
/// ignores such a file, and so do we).
fn read_private(file: &Path) -> Option<String> {
    let md = std::fs::metadata(file).ok()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if md.permissions().mode() & 0o077 != 0 {
            eprintln!(
                "warning: password file {} has group or world access; it is ignored (chmod 0600)",
                file.display()
            );
            return None;
        }
    }
    if !md.is_file() {
        return None;
    }
    std::fs::read_to_string(file).ok()
}

/// The password of the first line of a `.pgpass` text matching `host:port:db:user`
/// (fields `*` match anything; `\:` and `\\` are a colon and a backslash).
fn pgpass_lookup(text: &str, want: [&str; 4]) -> Option<String> {
    for line in text.lines() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let mut fields = vec![String::new()];
        let mut chars = line.chars();
        while let Some(c) = chars.next() {
            match c {
                '\\' => {
                    if let Some(n) = chars.next() {
                        fields.last_mut().expect("one").push(n);
                    }
                }
                ':' if fields.len() < 5 => fields.push(String::new()),
                c => fields.last_mut().expect("one").push(c),
            }
        }
        if fields.len() == 5 && (0..4).all(|i| fields[i] == "*" || fields[i] == want[i]) {
            return fields.pop();
        }
    }
    None
}

/// The error with its causes (the postgres crate puts the server's or the socket's reason
/// in the source), for [`PgLocation::error`].
pub(crate) fn explain(e: &postgres::Error) -> String {
    use std::error::Error;
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let c_s = c.to_string();
        if !s.contains(&c_s) {
            s.push_str(": ");
            s.push_str(&c_s);
        }
        cur = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_url_is_shown_without_its_password() {
        assert_eq!(
            without_password("postgresql://u:secret@h:5/db?pyramid=a"),
            "postgresql://u@h:5/db?pyramid=a"
        );
        assert_eq!(
            without_password("postgresql://u@h/db"),
            "postgresql://u@h/db"
        );
        assert_eq!(without_password("postgresql://h/db"), "postgresql://h/db");
    }

    #[test]
    fn pyramid_names_are_strict_identifiers() {
        for ok in ["a", "valley", "j_2049", &"x".repeat(MAX_NAME)] {
            assert!(check_name(ok).is_ok(), "{ok}");
        }
        for bad in [
            "",
            "A",
            "1a",
            "_a",
            "a-b",
            "a b",
            "a;drop",
            "é",
            &"x".repeat(41),
        ] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_pyramid_parameter_is_taken_out_and_checked() {
        let l = PgLocation::parse("postgresql://u:pw@h:1/db?pyramid=v&connect_timeout=3").unwrap();
        assert_eq!(l.pyramid(), Some("v"));
        assert_eq!(
            l.to_string(),
            "postgresql://u@h:1/db?pyramid=v&connect_timeout=3"
        );
        let e = PgLocation::parse("postgresql://u:pw@h:1/db?pyramid=V").unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("invalid pyramid name") && !m.contains("pw"),
            "{m}"
        );
    }

    #[test]
    fn pgpass_lines_match_with_wildcards_and_escapes() {
        let text = "# comment\nother:5432:*:u:no\nh:5432:*:u:a\\:b\\\\c\n*:*:*:*:any\n";
        assert_eq!(
            pgpass_lookup(text, ["h", "5432", "db", "u"]).as_deref(),
            Some("a:b\\c")
        );
        assert_eq!(
            pgpass_lookup(text, ["x", "1", "db", "v"]).as_deref(),
            Some("any")
        );
        assert_eq!(pgpass_lookup("h:1:d:u:p\n", ["h", "2", "d", "u"]), None);
    }
}
