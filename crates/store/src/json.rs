//! The JSON values of the meta table. Floats are written as JSON numbers (shortest
//! round-trip form, read back bit-exact); the non-finite ones, which JSON has no number
//! for, as the strings "NaN", "Infinity" and "-Infinity".

use cdp_pyramid::{Bounds, LevelInfo};
use serde_json::{json, Map, Value};

pub(crate) fn f64_to_json(f: f64) -> Value {
    if f.is_nan() {
        Value::from("NaN")
    } else if f == f64::INFINITY {
        Value::from("Infinity")
    } else if f == f64::NEG_INFINITY {
        Value::from("-Infinity")
    } else {
        Value::from(f)
    }
}

fn json_to_f64(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => match s.as_str() {
            "NaN" => Some(f64::NAN),
            "Infinity" => Some(f64::INFINITY),
            "-Infinity" => Some(f64::NEG_INFINITY),
            _ => None,
        },
        _ => None,
    }
}

fn get_f64(o: &Map<String, Value>, key: &str) -> Result<f64, String> {
    o.get(key)
        .and_then(json_to_f64)
        .ok_or_else(|| format!("missing or non-numeric {key:?}"))
}

fn get_u64(o: &Map<String, Value>, key: &str) -> Result<u64, String> {
    o.get(key)
        .and_then(Value::as_u64)
        .ok_or_else(|| format!("missing or non-integer {key:?}"))
}

pub(crate) fn levels_to_json(levels: &[LevelInfo]) -> String {
    let v: Vec<Value> = levels
        .iter()
        .map(|l| {
            json!({
                "epsilon": f64_to_json(l.epsilon),
                "max_error": f64_to_json(l.max_error),
                "rmse": f64_to_json(l.rmse),
                "vertices": l.vertices,
                "triangles": l.triangles,
                "real_constraints": l.real_constraints,
                "generalized_constraints": l.generalized_constraints,
                "radius": f64_to_json(l.radius),
                "gamma": f64_to_json(l.gamma),
                "line_tolerance": f64_to_json(l.line_tolerance),
                "river_tolerance": f64_to_json(l.river_tolerance),
            })
        })
        .collect();
    Value::Array(v).to_string()
}

pub(crate) fn levels_from_json(s: &str) -> Result<Vec<LevelInfo>, String> {
    let v: Value = serde_json::from_str(s).map_err(|e| e.to_string())?;
    let arr = v.as_array().ok_or("not a JSON array")?;
    arr.iter()
        .enumerate()
        .map(|(i, l)| {
            let o = l
                .as_object()
                .ok_or_else(|| format!("level {i}: not an object"))?;
            let f = |k| get_f64(o, k).map_err(|e| format!("level {i}: {e}"));
            let u = |k| get_u64(o, k).map_err(|e| format!("level {i}: {e}"));
            // Optional (0 when absent), but not malformed.
            let opt = |k, absent| match o.get(k) {
                None => Ok(absent),
                Some(_) => f(k),
            };
            Ok(LevelInfo {
                epsilon: f("epsilon")?,
                max_error: f("max_error")?,
                rmse: f("rmse")?,
                vertices: u("vertices")?,
                triangles: u("triangles")?,
                real_constraints: u("real_constraints")?,
                generalized_constraints: u("generalized_constraints")?,
                radius: opt("radius", 0.0)?,
                gamma: opt("gamma", 0.0)?,
                line_tolerance: opt("line_tolerance", 1.0)?,
                river_tolerance: opt("river_tolerance", 1.0)?,
            })
        })
        .collect()
}

pub(crate) fn bounds_to_json(b: &Bounds) -> String {
    json!({
        "min_x": f64_to_json(b.min_x),
        "min_y": f64_to_json(b.min_y),
        "min_z": f64_to_json(b.min_z),
        "max_x": f64_to_json(b.max_x),
        "max_y": f64_to_json(b.max_y),
        "max_z": f64_to_json(b.max_z),
    })
    .to_string()
}

pub(crate) fn bounds_from_json(s: &str) -> Result<Bounds, String> {
    let v: Value = serde_json::from_str(s).map_err(|e| e.to_string())?;
    let o = v.as_object().ok_or("not a JSON object")?;
    Ok(Bounds {
        min_x: get_f64(o, "min_x")?,
        min_y: get_f64(o, "min_y")?,
        min_z: get_f64(o, "min_z")?,
        max_x: get_f64(o, "max_x")?,
        max_y: get_f64(o, "max_y")?,
        max_z: get_f64(o, "max_z")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_radius_and_gamma_are_optional_but_checked() {
        let base = r#""epsilon": 1, "max_error": 0.5, "rmse": 0.25, "vertices": 3,
            "triangles": 1, "real_constraints": 0, "generalized_constraints": 0"#;
        let l = levels_from_json(&format!("[{{{base}}}]")).unwrap();
        assert_eq!((l[0].radius, l[0].gamma), (0.0, 0.0));
        assert_eq!((l[0].line_tolerance, l[0].river_tolerance), (1.0, 1.0));
        let l = levels_from_json(&format!(r#"[{{{base}, "radius": 2.5, "gamma": 0.1}}]"#)).unwrap();
        assert_eq!((l[0].radius, l[0].gamma), (2.5, 0.1));
        let e = levels_from_json(&format!(r#"[{{{base}, "radius": "wide"}}]"#)).unwrap_err();
        assert!(e.contains("level 0") && e.contains("radius"), "{e}");
        let back = levels_from_json(&levels_to_json(&l)).unwrap();
        assert_eq!(back, l);
    }

    #[test]
    fn floats_round_trip() {
        let vals = [
            0.1,
            -0.0,
            1e-310,
            f64::MAX,
            f64::MIN_POSITIVE,
            2.0f64.sqrt(),
            f64::INFINITY,
            f64::NEG_INFINITY,
            123_456_789.123_456_79,
        ];
        for &x in &vals {
            let b = Bounds {
                min_x: x,
                min_y: x,
                min_z: x,
                max_x: x,
                max_y: x,
                max_z: x,
            };
            let back = bounds_from_json(&bounds_to_json(&b)).unwrap();
            assert_eq!(back.min_x.to_bits(), x.to_bits());
        }
        let b = Bounds {
            min_x: f64::NAN,
            min_y: 0.0,
            min_z: 0.0,
            max_x: 0.0,
            max_y: 0.0,
            max_z: 0.0,
        };
        assert!(bounds_from_json(&bounds_to_json(&b))
            .unwrap()
            .min_x
            .is_nan());
    }
}
