//! Shared last steps: merge duplicates, check that the points span a surface.

use std::collections::HashMap;
use std::path::Path;

use crate::{
    invalid, Duplicates, InputFormat, OriginKind, Origins, PointCloud, Points, Raw, ReadError,
};

fn fmix64(mut k: u64) -> u64 {
    k ^= k >> 33;
    k = k.wrapping_mul(0xff51_afd7_ed55_8ccd);
    k ^= k >> 33;
    k = k.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    k ^= k >> 33;
    k
}

/// A hash of a position key with a full avalanche (grid coordinates such as 500010.0 have
/// many zero low bits, so a plain multiplicative hash would collide).
fn hash(k: (u64, u64)) -> u64 {
    fmix64(fmix64(k.0) ^ k.1.rotate_left(29))
}

/// The key of a position: exact bits, with -0.0 taken as 0.0.
fn key(p: &[f64; 3]) -> (u64, u64) {
    ((p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits())
}

/// The heights seen at one position that occurs more than once.
struct Group {
    first_z: f64,
    sum: f64,
    /// The sum of z * 2^-40, for the rare case where `sum` overflows.
    sum_scaled: f64,
    count: u64,
    min: f64,
    max: f64,
}

const SCALE_DOWN: f64 = 1.0 / (1u64 << 40) as f64;
const SCALE_UP: f64 = (1u64 << 40) as f64;

impl Group {
    fn new(z: f64) -> Self {
        Group {
            first_z: z,
            sum: z,
            sum_scaled: z * SCALE_DOWN,
            count: 1,
            min: z,
            max: z,
        }
    }

    fn add(&mut self, z: f64) {
        self.sum += z;
        self.sum_scaled += z * SCALE_DOWN;
        self.count += 1;
        self.min = self.min.min(z);
        self.max = self.max.max(z);
    }

    fn mean(&self) -> f64 {
        let c = self.count as f64;
        let m = self.sum / c;
        if m.is_finite() {
            m
        } else {
            (self.sum_scaled / c) * SCALE_UP
        }
    }
}

/// Sentinel of an empty slot of the position table.
const EMPTY: u32 = u32::MAX;

pub(crate) fn finish(
    path: &Path,
    format: InputFormat,
    raw: Raw,
    policy: Duplicates,
) -> Result<PointCloud<Points>, ReadError> {
    let Raw {
        points,
        origins,
        crs,
        grid,
    } = raw;
    let mut merged_duplicates = 0;
    let mut merged_conflicts = 0;
    let (points, valid) = match (points, origins) {
        // A regular grid's cells: no two share (x, y).
        (points, Origins::Cells { valid }) => (points, valid),
        (points, Origins::Each { mut origins, kind }) => {
            let mut points = points.into_list();
            debug_assert_eq!(points.len(), origins.len());
            let (d, c) = merge_duplicates(path, &mut points, &mut origins, kind, policy)?;
            merged_duplicates = d;
            merged_conflicts = c;
            // A grid with cells left out (no data, or merged into an earlier cell): which
            // cells gave the points, in the points' order (row order).
            let valid = match (grid, kind) {
                (Some(g), OriginKind::Pixel { .. }) if points.len() < g.cols * g.rows => {
                    let mut valid = vec![false; g.cols * g.rows];
                    for &o in &origins[..points.len()] {
                        valid[o as usize] = true;
                    }
                    Some(valid)
                }
                _ => None,
            };
            (Points::List(points), valid)
        }
    };

    check_spans_surface(path, &points)?;

    Ok(PointCloud {
        points,
        crs,
        grid,
        valid,
        source: path.display().to_string(),
        format,
        merged_duplicates,
        merged_conflicts,
    })
}

/// Merges the points that share `(x, y)` into the first of them, which keeps its place (the
/// kept points and their origins compacted to the front, `points` truncated to them), by
/// `policy`; the counts of exact duplicates and of conflicting ones merged.
fn merge_duplicates(
    path: &Path,
    points: &mut Vec<[f64; 3]>,
    origins: &mut [u64],
    kind: OriginKind,
    policy: Duplicates,
) -> Result<(usize, usize), ReadError> {
    let n = points.len();
    let mut merged_duplicates = 0;
    let mut merged_conflicts = 0;
    if n <= 1 {
        return Ok((0, 0));
    }
    if n >= EMPTY as usize {
        return Err(invalid(path, None, format!("too many points ({n})")));
    }
    // Open addressing, linear probing; slots hold indices of kept points. The kept points
    // are compacted in place to the front, in input order.
    let slots = (2 * n).next_power_of_two();
    let mask = slots - 1;
    let mut table = vec![EMPTY; slots];
    let mut groups: HashMap<usize, Group> = HashMap::new();
    let mut kept = 0usize;
    for i in 0..n {
        let p = points[i];
        let k = key(&p);
        let mut h = hash(k) as usize & mask;
        loop {
            let s = table[h];
            if s == EMPTY {
                table[h] = kept as u32;
                points[kept] = p;
                origins[kept] = origins[i];
                kept += 1;
                break;
            }
            let j = s as usize;
            if key(&points[j]) != k {
                h = (h + 1) & mask;
                continue;
            }
            // A duplicate of kept point j.
            let first_z = points[j][2];
            let z = p[2];
            if z == first_z {
                merged_duplicates += 1;
            } else if policy == Duplicates::Error {
                return Err(ReadError::Duplicate {
                    path: path.to_path_buf(),
                    x: points[j][0],
                    y: points[j][1],
                    first: kind.location(origins[j]),
                    first_z,
                    second: kind.location(origins[i]),
                    second_z: z,
                });
            } else {
                merged_conflicts += 1;
            }
            groups
                .entry(j)
                .or_insert_with(|| Group::new(first_z))
                .add(z);
            break;
        }
    }
    drop(table);
    points.truncate(kept);
    for (j, g) in &groups {
        points[*j][2] = match policy {
            Duplicates::Mean => g.mean(),
            Duplicates::Min => g.min,
            Duplicates::Max => g.max,
            Duplicates::Error | Duplicates::First => g.first_z,
        };
    }
    Ok((merged_duplicates, merged_conflicts))
}

/// At least three distinct points, not all collinear (exact test with `orient2d`).
fn check_spans_surface(path: &Path, points: &Points) -> Result<(), ReadError> {
    let n = points.len();
    if n < 3 {
        return Err(ReadError::TooFewPoints {
            path: path.to_path_buf(),
            distinct: n,
            collinear: false,
        });
    }
    let coord = |p: [f64; 3]| robust::Coord { x: p[0], y: p[1] };
    let (a, b) = (coord(points.get(0)), coord(points.get(1)));
    let spans = points
        .iter()
        .skip(2)
        .any(|p| robust::orient2d(a, b, coord(p)) != 0.0);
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
