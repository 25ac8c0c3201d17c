//! The pyramid check finds each property broken on its own: a built pyramid passes, and a
//! copy corrupted in one place is reported with that property's message. (The line and
//! river tolerances have their tests in `build.rs`.)

use std::sync::OnceLock;

use cdp_pyramid::breaklines::Line;
use cdp_pyramid::{build, check, BuildOptions, EdgeKind, LevelSpec, Pyramid};

/// Rolling hills on a 49 x 49 grid with a stream falling across it and a ridge line, built
/// into four levels with generalization on; checked once.
fn pyramid() -> &'static Pyramid {
    static P: OnceLock<Pyramid> = OnceLock::new();
    P.get_or_init(|| {
        let mut points = Vec::new();
        for row in 0..49 {
            for col in 0..49 {
                let (x, y) = (col as f64, row as f64);
                let z = 40.0 - 0.3 * y + 4.0 * (x / 6.0).cos() * (y / 9.0).sin();
                points.push([x, y, z]);
            }
        }
        let stream = (0..=96)
            .map(|s| {
                let y = s as f64 * 0.5;
                [24.0 + 9.0 * (y / 8.0).sin() + 0.3, y, 41.0 - 0.3 * y - 2.0]
            })
            .collect();
        let ridge = (0..=40)
            .map(|s| [40.5 - 0.1 * s as f64, 4.0 + s as f64, f64::NAN])
            .collect();
        let o = BuildOptions {
            levels: "8%,4%,2%,1%".parse::<LevelSpec>().unwrap(),
            breaklines: vec![
                Line {
                    id: 7,
                    vertices: stream,
                    closed: false,
                    place: None,
                },
                Line {
                    id: 8,
                    vertices: ridge,
                    closed: false,
                    place: None,
                },
            ],
            ..Default::default()
        };
        let p = build(&points, &o, &mut |_| {}).unwrap();
        assert_eq!(check(&p), vec![], "the built pyramid");
        p
    })
}

/// The messages of the violations of a copy of the pyramid changed by `corrupt`, as printed.
fn messages(corrupt: impl FnOnce(&mut Pyramid)) -> Vec<String> {
    let mut p = pyramid().clone();
    corrupt(&mut p);
    check(&p).iter().map(|v| v.to_string()).collect()
}

/// Points that are on no breakline and never a vertex (`None`), or a vertex from level 0.
fn plain_points(p: &Pyramid, first: Option<u32>) -> Vec<usize> {
    let on_line: Vec<u32> = p.segments.iter().flat_map(|s| [s.a, s.b]).collect();
    (0..p.points.len())
        .filter(|&v| p.point_first_level[v] == first && !on_line.contains(&(v as u32)))
        .collect()
}

#[test]
fn records_out_of_range_stop_the_check() {
    let p = pyramid();
    let (n, m) = (p.points.len(), p.levels.len());
    let v = messages(|p| {
        p.triangles[3].v[1] = n as u32;
        p.triangles[5].last_level = m as u32;
    });
    assert_eq!(
        v,
        [
            format!("triangle 3 refers to a point beyond the {n} points"),
            format!(
                "triangle 5 has the lifetime [{}, {m}] outside [0, {}]",
                p.triangles[5].first_level,
                m - 1
            ),
        ]
    );
    let v = messages(|p| p.segments[2].b = n as u32 + 4);
    assert_eq!(
        v,
        [format!(
            "segment 2 ({}-{}) refers to a point beyond the {n} points",
            p.segments[2].a,
            n + 4
        )]
    );
    let v = messages(|p| {
        p.links.push(cdp_pyramid::Link {
            parent: 0,
            child: u32::MAX,
        })
    });
    assert_eq!(
        v,
        [format!("link 0->{} refers to a missing triangle", u32::MAX)]
    );
    let v = messages(|p| {
        p.point_first_level.pop();
    });
    assert_eq!(v, [format!("{n} points but {} first levels", n - 1)]);
}

#[test]
fn a_triangle_stored_twice_is_reported() {
    let v = messages(|p| {
        let t = p.triangles[0];
        p.triangles.push(t);
    });
    let n = pyramid().triangles.len();
    assert!(
        v.iter().any(|m| m.ends_with(&format!(
            "is stored twice (0 and {n}) for adjacent or overlapping lifetimes"
        ))),
        "{v:#?}"
    );
}

#[test]
fn nesting_is_checked_both_ways() {
    let p = pyramid();
    let last = p.levels.len() as u32 - 1;
    let out = plain_points(p, None)[0];
    let v = messages(|p| p.point_first_level[out] = Some(last));
    assert_eq!(
        v,
        [format!(
            "level {last}: point {out} became a vertex at level {last} but is not in level {last}"
        )]
    );
    let early = plain_points(p, Some(0))[0];
    let v = messages(|p| p.point_first_level[early] = Some(1));
    assert_eq!(
        v,
        [format!(
            "level 0: point {early} is a vertex of level 0 but its first level is Some(1)"
        )]
    );
}

/// Every level reports 20 violations of a kind, then how many more there were.
#[test]
fn long_lists_are_cut_at_twenty_per_kind_and_level() {
    let p = pyramid();
    let out = plain_points(p, None);
    assert!(out.len() > 30, "{} points are never vertices", out.len());
    let v = messages(|p| out.iter().for_each(|&v| p.point_first_level[v] = Some(0)));
    let m = p.levels.len();
    assert_eq!(v.len(), 21 * m, "{v:#?}");
    for k in 0..m {
        let level = format!("level {k}: ");
        assert_eq!(v.iter().filter(|s| s.starts_with(&level)).count(), 21);
        assert!(v[20 * m + k].starts_with(&level), "{v:#?}");
        assert!(
            v[20 * m + k].ends_with(&format!(
                "{} more violations of kind 'nesting'",
                out.len() - 20
            )),
            "{v:#?}"
        );
    }
}

#[test]
fn stored_counts_must_match_the_triangles() {
    let t = pyramid().levels[2].triangles;
    let v = messages(|p| p.levels[2].triangles += 1);
    assert_eq!(
        v,
        [format!(
            "level 2: {t} triangles stored but the level info says {}",
            t + 1
        )]
    );
}

/// A real edge removed: the segment is no longer a constraint of the levels its ends are
/// in (L_k); a real edge born late: it starts after its ends are in.
#[test]
fn breakline_segments_must_be_real_edges() {
    let p = pyramid();
    let (i, e) = p
        .edges
        .iter()
        .enumerate()
        .find(|(_, e)| e.kind == EdgeKind::Real && e.first_level < e.last_level)
        .expect("a real edge living two levels");
    let s = p
        .segments
        .iter()
        .find(|s| (s.a, s.b) == (e.a, e.b) || (s.b, s.a) == (e.a, e.b))
        .unwrap();
    let missing = format!(
        "level {}: segment {}-{} of line {} has both ends in the level but is not a real constraint edge of it",
        e.first_level, s.a, s.b, s.line_id
    );
    let v = messages(|p| {
        p.edges.remove(i);
    });
    assert!(v.contains(&missing), "{v:#?}");
    let v = messages(|p| p.edges[i].first_level += 1);
    assert!(v.contains(&missing), "{v:#?}");
    assert!(
        v.contains(&format!(
            "real constraint edge {i} ({}-{}) starts at level {} but its ends are in from level Some({})",
            e.a,
            e.b,
            e.first_level + 1,
            e.first_level
        )),
        "{v:#?}"
    );
}

/// With γ = 0 every generalized edge whose path leaves it is too far from its path.
#[test]
fn generalized_paths_must_stay_within_gamma() {
    let p = pyramid();
    assert!(p.edges.iter().any(|e| e.kind == EdgeKind::Generalized));
    let v = messages(|p| p.levels.iter_mut().for_each(|l| l.gamma = 0.0));
    assert!(!v.is_empty());
    assert!(
        v.iter()
            .all(|m| m.contains("beyond γ = 0")
                || m.ends_with("more violations of kind 'generalized'")),
        "{v:#?}"
    );
}

/// One triangle's corners in the other order: the rebuilt mesh fails the kernel.
#[test]
fn the_kernel_checks_the_rebuilt_mesh() {
    let p = pyramid();
    let last = p.levels.len() as u32 - 1;
    let t = p.level_triangles(last).next().unwrap() as usize;
    let v = messages(|p| p.triangles[t].v.swap(1, 2));
    let level = format!("level {last}: ");
    assert!(
        v.iter().any(|m| m.starts_with(&level)
            && (m.contains("directed edge") || m.contains("NotCounterClockwise"))),
        "{v:#?}"
    );
}

/// The triangles of level 0 at a corner of the data removed from the records (and their
/// links): the level no longer tiles the hull, and the points under them lie in no triangle.
#[test]
fn levels_must_tile_the_hull() {
    let p = pyramid();
    let corner = 0; // the grid's corner (0, 0)
    let gone: Vec<u32> = p
        .level_triangles(0)
        .filter(|&t| p.triangles[t as usize].v.contains(&corner))
        .collect();
    let new_id = |t: u32| t - gone.iter().filter(|&&g| g < t).count() as u32;
    let v = messages(|p| {
        for &t in gone.iter().rev() {
            p.triangles.remove(t as usize);
        }
        p.links
            .retain(|l| !gone.contains(&l.parent) && !gone.contains(&l.child));
        for l in &mut p.links {
            (l.parent, l.child) = (new_id(l.parent), new_id(l.child));
        }
    });
    let at_0 = |end: &str| {
        v.iter()
            .any(|m| m.starts_with("level 0: ") && m.ends_with(end))
    };
    assert!(at_0("the level does not tile the hull"), "{v:#?}");
    assert!(
        at_0("data points lie in no triangle of the level"),
        "{v:#?}"
    );
}

/// A point that is never a vertex raised by twice the coarsest ε: every level's error
/// exceeds its ε and differs from the stored figures; the stored figures are compared too.
#[test]
fn errors_are_recomputed_and_held_to_epsilon() {
    let p = pyramid();
    let out = plain_points(p, None)[0];
    let rise = 2.0 * p.levels[0].epsilon;
    let v = messages(|p| p.points[out].z += rise);
    for (k, l) in p.levels.iter().enumerate() {
        let level = format!("level {k}: ");
        assert!(
            v.iter().any(|m| m.starts_with(&level)
                && m.contains(&format!("exceeds ε = {}", l.epsilon))),
            "{v:#?}"
        );
    }
    assert!(
        v.iter().all(|m| m.contains("E = ")
            || m.contains("E recomputed is")
            || m.contains("RMSE recomputed is")),
        "{v:#?}"
    );
    let l = &p.levels[1];
    let v = messages(|p| p.levels[1].max_error *= 0.5);
    assert_eq!(
        v,
        [format!(
            "level 1: E recomputed is {}, stored {}",
            l.max_error,
            l.max_error * 0.5
        )]
    );
    let v = messages(|p| p.levels[1].rmse *= 2.0);
    assert_eq!(v.len(), 1, "{v:#?}");
    assert!(
        v[0].starts_with("level 1: RMSE recomputed is ")
            && v[0].ends_with(&format!(", stored {}", l.rmse * 2.0)),
        "{v:#?}"
    );
}

#[test]
fn epsilon_must_fall_from_level_to_level() {
    let eps = pyramid().levels[2].epsilon;
    let v = messages(|p| p.levels[3].epsilon = eps);
    assert_eq!(
        v,
        [format!(
            "level 3: ε = {eps} is not below the previous level's {eps}"
        )]
    );
}

/// A link removed: its parent no longer covers the children it overlaps; a link added
/// between levels that do not follow: its levels are reported.
#[test]
fn links_cover_their_parents_exactly() {
    let p = pyramid();
    let l = p.links[p.links.len() / 2];
    let v = messages(|p| {
        p.links.retain(|&k| k != l);
    });
    assert_eq!(v.len(), 1, "{v:#?}");
    let parent = &p.triangles[l.parent as usize];
    assert!(
        v[0].starts_with(&format!(
            "triangle {} (replaced after level {}) is linked to ",
            l.parent, parent.last_level
        )) && v[0].ends_with(&format!("at level {}", parent.last_level + 1)),
        "{v:#?}"
    );
    let late = p
        .triangles
        .iter()
        .position(|t| t.first_level > parent.last_level + 1)
        .unwrap();
    let v = messages(|p| {
        p.links.push(cdp_pyramid::Link {
            parent: l.parent,
            child: late as u32,
        })
    });
    assert!(
        v.contains(&format!(
            "link {}->{late}: the parent ends at level {} but the child starts at {}",
            l.parent, parent.last_level, p.triangles[late].first_level
        )),
        "{v:#?}"
    );
}
