//! PostGIS geometries as extended WKB (EWKB, little-endian, with Z and the SRID), the
//! binary form a `geometry` column takes in a binary COPY (PostGIS's `geometry_recv`).

use bytes::BytesMut;
use cdp_pyramid::Point3;
use postgres::types::{to_sql_checked, IsNull, ToSql, Type};

/// The EWKB type flags: the geometry has Z, and an SRID follows the type.
const WKB_Z: u32 = 0x8000_0000;
const WKB_SRID: u32 = 0x2000_0000;
const LINESTRING: u32 = 2;
const POLYGON: u32 = 3;

/// An EWKB geometry, bound to a parameter or COPY column of type `geometry`.
#[derive(Debug)]
pub(crate) struct Ewkb(pub Vec<u8>);

fn header(out: &mut Vec<u8>, kind: u32, srid: i32) {
    out.push(1); // little-endian
    out.extend_from_slice(&(kind | WKB_Z | WKB_SRID).to_le_bytes());
    out.extend_from_slice(&srid.to_le_bytes());
}

fn points(out: &mut Vec<u8>, pts: &[Point3]) {
    out.extend_from_slice(&(pts.len() as u32).to_le_bytes());
    for q in pts {
        for v in [q.x, q.y, q.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// The LINESTRING Z from `a` to `b`.
pub(crate) fn line(a: Point3, b: Point3, srid: i32) -> Ewkb {
    let mut out = Vec::with_capacity(9 + 4 + 48);
    header(&mut out, LINESTRING, srid);
    points(&mut out, &[a, b]);
    Ewkb(out)
}

/// The POLYGON Z of the triangle `t` (one ring: its corners and the first again).
pub(crate) fn triangle(t: [Point3; 3], srid: i32) -> Ewkb {
    let mut out = Vec::with_capacity(9 + 8 + 96);
    header(&mut out, POLYGON, srid);
    out.extend_from_slice(&1u32.to_le_bytes());
    points(&mut out, &[t[0], t[1], t[2], t[0]]);
    Ewkb(out)
}

impl ToSql for Ewkb {
    fn to_sql(
        &self,
        _: &Type,
        out: &mut BytesMut,
    ) -> Result<IsNull, Box<dyn std::error::Error + Sync + Send>> {
        out.extend_from_slice(&self.0);
        Ok(IsNull::No)
    }

    fn accepts(ty: &Type) -> bool {
        ty.name() == "geometry"
    }

    to_sql_checked!();
}
