//! Shared last steps: merge duplicates, check that the points span a surface.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::path::Path;

use crate::{Duplicates, InputFormat, PointCloud, Raw, ReadError};

/// A fast hasher for `(x bits, y bits)` keys with a full 64-bit avalanche (grid coordinates
/// such as 500010.0 have many zero low bits, so a plain multiplicative hash would collide).
#[derive(Default)]
pub(crate) struct XyHasher(u64);

fn fmix64(mut k: u64) -> u64 {
    k ^= k >> 33;
    k = k.wrapping_mul(0xff51_afd7_ed55_8ccd);
    k ^= k >> 33;
    k = k.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    k ^= k >> 33;
    k
}

impl Hasher for XyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = fmix64(self.0.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ v);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

type XyMap<V> = HashMap<(u64, u64), V, BuildHasherDefault<XyHasher>>;

/// The key of a position: exact bits, with -0.0 taken as 0.0.
fn key(p: &[f64; 3]) -> (u64, u64) {
    ((p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits())
}

struct Group {
    first_z: f64,
    sum: f64,
    count: u64,
    min: f64,
    max: f64,
}

pub(crate) fn finish(
    path: &Path,
    format: InputFormat,
    raw: Raw,
    policy: Duplicates,
) -> Result<PointCloud, ReadError> {
    let Raw {
        points,
        origins,
        kind,
        crs,
        grid,
        distinct_xy,
    } = raw;
    debug_assert_eq!(points.len(), origins.len());

    let (points, merged_duplicates, merged_conflicts) = if distinct_xy {
        (points, 0, 0)
    } else {
        let mut map: XyMap<usize> = XyMap::default();
        map.reserve(points.len());
        let mut out: Vec<[f64; 3]> = Vec::with_capacity(points.len());
        let mut out_origin: Vec<u64> = Vec::with_capacity(points.len());
        // Only positions that occur more than once get a group.
        let mut groups: HashMap<usize, Group> = HashMap::new();
        let mut exact = 0usize;
        let mut conflicts = 0usize;
        for (p, &origin) in points.iter().zip(&origins) {
            match map.entry(key(p)) {
                std::collections::hash_map::Entry::Vacant(v) => {
                    v.insert(out.len());
                    out.push(*p);
                    out_origin.push(origin);
                }
                std::collections::hash_map::Entry::Occupied(o) => {
                    let j = *o.get();
                    let first_z = out[j][2];
                    let z = p[2];
                    if z == first_z {
                        exact += 1;
                    } else if policy == Duplicates::Error {
                        return Err(ReadError::Duplicate {
                            path: path.to_path_buf(),
                            x: out[j][0],
                            y: out[j][1],
                            first: kind.location(out_origin[j]),
                            first_z,
                            second: kind.location(origin),
                            second_z: z,
                        });
                    } else {
                        conflicts += 1;
                    }
                    let g = groups.entry(j).or_insert(Group {
                        first_z,
                        sum: first_z,
                        count: 1,
                        min: first_z,
                        max: first_z,
                    });
                    g.sum += z;
                    g.count += 1;
                    g.min = g.min.min(z);
                    g.max = g.max.max(z);
                }
            }
        }
        drop(map);
        if policy != Duplicates::Error && policy != Duplicates::First {
            // Group order does not matter: each group writes its own point.
            for (j, g) in &groups {
                out[*j][2] = match policy {
                    Duplicates::Mean => mean(g, &points, key(&out[*j])),
                    Duplicates::Min => g.min,
                    Duplicates::Max => g.max,
                    Duplicates::Error | Duplicates::First => g.first_z,
                };
            }
        }
        (out, exact, conflicts)
    };

    check_spans_surface(path, &points)?;

    Ok(PointCloud {
        points,
        crs,
        grid,
        source: path.display().to_string(),
        format,
        merged_duplicates,
        merged_conflicts,
    })
}

/// The mean z of a group; if the plain sum overflowed, the mean is recomputed without
/// overflow from the input points (rare, so the scan of the input is acceptable).
fn mean(g: &Group, points: &[[f64; 3]], k: (u64, u64)) -> f64 {
    let m = g.sum / g.count as f64;
    if m.is_finite() {
        return m;
    }
    let c = g.count as f64;
    points
        .iter()
        .filter(|p| key(p) == k)
        .fold(0.0, |acc, p| acc + p[2] / c)
}

/// At least three distinct points, not all collinear (exact test with `orient2d`).
fn check_spans_surface(path: &Path, points: &[[f64; 3]]) -> Result<(), ReadError> {
    let n = points.len();
    if n < 3 {
        return Err(ReadError::TooFewPoints {
            path: path.to_path_buf(),
            distinct: n,
            collinear: false,
        });
    }
    let a = robust::Coord {
        x: points[0][0],
        y: points[0][1],
    };
    let b = robust::Coord {
        x: points[1][0],
        y: points[1][1],
    };
    let spans = points[2..]
        .iter()
        .any(|p| robust::orient2d(a, b, robust::Coord { x: p[0], y: p[1] }) != 0.0);
    if spans {
        Ok(())
    } else {
        Err(ReadError::TooFewPoints {
            path: path.to_path_buf(),
            distinct: n,
            collinear: true,
        })
    }
}
