//! Elevation-data readers for cdp.
//!
//! [`read_points`] turns a terrain file into a [`PointCloud`]: a list of `[x, y, z]` points in
//! file order, without duplicates, checked to hold at least three points that are not all on
//! one line (the minimum for a triangulation).
//!
//! Formats, detected by the file extension (case-insensitive):
//!
//! | extension | format |
//! |---|---|
//! | `.tif`, `.tiff` | single-band GeoTIFF (strips or tiles; uncompressed, LZW, Deflate, PackBits) |
//! | `.asc` | ESRI ASCII grid (with an optional sibling `.prj` file for the CRS) |
//! | `.xyz`, `.csv`, `.txt` | text, one point `x y z` per line (whitespace or commas) |
//! | `.las`, `.laz` | LAS / LAZ point cloud |
//!
//! Grids give one point per cell that is not nodata, row 0 (north) first and west to east
//! within a row. For a pixel-is-area grid (the default) a cell's point is its centre,
//! `x = x0 + (col + 0.5) * dx`, `y = y0 + (row + 0.5) * dy`, with `(x0, dx, 0, y0, 0, dy)` the
//! geotransform, evaluated in exactly this order so that the coordinates are bit for bit those
//! GDAL prints (`gdal_translate -of XYZ`). For a pixel-is-point grid the geotransform's origin
//! is the first cell's point: `x = x0 + col * dx`.
//!
//! ESRI grids with `xllcenter`/`yllcenter` are reported as pixel-is-point grids.
//!
//! Points with the same `(x, y)` (compared by their exact `f64` bits, with `-0.0` taken as
//! `0.0`) are merged into the first of them, which keeps its place in the order: silently when
//! a later point's `z` equals the first one's, and by the [`Duplicates`] policy when it does
//! not. [`ReadOptions::classes`] applies to LAS/LAZ only.
//!
//! [`GeoTiffGrid`] opens a GeoTIFF for reading window by window: its header, and the heights
//! of any rectangle of cells, decoding only the strips or tiles that meet it (kept in a
//! cache bounded by bytes); [`read_points`] reads a GeoTIFF through the same chunks, a chunk
//! row at a time, so it never holds the whole decoded image beside the points.
//!
//! [`read_points_implicit_with_progress`] reads the same points, but a grid whose heights are
//! all `f32` values as its nodes ([`Points::Grid`]: a height of 4 bytes a node, x and y from
//! [`GridLayout::cell_point`]) without the list ever existing whole, for a tiled build.
//!
//! [`read_grid_heights`] gives the same points of a float32 GeoTIFF without a no-data
//! value as its nodes with their heights read from the file on demand ([`GeoTiffHeights`],
//! through a cache bounded by bytes), for a tiled build that holds no height a point.
//!
//! [`read_breaklines`] reads breaklines (lines the surface must follow) from GeoJSON
//! (`.geojson`, `.json`) or an ESRI shapefile (`.shp`) into a [`BreaklineSet`]; see
//! [`read_breaklines`] for what it reads and checks. [`read_polygons`] reads the polygons of
//! such a file (with their holes) for the footprint's `--clip` and `--erase`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod asc;
mod breaklines;
mod cells;
mod finish;
mod geotiff;
mod geotiff_write;
mod lidar;
mod polygons;
mod xyz;

pub use breaklines::{
    read_breaklines, Breakline, BreaklineFormat, BreaklineSet, FeaturePlace, RingRole,
};
pub use geotiff::{GeoTiffGrid, GeoTiffHeights, SampleType};
pub use geotiff_write::{write_geotiff, write_geotiff_tiled};
pub use polygons::{epsg_code, read_polygons, Polygon, PolygonSet};

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The points read from one file: as a list `[x, y, z]` ([`read_points`]), or as
/// [`Points`], a grid's nodes without a list where its heights are `f32` values
/// ([`read_points_implicit_with_progress`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PointCloud<P = Vec<[f64; 3]>> {
    /// The points `[x, y, z]`, in file order (for grids: row 0 first, west to east), each
    /// `(x, y)` once.
    pub points: P,
    /// The coordinate reference system, if the file names one: `"EPSG:NNNN"` from GeoTIFF geo
    /// keys, or WKT text (from an ESRI `.prj` sibling file or a LAS WKT VLR).
    pub crs: Option<String>,
    /// The grid layout, for raster inputs (GeoTIFF, ESRI ASCII grid).
    pub grid: Option<GridLayout>,
    /// For a grid some of whose cells gave no point (no-data cells): per cell
    /// (`row * cols + col`), whether it gave one. The points are those cells in row order.
    /// `None` for a grid whose every cell gave a point, and for other inputs.
    pub valid: Option<Vec<bool>>,
    /// The file the points were read from, as given.
    pub source: String,
    /// The format the points were read as.
    pub format: InputFormat,
    /// How many input points were dropped because the first point at their `(x, y)` had the
    /// same `z` (merged silently under every [`Duplicates`] policy).
    pub merged_duplicates: usize,
    /// How many input points were merged into an earlier point with the same `(x, y)` but a
    /// different `z`, by the [`Duplicates`] policy (always 0 under [`Duplicates::Error`]).
    pub merged_conflicts: usize,
}

impl PointCloud<Points> {
    /// The points as a list (a list's taken over).
    pub fn into_list(self) -> PointCloud {
        let PointCloud {
            points,
            crs,
            grid,
            valid,
            source,
            format,
            merged_duplicates,
            merged_conflicts,
        } = self;
        PointCloud {
            points: points.into_list(),
            crs,
            grid,
            valid,
            source,
            format,
            merged_duplicates,
            merged_conflicts,
        }
    }
}

impl From<PointCloud> for PointCloud<Points> {
    fn from(c: PointCloud) -> PointCloud<Points> {
        PointCloud {
            points: Points::List(c.points),
            crs: c.crs,
            grid: c.grid,
            valid: c.valid,
            source: c.source,
            format: c.format,
            merged_duplicates: c.merged_duplicates,
            merged_conflicts: c.merged_conflicts,
        }
    }
}

/// The data points by id, a list or a grid's nodes: the builder's own type.
pub use cdp_pyramid::{GridPoints, Points};

/// The layout of a raster input: the builder's own type, so that the points a reader
/// places and the grid the builder recognizes come from one formula
/// ([`GridLayout::cell_point`]).
pub use cdp_pyramid::GridLayout;

/// Input formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InputFormat {
    /// GeoTIFF (`.tif`, `.tiff`).
    GeoTiff,
    /// ESRI ASCII grid (`.asc`).
    AsciiGrid,
    /// XYZ / CSV text (`.xyz`, `.csv`, `.txt`).
    Xyz,
    /// LAS or LAZ (`.las`, `.laz`).
    Las,
}

impl InputFormat {
    /// The format for a file name's extension (case-insensitive), if it is one of ours.
    pub fn from_path(path: &Path) -> Option<InputFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "tif" | "tiff" => InputFormat::GeoTiff,
            "asc" => InputFormat::AsciiGrid,
            "xyz" | "csv" | "txt" => InputFormat::Xyz,
            "las" | "laz" => InputFormat::Las,
            _ => return None,
        })
    }

    /// A short human-readable name ("GeoTIFF", "ESRI ASCII grid", "XYZ text", "LAS/LAZ").
    pub fn name(self) -> &'static str {
        match self {
            InputFormat::GeoTiff => "GeoTIFF",
            InputFormat::AsciiGrid => "ESRI ASCII grid",
            InputFormat::Xyz => "XYZ text",
            InputFormat::Las => "LAS/LAZ",
        }
    }
}

impl fmt::Display for InputFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What to do with points that share `(x, y)` but differ in `z`.
///
/// Parses from (and displays as) `error`, `first`, `mean`, `min`, `max`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Duplicates {
    /// Fail with [`ReadError::Duplicate`], naming both points.
    #[default]
    Error,
    /// Keep the first point's `z`.
    First,
    /// Use the mean `z` of all the points at that `(x, y)` (each input point counts once,
    /// exact duplicates included).
    Mean,
    /// Use the lowest `z`.
    Min,
    /// Use the highest `z`.
    Max,
}

impl Duplicates {
    /// All policies, in the order of their names in [`Duplicates::NAMES`].
    pub const ALL: [Duplicates; 5] = [
        Duplicates::Error,
        Duplicates::First,
        Duplicates::Mean,
        Duplicates::Min,
        Duplicates::Max,
    ];
    /// The names that [`FromStr`] accepts.
    pub const NAMES: [&'static str; 5] = ["error", "first", "mean", "min", "max"];

    /// The policy's name (`"error"`, `"first"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Duplicates::Error => "error",
            Duplicates::First => "first",
            Duplicates::Mean => "mean",
            Duplicates::Min => "min",
            Duplicates::Max => "max",
        }
    }
}

impl fmt::Display for Duplicates {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The error of parsing a [`Duplicates`] policy name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown duplicate policy {0:?} (expected one of: error, first, mean, min, max)")]
pub struct ParseDuplicatesError(pub String);

impl FromStr for Duplicates {
    type Err = ParseDuplicatesError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        Duplicates::ALL
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(t))
            .ok_or_else(|| ParseDuplicatesError(s.to_string()))
    }
}

/// Options for [`read_points`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// LAS/LAZ only: keep only the points of these classification codes (e.g. `vec![2]` for
    /// ground). `None` keeps all points. Ignored by the other formats.
    pub classes: Option<Vec<u8>>,
    /// What to do with points at the same `(x, y)` with different `z`.
    pub duplicates: Duplicates,
}

/// Where in a file something was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Location {
    /// A text line (1-based), with the 1-based character column if known.
    Line {
        /// Line number, from 1.
        line: u64,
        /// Column (byte offset in the line plus one), if known.
        column: Option<u64>,
    },
    /// A raster cell (0-based column and row; row 0 is the first row of the file).
    Pixel {
        /// Column, from 0.
        col: u64,
        /// Row, from 0.
        row: u64,
    },
    /// A point of a point-cloud file (0-based index in the file).
    Index(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Location::Line { line, column: None } => write!(f, "line {line}"),
            Location::Line {
                line,
                column: Some(c),
            } => write!(f, "line {line}, column {c}"),
            Location::Pixel { col, row } => write!(f, "pixel (col {col}, row {row})"),
            Location::Index(i) => write!(f, "point index {i}"),
        }
    }
}

/// Errors of [`read_points`] and [`read_breaklines`]. Every message names the file, and the
/// place in it where there is one.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file (or its `.prj` sibling) could not be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file name has no extension we read.
    #[error(
        "{}: unsupported file extension {ext:?} (expected .tif, .tiff, .asc, .xyz, .csv, .txt, .las or .laz)",
        path.display()
    )]
    UnsupportedExtension {
        /// The file.
        path: PathBuf,
        /// The extension found (empty when there is none).
        ext: String,
    },
    /// The file is of a known format but uses a feature we do not read (multi-band TIFF, an
    /// unsupported sample format or compression, ...).
    #[error("{}: unsupported {what}: {found}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What kind of thing is unsupported ("TIFF layout", "TIFF sample format", ...).
        what: &'static str,
        /// What was found.
        found: String,
    },
    /// The file is malformed (bad header, missing tags, wrong number of values, ...).
    #[error("{}: {}{message}", path.display(), location.map(|l| format!("{l}: ")).unwrap_or_default())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Where, if known.
        location: Option<Location>,
        /// What is wrong.
        message: String,
    },
    /// A token of a text file is not a number.
    #[error("{}: {location}: cannot parse {token:?} as a number ({what})", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Line and column of the token.
        location: Location,
        /// The token (shortened if long).
        token: String,
        /// What the token should have been (`"x"`, `"z"`, `"ncols"`, ...).
        what: &'static str,
    },
    /// A coordinate or height is NaN or infinite.
    #[error("{}: {location}: {what} is {value}, not a finite number", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// Where.
        location: Location,
        /// Which value (`"x"`, `"y"`, `"z"`, `"height"`).
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// The input has fewer than three distinct points, or all of them lie on one line.
    #[error(
        "{}: {}; a surface needs at least three points that are not all on one line",
        path.display(),
        if *collinear { format!("all {distinct} points are collinear") } else if *distinct == 1 { "only 1 distinct point".to_string() } else { format!("only {distinct} distinct points") }
    )]
    TooFewPoints {
        /// The file.
        path: PathBuf,
        /// Number of distinct `(x, y)` positions read.
        distinct: usize,
        /// `true` when there are at least three, all collinear.
        collinear: bool,
    },
    /// Two points share `(x, y)` but not `z`, under [`Duplicates::Error`].
    #[error(
        "{}: duplicate point at x = {x}, y = {y} with different heights: z = {first_z} at {first} and z = {second_z} at {second} (choose a duplicate policy first, mean, min or max to merge them)",
        path.display()
    )]
    Duplicate {
        /// The file.
        path: PathBuf,
        /// The shared x.
        x: f64,
        /// The shared y.
        y: f64,
        /// Where the first point is.
        first: Location,
        /// Its height.
        first_z: f64,
        /// Where the second point is.
        second: Location,
        /// Its height.
        second_z: f64,
    },
    /// The TIFF decoder failed.
    #[error("{}: cannot decode TIFF: {source}", path.display())]
    Tiff {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        source: tiff::TiffError,
    },
    /// The LAS/LAZ reader failed.
    #[error("{}: cannot read LAS/LAZ{}: {source}", path.display(), index.map(|i| format!(" at point index {i}")).unwrap_or_default())]
    Las {
        /// The file.
        path: PathBuf,
        /// The index of the first point of the chunk being read, if reading points.
        index: Option<u64>,
        /// The reader's error.
        #[source]
        source: las::Error,
    },
    /// A breakline feature cannot be used: not a line, too few distinct vertices, a non-finite
    /// or missing coordinate, mixed 2D and 3D positions, ...
    #[error("{}: {place}: {message}", path.display())]
    Breakline {
        /// The file.
        path: PathBuf,
        /// The feature, and the part and vertex where known.
        place: FeaturePlace,
        /// What is wrong.
        message: String,
    },
    /// The shapefile reader failed (on the `.shp`, `.shx` or `.dbf` file named by `path`).
    #[error("{}: cannot read shapefile{}: {source}", path.display(), index.map(|i| format!(" at feature {i}")).unwrap_or_default())]
    Shapefile {
        /// The file.
        path: PathBuf,
        /// The 0-based index of the record being read, if reading records.
        index: Option<usize>,
        /// The reader's error.
        #[source]
        source: Box<shapefile::Error>,
    },
}

impl ReadError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::UnsupportedExtension { path, .. }
            | ReadError::Unsupported { path, .. }
            | ReadError::Invalid { path, .. }
            | ReadError::Parse { path, .. }
            | ReadError::NonFinite { path, .. }
            | ReadError::TooFewPoints { path, .. }
            | ReadError::Duplicate { path, .. }
            | ReadError::Tiff { path, .. }
            | ReadError::Las { path, .. }
            | ReadError::Breakline { path, .. }
            | ReadError::Shapefile { path, .. } => path,
        }
    }
}

/// Reads the points of a terrain file; the format is chosen by the extension (see the crate
/// documentation).
pub fn read_points(path: &Path, opts: &ReadOptions) -> Result<PointCloud, ReadError> {
    read_points_with_progress(path, opts, &mut |_, _| {})
}

/// Like [`read_points`], calling `progress(done, total)` now and then while reading (units
/// depend on the format: bytes for text, cells for grids, points for LAS; `done` reaches
/// `total` at the end of reading, before duplicates are merged and the result is checked).
pub fn read_points_with_progress(
    path: &Path,
    opts: &ReadOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<PointCloud, ReadError> {
    Ok(read(path, opts, progress, false)?.into_list())
}

/// Like [`read_points_with_progress`], but a GeoTIFF or ESRI ASCII grid whose cells' heights
/// are all `f32` values (a float32 or 8- or 16-bit integer raster's) and whose cell points
/// are pairwise distinct and unrotated comes as its nodes ([`Points::Grid`]: 4 bytes a
/// point, x and y from [`GridLayout::cell_point`]), read window by window without the list
/// of points ever existing whole; any other input as the list ([`Points::List`]). The
/// points by id are those of [`read_points_with_progress`] bit for bit either way; the
/// errors are its errors.
pub fn read_points_implicit_with_progress(
    path: &Path,
    opts: &ReadOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<PointCloud<Points>, ReadError> {
    read(path, opts, progress, true)
}

/// The points of a float32 GeoTIFF with their heights read on demand, and their reader
/// ([`read_grid_heights`]).
pub type GridHeights = (PointCloud<Points>, std::sync::Arc<GeoTiffHeights>);

/// The points of the float32 GeoTIFF `path` as [`read_points_implicit_with_progress`] gives
/// them (every cell a node), but with the heights not held: read from the file when asked
/// for ([`GeoTiffHeights`], through a cache of at most `cache_bytes` bytes of decoded
/// chunks), after one pass over the file that checks them finite. `None` for any other
/// input (not a GeoTIFF; another sample type; a no-data value; fewer than 2 x 2 cells;
/// cell points that are not the layout's or not distinct): read it with
/// [`read_points_implicit_with_progress`]. `None` too when the heights held would take at
/// most `hold_up_to` bytes (4 a cell): the caller holds them, which is faster. Also gives
/// the reader, whose
/// [`HeightReader::failure`](cdp_pyramid::HeightReader::failure) tells whether a later
/// read failed.
///
/// # Errors
/// Those of [`read_points`] on the header and the heights.
pub fn read_grid_heights(
    path: &Path,
    cache_bytes: u64,
    hold_up_to: u64,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Option<GridHeights>, ReadError> {
    if InputFormat::from_path(path) != Some(InputFormat::GeoTiff) {
        return Ok(None);
    }
    let header = GeoTiffGrid::open_with_cache(path, 0)?;
    let cells = (header.layout().cols as u64).saturating_mul(header.layout().rows as u64);
    if cells.saturating_mul(4) <= hold_up_to || !geotiff::heights_on_demand(&header) {
        return Ok(None);
    }
    let heights = std::sync::Arc::new(GeoTiffHeights::open(path, cache_bytes, progress)?);
    let grid = heights.grid();
    let layout = *grid.layout();
    let cloud = PointCloud {
        points: Points::Grid(GridPoints::read(layout, heights.clone())),
        crs: grid.crs().map(String::from),
        grid: Some(layout),
        valid: None,
        source: path.display().to_string(),
        format: InputFormat::GeoTiff,
        merged_duplicates: 0,
        merged_conflicts: 0,
    };
    Ok(Some((cloud, heights)))
}

/// The points of `path`, a grid's as nodes where it can if `nodes`.
fn read(
    path: &Path,
    opts: &ReadOptions,
    progress: &mut dyn FnMut(u64, u64),
    nodes: bool,
) -> Result<PointCloud<Points>, ReadError> {
    let format = InputFormat::from_path(path).ok_or_else(|| ReadError::UnsupportedExtension {
        path: path.to_path_buf(),
        ext: path
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default(),
    })?;
    let raw = match format {
        InputFormat::GeoTiff => geotiff::read(path, progress, nodes)?,
        InputFormat::AsciiGrid => asc::read(path, progress, nodes)?,
        InputFormat::Xyz => xyz::read(path, progress)?,
        InputFormat::Las => lidar::read(path, opts.classes.as_deref(), progress)?,
    };
    finish::finish(path, format, raw, opts.duplicates)
}

/// Where the points of a reader came from, to name them in error messages.
#[derive(Clone, Copy, Debug)]
pub(crate) enum OriginKind {
    /// Origins are 1-based line numbers.
    Line,
    /// Origins are `row * cols + col`.
    Pixel { cols: u64 },
    /// Origins are point indices.
    Index,
}

impl OriginKind {
    pub(crate) fn location(self, origin: u64) -> Location {
        match self {
            OriginKind::Line => Location::Line {
                line: origin,
                column: None,
            },
            OriginKind::Pixel { cols } => Location::Pixel {
                col: origin % cols.max(1),
                row: origin / cols.max(1),
            },
            OriginKind::Index => Location::Index(origin),
        }
    }
}

/// What a format reader hands to [`finish::finish`].
pub(crate) struct Raw {
    /// A list, but for a grid read as its nodes.
    pub points: Points,
    /// Where each point came from.
    pub origins: Origins,
    pub crs: Option<String>,
    pub grid: Option<GridLayout>,
}

/// Where the points of a [`Raw`] came from: for error messages naming the place, and for a
/// grid's valid cells.
pub(crate) enum Origins {
    /// One origin per point; points may share `(x, y)` (merged by [`finish::finish`]).
    Each { origins: Vec<u64>, kind: OriginKind },
    /// The points of a grid's valid cells in row order, no two sharing `(x, y)` (a regular
    /// grid): which cells gave a point (`row * cols + col`), `None` when every cell did. A
    /// point's cell follows from its index and the mask, so no origin per point is kept.
    Cells { valid: Option<Vec<bool>> },
}

/// Records, cell by cell in row order, which cells of a grid gave a point: as the valid-cell
/// mask when no two cells share `(x, y)` (1 byte a cell, made at the first no-data cell), as
/// one origin per point otherwise (the duplicates pass names cells by them). Every cell is
/// reported once, in row order; the mask grows with the cells reported, so a header that
/// promises more cells than the file holds allocates nothing for them.
pub(crate) struct CellOrigins {
    distinct_xy: bool,
    origins: Vec<u64>,
    valid: Option<Vec<bool>>,
}

impl CellOrigins {
    /// For a grid whose cell points are pairwise distinct if `distinct_xy`; `capacity`: the
    /// points expected.
    pub(crate) fn new(distinct_xy: bool, capacity: usize) -> CellOrigins {
        CellOrigins {
            distinct_xy,
            origins: if distinct_xy {
                Vec::new()
            } else {
                Vec::with_capacity(capacity)
            },
            valid: None,
        }
    }

    /// Cell `index` gave a point.
    pub(crate) fn kept(&mut self, index: u64) {
        if !self.distinct_xy {
            self.origins.push(index);
        } else if let Some(v) = &mut self.valid {
            v.push(true);
        }
    }

    /// Cell `index` is no data.
    pub(crate) fn skipped(&mut self, index: u64) {
        if self.distinct_xy {
            let v = self.valid.get_or_insert_with(|| vec![true; index as usize]);
            debug_assert_eq!(v.len() as u64, index);
            v.push(false);
        }
    }

    /// The origins of a grid of `cols` columns, every cell reported.
    pub(crate) fn finish(self, cols: usize) -> Origins {
        if self.distinct_xy {
            Origins::Cells { valid: self.valid }
        } else {
            Origins::Each {
                origins: self.origins,
                kind: OriginKind::Pixel { cols: cols as u64 },
            }
        }
    }
}

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> ReadError {
    ReadError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn invalid(
    path: &Path,
    location: Option<Location>,
    message: impl Into<String>,
) -> ReadError {
    ReadError::Invalid {
        path: path.to_path_buf(),
        location,
        message: message.into(),
    }
}

/// A token for an error message: lossy UTF-8, at most 40 characters.
pub(crate) fn show_token(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    if s.chars().count() > 40 {
        let mut t: String = s.chars().take(40).collect();
        t.push('…');
        t
    } else {
        s.into_owned()
    }
}
