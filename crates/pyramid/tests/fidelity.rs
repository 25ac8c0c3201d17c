//! Breakline fidelity measured on pyramids of the synthetic channel.

use cdp_pyramid::breaklines::Line;
use cdp_pyramid::fidelity::{fidelity, FidelityOptions, LevelFidelity};
use cdp_pyramid::{build, BuildOptions, LevelSpec, Pyramid};

mod common;

/// The channel's points and its thalweg as a 3D breakline that falls from west to east.
fn channel() -> (Vec<[f64; 3]>, Vec<Line>) {
    let (pts, river) = common::channel();
    let lines = vec![Line {
        id: 7,
        vertices: river,
        closed: false,
        place: None,
    }];
    (pts, lines)
}

fn pyramid(levels: &str, generalize: bool) -> (Pyramid, Vec<Line>) {
    let (pts, lines) = channel();
    let mut o = BuildOptions {
        levels: levels.parse::<LevelSpec>().unwrap(),
        breaklines: lines.clone(),
        ..Default::default()
    };
    o.generalize.enabled = generalize;
    (build(&pts, &o, &mut |_| {}).unwrap(), lines)
}

fn print(what: &str, f: &[LevelFidelity]) {
    for l in f {
        eprintln!(
            "{what} level {}: eps {:.3} tris {} real {} gen {} max {:.4} rms {:.4} covered {:.3} (γ {:.3}) falling {} uphill {} (rough {})",
            l.level,
            l.epsilon,
            l.triangles,
            l.real_constraints,
            l.generalized_constraints,
            l.max_deviation,
            l.rms_deviation,
            l.covered_share,
            l.gamma,
            l.falling_lines,
            l.uphill_steps,
            l.rough_lines
        );
    }
}

/// A line that falls overall but climbs by more than the threshold itself is rough: it
/// is counted apart and its steps stay out of `uphill_steps`; a line drawn uphill is
/// neither.
#[test]
fn rough_lines_are_left_out_of_the_uphill_count() {
    let (p, lines) = pyramid("20%,10%", true);
    let bumpy = Line {
        id: 8,
        vertices: (0..=50)
            .map(|k| {
                let x = 2.0 * k as f64;
                let bump = if (20..30).contains(&k) { 30.0 } else { 0.0 };
                [x, 90.0, 100.0 - 0.2 * x + bump]
            })
            .collect(),
        closed: false,
        place: None,
    };
    let mut drawn_uphill = lines[0].clone();
    drawn_uphill.id = 9;
    drawn_uphill.vertices.reverse();
    let all = [lines[0].clone(), bumpy, drawn_uphill];
    let alone = fidelity(&p, &lines, &FidelityOptions::default());
    let f = fidelity(&p, &all, &FidelityOptions::default());
    for (a, l) in alone.iter().zip(&f) {
        assert_eq!(l.lines, 3);
        assert_eq!(l.falling_lines, 1, "level {}", l.level);
        assert_eq!(l.rough_lines, 1, "level {}", l.level);
        assert_eq!(l.uphill_steps, a.uphill_steps, "level {}", l.level);
    }
}

#[test]
fn finest_level_follows_the_breakline() {
    // The last level's tolerance is tiny: every point with an error becomes a vertex,
    // the breakline's vertices among them.
    let (p, lines) = pyramid("10%,3%,1e-9", true);
    let f = fidelity(&p, &lines, &FidelityOptions::default());
    print("finest", &f);
    let last = f.last().unwrap();
    let k = last.level;
    for v in &lines[0].vertices {
        let i = p
            .points
            .iter()
            .position(|q| q.x == v[0] && q.y == v[1])
            .expect("breakline vertices are points of S");
        assert!(p.point_first_level[i].is_some_and(|l| l <= k));
    }
    assert_eq!(last.lines, 1);
    assert_eq!(last.skipped_lines, 0);
    assert_eq!(last.falling_lines, 1);
    assert_eq!(last.outside_samples, 0);
    assert_eq!(last.samples, 200 * 17 + 1);
    assert!(last.max_deviation < 1e-9, "{}", last.max_deviation);
    assert_eq!(last.covered_share, 1.0);
    assert_eq!(last.uphill_steps, 0);
    assert_eq!(last.rough_lines, 0);
    // Coarser levels stray further.
    assert!(f[0].max_deviation > last.max_deviation);
}

#[test]
fn generalization_covers_more_of_the_breakline() {
    let levels = "20%,10%,5%,2%";
    let (on, lines) = pyramid(levels, true);
    let (off, _) = pyramid(levels, false);
    let f_on = fidelity(&on, &lines, &FidelityOptions::default());
    let f_off = fidelity(&off, &lines, &FidelityOptions::default());
    print("on ", &f_on);
    print("off", &f_off);
    assert!(f_off.iter().all(|l| l.generalized_constraints == 0));
    assert!(f_on[0].generalized_constraints > 0);
    // With generalization on, the levels' constraint edges stand for more of the line.
    for (a, b) in f_on.iter().zip(&f_off) {
        assert!(a.covered_share >= b.covered_share, "level {}", a.level);
    }
    assert!(
        f_on[0].covered_share > f_off[0].covered_share,
        "covered on {} off {}",
        f_on[0].covered_share,
        f_off[0].covered_share
    );
    // The deviations are printed, not compared: on this terrain the generalized edges are
    // edges the Delaunay mesh of the level has anyway, so both surfaces are the same at
    // the coarse levels.
}
