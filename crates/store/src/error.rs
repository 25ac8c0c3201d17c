use std::path::PathBuf;

/// Everything that can go wrong writing or reading a pyramid file.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The destination (a file, or a pyramid of a database shown by its URL) exists and
    /// `force` was not given.
    #[error("{} already exists (overwrite it with force)", .0.display())]
    Exists(PathBuf),
    /// The pyramid to write is inconsistent (a dangling id, a bad lifetime, ...).
    #[error("invalid pyramid: {0}")]
    Invalid(String),
    /// The file is not a (complete) cdp pyramid.
    #[error("{} is not a cdp pyramid: {reason}", .path.display())]
    NotAPyramid { path: PathBuf, reason: String },
    /// The file is a cdp pyramid of a format version this build does not read.
    #[error("{} is a cdp pyramid of format version {found}; this build reads only version {supported}: rebuild the file from its input with `cdp build INPUT -o {} --force`", .path.display(), .path.display())]
    UnsupportedVersion {
        path: PathBuf,
        found: i64,
        supported: u32,
    },
    /// The file is not a part file of a tiled build this build reads.
    #[error("{} is not a cdp part file: {reason}", .path.display())]
    NotAPart { path: PathBuf, reason: String },
    /// The file opened as a pyramid but its content is inconsistent.
    #[error("corrupt pyramid file: {0}")]
    Corrupt(String),
    #[error("no level {level}: the pyramid has {levels} level(s)")]
    NoSuchLevel { level: u32, levels: usize },
    #[error("no triangle {id}: the pyramid has {count} triangle(s)")]
    NoSuchTriangle { id: u32, count: u64 },
    /// A window that is not `[min_x, min_y, max_x, max_y]` with finite coordinates and
    /// `min <= max`.
    #[error("invalid window {0:?}: expected finite [min_x, min_y, max_x, max_y] with min <= max")]
    InvalidWindow([f64; 4]),
    /// A query point with a coordinate that is NaN or infinite.
    #[error("invalid point ({x}, {y}): expected finite coordinates")]
    InvalidPoint { x: f64, y: f64 },
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A [`crate::BlockCache`] that holds the blocks of another file than the store's.
    #[error("{}: the block cache holds the blocks of another file", .path.display())]
    BlockCacheOfAnotherFile { path: PathBuf },
    /// A `postgresql://` location that cannot be used as given (shown without password).
    #[error("{url}: {reason}")]
    BadUrl { url: String, reason: String },
    /// PostgreSQL failed: the server cannot be reached, refused the login, or a statement
    /// failed (the URL is shown without its password).
    #[error("{url}: {message}")]
    Pg { url: String, message: String },
    /// The version of a PostgreSQL pyramid being read was dropped meanwhile (a new version
    /// was published, which drops the previous one): read the live version anew.
    #[error("{url}: the version read ({schema}) was replaced by a newer one while it was read")]
    VersionGone { url: String, schema: String },
    /// The database has no pyramid of that name.
    #[error("{url}: no pyramid {name} in this database (`cdp list` lists them)")]
    NoSuchPyramid { url: String, name: String },
    /// The database lacks the PostGIS extension a pyramid's level views need.
    #[error("{url}: the database has no PostGIS (as a superuser: CREATE EXTENSION postgis)")]
    NoPostgis { url: String },
    #[error("sqlite: {0}")]
    Sqlite(#[from] rusqlite::Error),
}

impl StoreError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        StoreError::Io {
            path: path.into(),
            source,
        }
    }
}
