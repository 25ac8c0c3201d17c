//! `cdp extract --format landxml`: parsed with an XML parser of its own (roxmltree) and
//! checked point by point and face by face against `cdp extract --format json` of the same
//! level.
mod common;

use std::collections::{HashMap, HashSet};

use common::*;

const NS: &str = "http://www.landxml.org/schema/LandXML-1.2";

fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> roxmltree::Node<'a, 'i> {
    n.children()
        .find(|c| c.has_tag_name((NS, name)))
        .unwrap_or_else(|| panic!("no {name} in {:?}", n.tag_name()))
}

fn numbers(text: Option<&str>) -> Vec<f64> {
    text.unwrap_or("")
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect()
}

#[test]
fn landxml_is_the_level_with_y_before_x_and_its_breaklines() {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let file = build_valley(dir.path());
    let mut kinds_seen = HashSet::new();
    for (level, window) in VALLEY_EXTRACTS {
        let mut args = vec!["extract", s(&file), "--level", level];
        args.extend(window);
        let j = json(&cdp(&[&args[..], &["--format", "json"]].concat()));
        let out = dir.path().join(format!("l{level}.xml"));
        // The format from the extension.
        ok(&cdp(&[&args[..], &["-o", s(&out)]].concat()));
        let text = std::fs::read_to_string(&out).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let root = doc.root_element();
        assert!(root.has_tag_name((NS, "LandXML")));
        assert_eq!(root.attribute("version"), Some("1.2"));
        let units = child(child(root, "Units"), "Metric");
        assert_eq!(units.attribute("linearUnit"), Some("meter"));
        assert_eq!(
            child(root, "CoordinateSystem").attribute("epsgCode"),
            Some("32633")
        );
        let surface = child(child(root, "Surfaces"), "Surface");
        assert_eq!(
            surface.attribute("name"),
            Some(format!("valley level {level}").as_str())
        );
        let def = child(surface, "Definition");
        assert_eq!(def.attribute("surfType"), Some("TIN"));

        // Points: id = point id + 1, unique; "northing easting elevation" bit for bit.
        let vertices: HashMap<u64, [f64; 3]> = json_vertices(&j).into_iter().collect();
        let mut ids = HashSet::new();
        let pnts: Vec<_> = child(def, "Pnts")
            .children()
            .filter(|c| c.is_element())
            .collect();
        assert_eq!(pnts.len(), vertices.len());
        for p in &pnts {
            assert!(p.has_tag_name((NS, "P")));
            let id: u64 = p.attribute("id").unwrap().parse().unwrap();
            assert!(ids.insert(id), "id {id} twice");
            let [x, y, z] = vertices[&(id - 1)];
            assert_eq!(numbers(p.text()), [y, x, z], "point {id}");
        }
        let zs = vertices.values().map(|v| v[2]);
        let lo = zs.clone().fold(f64::INFINITY, f64::min);
        let hi = zs.fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(
            def.attribute("elevMin").unwrap().parse::<f64>().unwrap(),
            lo
        );
        assert_eq!(
            def.attribute("elevMax").unwrap().parse::<f64>().unwrap(),
            hi
        );

        // Faces: the level's triangles in order, corners in the same (counter-clockwise) order.
        let faces: Vec<Vec<u64>> = child(def, "Faces")
            .children()
            .filter(|c| c.is_element())
            .map(|f| numbers(f.text()).iter().map(|&v| v as u64 - 1).collect())
            .collect();
        let triangles: Vec<Vec<u64>> = j["triangles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                t.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap())
                    .collect()
            })
            .collect();
        assert!(!faces.is_empty());
        assert_eq!(faces, triangles);

        // Neighbours: side i of face f (corner i to corner i + 1) is shared with face n_i
        // (1-based), the other way round; 0 exactly where no other face has that side.
        let mut sharing: HashMap<[u64; 2], Vec<usize>> = HashMap::new();
        for (f, c) in faces.iter().enumerate() {
            for i in 0..3 {
                let (a, b) = (c[i], c[(i + 1) % 3]);
                sharing.entry([a.min(b), a.max(b)]).or_default().push(f + 1);
            }
        }
        let ns: Vec<Vec<f64>> = child(def, "Faces")
            .children()
            .filter(|c| c.is_element())
            .map(|f| numbers(f.attribute("n")))
            .collect();
        let mut inner = 0;
        for (f, (c, n)) in faces.iter().zip(&ns).enumerate() {
            assert_eq!(n.len(), 3);
            for i in 0..3 {
                let (a, b) = (c[i], c[(i + 1) % 3]);
                let others: Vec<usize> = sharing[&[a.min(b), a.max(b)]]
                    .iter()
                    .copied()
                    .filter(|&g| g != f + 1)
                    .collect();
                match n[i] as usize {
                    0 => assert!(others.is_empty(), "face {} side {i}", f + 1),
                    g => {
                        assert_eq!(others, [g], "face {} side {i}", f + 1);
                        let d = &faces[g - 1];
                        assert!((0..3).any(|k| d[k] == b && d[(k + 1) % 3] == a));
                        inner += 1;
                    }
                }
            }
        }
        assert!(inner > faces.len(), "most sides are shared");

        // Breaklines: every constraint edge once, in a polyline of its kind.
        let at: HashMap<[u64; 2], u64> = vertices
            .iter()
            .map(|(&id, v)| ([v[0].to_bits(), v[1].to_bits()], id))
            .collect();
        let mut edges: Vec<(u64, u64, String)> = Vec::new();
        if let Some(lines) = surface
            .children()
            .find(|c| c.has_tag_name((NS, "SourceData")))
        {
            for b in child(lines, "Breaklines")
                .children()
                .filter(|c| c.is_element())
            {
                let kind = b.attribute("desc").unwrap().to_string();
                let pts = numbers(child(b, "PntList3D").text());
                assert_eq!(pts.len() % 3, 0);
                let ids: Vec<u64> = pts
                    .chunks(3)
                    .map(|p| at[&[p[1].to_bits(), p[0].to_bits()]])
                    .collect();
                assert!(ids.len() >= 2);
                for w in ids.windows(2) {
                    edges.push((w[0].min(w[1]), w[0].max(w[1]), kind.clone()));
                }
                kinds_seen.insert(kind);
            }
        }
        let want = json_constraints(&j);
        edges.sort();
        assert!(!want.is_empty(), "level {level} has constraints");
        assert_eq!(edges, want, "level {level}");
    }
    assert_eq!(
        kinds_seen,
        HashSet::from(["real".to_string(), "generalized".to_string()])
    );
}
