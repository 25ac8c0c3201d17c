//! Exact geometric predicates (Shewchuk's adaptive arithmetic, via the `robust` crate).
//!
//! Every topological decision in the kernel goes through these two functions; there is no
//! epsilon anywhere. Sign conventions are those of a right-handed (x right, y up) plane.

use crate::Point;

/// The turn made by the path `a -> b -> c`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orientation {
    /// `c` lies strictly to the left of the directed line `a -> b`.
    CounterClockwise,
    /// `c` lies strictly to the right of the directed line `a -> b`.
    Clockwise,
    /// `a`, `b` and `c` lie on one line (exactly).
    Collinear,
}

#[inline]
fn coord(p: Point) -> robust::Coord<f64> {
    robust::Coord { x: p.x, y: p.y }
}

/// The exact orientation of the triangle `(a, b, c)`.
#[inline]
pub fn orient(a: Point, b: Point, c: Point) -> Orientation {
    let d = robust::orient2d(coord(a), coord(b), coord(c));
    if d > 0.0 {
        Orientation::CounterClockwise
    } else if d < 0.0 {
        Orientation::Clockwise
    } else {
        Orientation::Collinear
    }
}

/// Whether `d` lies strictly inside the circle through `a`, `b`, `c`, which must be in
/// counter-clockwise order. Cocircular points are *not* inside: ties never cause a flip,
/// which is what makes flipping terminate on grids.
#[inline]
pub fn in_circle(a: Point, b: Point, c: Point, d: Point) -> bool {
    match incircle_exact_differences(a, b, c, d) {
        Some(det) => det > 0.0,
        None => robust::incircle(coord(a), coord(b), coord(c), coord(d)) > 0.0,
    }
}

/// ε of Shewchuk's bounds: half an ulp of 1.
const EPSILON: f64 = f64::EPSILON / 2.0;
/// The error bound of the floating-point incircle determinant (Shewchuk's `iccerrboundA`).
const ICCERRBOUND_A: f64 = (10.0 + 96.0 * EPSILON) * EPSILON;
/// 2^27 + 1, for splitting a double into two halves (Shewchuk's `splitter`).
const SPLITTER: f64 = 134_217_729.0;

/// The incircle determinant of `(a, b, c, d)` with its exact sign when the six differences
/// `a - d`, …, `c - d` are exact in floating point (nearby points: Sterbenz's lemma, the
/// usual case in a mesh), or `None`. The same sign as `robust::incircle`, which in that case
/// ends after the same first exact stage, but without its large zeroed scratch arrays (their
/// memset was most of a grid build's predicate time: grid points are nearly cocircular all
/// the time, so the floating-point filter seldom decides).
#[inline]
fn incircle_exact_differences(a: Point, b: Point, c: Point, d: Point) -> Option<f64> {
    let (adx, t0) = two_diff(a.x, d.x);
    let (bdx, t1) = two_diff(b.x, d.x);
    let (cdx, t2) = two_diff(c.x, d.x);
    let (ady, t3) = two_diff(a.y, d.y);
    let (bdy, t4) = two_diff(b.y, d.y);
    let (cdy, t5) = two_diff(c.y, d.y);
    if t0 != 0.0 || t1 != 0.0 || t2 != 0.0 || t3 != 0.0 || t4 != 0.0 || t5 != 0.0 {
        return None;
    }
    // The floating-point filter (as `robust::incircle`'s first step).
    let (bdxcdy, cdxbdy) = (bdx * cdy, cdx * bdy);
    let (cdxady, adxcdy) = (cdx * ady, adx * cdy);
    let (adxbdy, bdxady) = (adx * bdy, bdx * ady);
    let alift = adx * adx + ady * ady;
    let blift = bdx * bdx + bdy * bdy;
    let clift = cdx * cdx + cdy * cdy;
    let det = alift * (bdxcdy - cdxbdy) + blift * (cdxady - adxcdy) + clift * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * alift
        + (cdxady.abs() + adxcdy.abs()) * blift
        + (adxbdy.abs() + bdxady.abs()) * clift;
    if det.abs() > ICCERRBOUND_A * permanent {
        return Some(det);
    }
    // Exactly: the differences are exact, so the determinant is the exact sum of exact
    // products, as an expansion (Shewchuk 1997), whose largest component has its sign.
    let lifted =
        |x: f64, y: f64, (p1, p0): (f64, f64), (q1, q0): (f64, f64), out: &mut [f64; 32]| {
            let minor = two_two_diff(p1, p0, q1, q0);
            let (mut xm, mut xxm, mut ym, mut yym) = ([0.0; 8], [0.0; 16], [0.0; 8], [0.0; 16]);
            let n = scale_expansion(&minor, x, &mut xm);
            let nx = scale_expansion(&xm[..n], x, &mut xxm);
            let n = scale_expansion(&minor, y, &mut ym);
            let ny = scale_expansion(&ym[..n], y, &mut yym);
            expansion_sum(&xxm[..nx], &yym[..ny], out)
        };
    let (mut adet, mut bdet, mut cdet) = ([0.0; 32], [0.0; 32], [0.0; 32]);
    let na = lifted(
        adx,
        ady,
        two_product(bdx, cdy),
        two_product(cdx, bdy),
        &mut adet,
    );
    let nb = lifted(
        bdx,
        bdy,
        two_product(cdx, ady),
        two_product(adx, cdy),
        &mut bdet,
    );
    let nc = lifted(
        cdx,
        cdy,
        two_product(adx, bdy),
        two_product(bdx, ady),
        &mut cdet,
    );
    let mut ab = [0.0; 64];
    let nab = expansion_sum(&adet[..na], &bdet[..nb], &mut ab);
    let mut fin = [0.0; 96];
    let n = expansion_sum(&ab[..nab], &cdet[..nc], &mut fin);
    Some(fin[n - 1])
}

/// `a - b` and its rounding error (Shewchuk's Two-Diff).
#[inline]
fn two_diff(a: f64, b: f64) -> (f64, f64) {
    let x = a - b;
    let bv = a - x;
    let av = x + bv;
    (x, (a - av) + (bv - b))
}

/// `a + b` and its rounding error (Two-Sum).
#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

/// `a + b` and its rounding error when `|a| >= |b|` (Fast-Two-Sum).
#[inline]
fn fast_two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    (x, b - (x - a))
}

/// `a` as the sum of two halves of 26 bits (Split).
#[inline]
fn split(a: f64) -> (f64, f64) {
    let c = SPLITTER * a;
    let hi = c - (c - a);
    (hi, a - hi)
}

/// `a * b` and its rounding error (Two-Product).
#[inline]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let x = a * b;
    let (ahi, alo) = split(a);
    let (bhi, blo) = split(b);
    let err = x - ahi * bhi - alo * bhi - ahi * blo;
    (x, alo * blo - err)
}

/// `(a1 + a0) - (b1 + b0)` as an expansion of four components, smallest first
/// (Two-Two-Diff).
#[inline]
fn two_two_diff(a1: f64, a0: f64, b1: f64, b0: f64) -> [f64; 4] {
    // Two-One-Diff(a1, a0, b0), then Two-One-Diff of its upper part and b1.
    let (i, x0) = two_diff(a0, b0);
    let (j, z0) = two_sum(a1, i);
    let (i, x1) = two_diff(z0, b1);
    let (x3, x2) = two_sum(j, i);
    [x0, x1, x2, x3]
}

/// `e * b` into `h` without zero components (Scale-Expansion-Zeroelim); returns its length.
fn scale_expansion(e: &[f64], b: f64, h: &mut [f64]) -> usize {
    let (mut q, hh) = two_product(e[0], b);
    let mut n = 0;
    if hh != 0.0 {
        h[n] = hh;
        n += 1;
    }
    for &ei in &e[1..] {
        let (p1, p0) = two_product(ei, b);
        let (sum, hh) = two_sum(q, p0);
        if hh != 0.0 {
            h[n] = hh;
            n += 1;
        }
        let (qn, hh) = fast_two_sum(p1, sum);
        q = qn;
        if hh != 0.0 {
            h[n] = hh;
            n += 1;
        }
    }
    if q != 0.0 || n == 0 {
        h[n] = q;
        n += 1;
    }
    n
}

/// `e + f` into `h` without zero components (Fast-Expansion-Sum-Zeroelim); returns its
/// length.
fn expansion_sum(e: &[f64], f: &[f64], h: &mut [f64]) -> usize {
    let (mut ei, mut fi) = (0, 0);
    // The next component by magnitude of either expansion.
    let next = |ei: &mut usize, fi: &mut usize| -> f64 {
        let take_e = *fi >= f.len() || (*ei < e.len() && (f[*fi] > e[*ei]) == (f[*fi] > -e[*ei]));
        if take_e {
            *ei += 1;
            e[*ei - 1]
        } else {
            *fi += 1;
            f[*fi - 1]
        }
    };
    let mut q = next(&mut ei, &mut fi);
    let mut n = 0;
    if ei + fi < e.len() + f.len() {
        let (qn, hh) = fast_two_sum(next(&mut ei, &mut fi), q);
        q = qn;
        if hh != 0.0 {
            h[n] = hh;
            n += 1;
        }
        while ei + fi < e.len() + f.len() {
            let (qn, hh) = two_sum(q, next(&mut ei, &mut fi));
            q = qn;
            if hh != 0.0 {
                h[n] = hh;
                n += 1;
            }
        }
    }
    if q != 0.0 || n == 0 {
        h[n] = q;
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sign of `robust::incircle`, the reference.
    fn reference(a: Point, b: Point, c: Point, d: Point) -> bool {
        robust::incircle(coord(a), coord(b), coord(c), coord(d)) > 0.0
    }

    #[test]
    fn in_circle_agrees_with_robust_on_nearly_cocircular_grid_points() {
        // Grid nodes in geographic degrees (steps of 1/1200°, not exact in binary, as
        // jacksboro's), four of them on or near a circle, some nudged by an ulp or a few.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let node =
            |i: i64, j: i64| Point::new(-84.41 + i as f64 / 1200.0, 36.73 - j as f64 / 1200.0);
        let nudge = |v: f64, k: u64| match k % 4 {
            0 => v,
            1 => f64::from_bits(v.to_bits() + 1),
            2 => f64::from_bits(v.to_bits() - 1),
            _ => f64::from_bits(v.to_bits() + (k % 97)),
        };
        let (mut exact_path, mut decided, mut inside) = (0, 0, 0);
        for _ in 0..200_000 {
            let (i, j) = ((next() % 400) as i64, (next() % 400) as i64);
            let (w, h) = (1 + (next() % 5) as i64, 1 + (next() % 5) as i64);
            // A rectangle's corners are cocircular; a fourth point elsewhere sometimes.
            let mut p = [
                node(i, j),
                node(i + w, j),
                node(i + w, j + h),
                node(i, j + h),
            ];
            if next() % 3 == 0 {
                p[3] = node(i + (next() % 7) as i64 - 2, j + (next() % 7) as i64 - 2);
            }
            for q in &mut p {
                let k = next();
                *q = Point::new(nudge(q.x, k), nudge(q.y, k >> 8));
            }
            // Counter-clockwise a, b, c.
            let (a, b, c, d) = match orient(p[0], p[1], p[2]) {
                Orientation::CounterClockwise => (p[0], p[1], p[2], p[3]),
                Orientation::Clockwise => (p[0], p[2], p[1], p[3]),
                Orientation::Collinear => continue,
            };
            let got = in_circle(a, b, c, d);
            assert_eq!(got, reference(a, b, c, d), "{a:?} {b:?} {c:?} {d:?}");
            inside += usize::from(got);
            // Far below the floating-point filter's bound (about 1e-27 here): decided by
            // the exact stage.
            let det = robust::incircle(coord(a), coord(b), coord(c), coord(d));
            if incircle_exact_differences(a, b, c, d).is_some() {
                if det.abs() < 1e-30 {
                    exact_path += 1;
                } else {
                    decided += 1;
                }
            }
        }
        // Both answers and both paths were exercised.
        assert!(
            inside > 1000 && decided > 1000 && exact_path > 1000,
            "{inside} {decided} {exact_path}"
        );
    }

    #[test]
    fn in_circle_agrees_with_robust_far_apart() {
        // Differences that are not exact: the robust path.
        let (a, b, c) = (
            Point::new(0.1, 0.1),
            Point::new(1e9 + 0.3, 0.2),
            Point::new(0.7, 1e9 + 0.1),
        );
        assert!(incircle_exact_differences(a, b, c, Point::new(3e8, 3e8)).is_none());
        for d in [
            Point::new(3e8, 3e8),
            Point::new(-1e9, -1e9),
            Point::new(1e9 + 0.3, 1e9),
        ] {
            assert_eq!(in_circle(a, b, c, d), reference(a, b, c, d));
        }
    }
}
