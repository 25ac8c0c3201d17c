//! LAS / LAZ point clouds with the `las` crate.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use crate::{io_err, Location, OriginKind, Origins, Raw, ReadError};

const CHUNK: u64 = 65_536;

fn las_err(path: &Path, index: Option<u64>) -> impl Fn(las::Error) -> ReadError + '_ {
    move |source| ReadError::Las {
        path: path.to_path_buf(),
        index,
        source,
    }
}

/// The CRS of a LAS header: the WKT VLR's text, else the EPSG code of its GeoTIFF keys.
fn header_crs(header: &las::Header) -> Option<String> {
    if let Some(wkt) = header.get_wkt_crs_bytes() {
        let s = String::from_utf8_lossy(wkt);
        let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
        if !s.is_empty() {
            return Some(s.to_string());
        }
    }
    let geo = header.get_geotiff_crs().ok()??;
    let code = |v: Option<u16>| v.filter(|c| (1..32767).contains(c));
    code(geo.get_projected_crs_geo_key_value())
        .or_else(|| code(geo.get_geodetic_crs_geo_key_value()))
        .map(|c| format!("EPSG:{c}"))
}

pub(crate) fn read(
    path: &Path,
    classes: Option<&[u8]>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Raw, ReadError> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut reader = las::Reader::new(BufReader::new(file)).map_err(las_err(path, None))?;
    let header = reader.header();
    let total = header.number_of_points();
    let crs = header_crs(header);
    progress(0, total);

    let cap = if classes.is_some() {
        0
    } else {
        total.min(1 << 24) as usize
    };
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(cap);
    let mut origins: Vec<u64> = Vec::with_capacity(cap);
    let mut keep = [true; 256];
    if let Some(c) = classes {
        keep = [false; 256];
        for &k in c {
            keep[k as usize] = true;
        }
    }
    let mut index: u64 = 0;
    while index < total {
        let n = CHUNK.min(total - index);
        let data = reader.read_points(n).map_err(las_err(path, Some(index)))?;
        if data.is_empty() {
            break;
        }
        let xyz = data.x().zip(data.y()).zip(data.z());
        for (((x, y), z), class) in xyz.zip(data.classification()) {
            let i = index;
            index += 1;
            if !keep[class as usize] {
                continue;
            }
            for (what, v) in [("x", x), ("y", y), ("z", z)] {
                if !v.is_finite() {
                    return Err(ReadError::NonFinite {
                        path: path.to_path_buf(),
                        location: Location::Index(i),
                        what,
                        value: v,
                    });
                }
            }
            points.push([x, y, z]);
            origins.push(i);
        }
        progress(index.min(total), total);
    }
    progress(total, total);
    Ok(Raw {
        points: points.into(),
        origins: Origins::Each {
            origins,
            kind: OriginKind::Index,
        },
        crs,
        grid: None,
    })
}
