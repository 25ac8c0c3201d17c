//! Where a pyramid is: a file, or a pyramid of a PostgreSQL database.

use crate::pg::{is_pg_url, PgLocation};
use crate::StoreError;
use std::path::{Path, PathBuf};

/// A pyramid's place: a path (the SQLite file) or a `postgresql://` URL.
#[derive(Clone, Debug)]
pub enum Location {
    File(PathBuf),
    Pg(Box<PgLocation>),
}

impl Location {
    /// A `postgresql://` (or `postgres://`) URL, else a path.
    pub fn parse(s: &str) -> Result<Location, StoreError> {
        if is_pg_url(s) {
            PgLocation::parse(s).map(|p| Location::Pg(Box::new(p)))
        } else {
            Ok(Location::File(PathBuf::from(s)))
        }
    }

    /// As [`Location::parse`], for an argument taken as a path.
    pub fn from_path(p: &Path) -> Result<Location, StoreError> {
        match p.to_str() {
            Some(s) => Location::parse(s),
            None => Ok(Location::File(p.to_owned())),
        }
    }
}

impl std::fmt::Display for Location {
    /// The path, or the URL without its password.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::File(p) => write!(f, "{}", p.display()),
            Location::Pg(pg) => write!(f, "{pg}"),
        }
    }
}
