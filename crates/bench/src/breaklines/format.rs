//! How `cdp-bench breaklines` writes its numbers: in the Markdown tables and in the JSON
//! lines.

use cdp_pyramid::fidelity::LevelFidelity;
use serde_json::json;

use crate::measure::round;

pub fn pct(x: f64) -> String {
    format!("{:+.1}%", 100.0 * x)
}

pub fn ratio(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        if a == 0.0 {
            1.0
        } else {
            f64::INFINITY
        }
    } else {
        a / b
    }
}

/// The ratio of two counts to three decimals, or the counts themselves ("3 / 0") when the
/// second is 0 and a ratio would say nothing.
pub fn count_ratio(a: u64, b: u64) -> String {
    if b == 0 {
        format!("{a} / 0")
    } else {
        format!("{:.3}", a as f64 / b as f64)
    }
}

/// [`count_ratio`] for JSON: null when the second count is 0.
pub fn count_ratio_json(a: u64, b: u64) -> serde_json::Value {
    if b == 0 {
        serde_json::Value::Null
    } else {
        json!(round(a as f64 / b as f64, 4))
    }
}

/// One count when all agree, else each of them ("a / b / c").
pub fn same_or_each(xs: &[u64]) -> String {
    if xs.windows(2).all(|w| w[0] == w[1]) {
        xs.first().map_or_else(String::new, u64::to_string)
    } else {
        xs.iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(" / ")
    }
}

/// A number with about four significant digits.
pub fn g4(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 1000.0 {
        format!("{x:.0}")
    } else if a >= 100.0 {
        format!("{x:.1}")
    } else if a >= 10.0 {
        format!("{x:.2}")
    } else if a >= 1.0 {
        format!("{x:.3}")
    } else {
        let digits = (3 - a.log10().floor() as i32).clamp(3, 12) as usize;
        format!("{x:.digits$}")
    }
}

pub fn lf_json(f: &LevelFidelity) -> serde_json::Value {
    json!({
        "triangles": f.triangles,
        "real_constraints": f.real_constraints,
        "generalized_constraints": f.generalized_constraints,
        "max_deviation": f.max_deviation,
        "rms_deviation": f.rms_deviation,
        "covered_share": round(f.covered_share, 4),
        "gamma": f.gamma,
        "uphill_steps": f.uphill_steps,
        "falling_lines": f.falling_lines,
        "rough_lines": f.rough_lines,
    })
}

/// Prints one JSON line to stdout.
pub fn json_line(v: serde_json::Value) {
    println!("{v}");
}

/// A table's yes / no.
pub fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// The mark of the recommended row of a table.
pub fn star(recommended: bool) -> &'static str {
    if recommended {
        " ★"
    } else {
        ""
    }
}

/// A triangle count, with its change against off when it has one: "1234 (+2.0%)".
pub fn triangles_cell(triangles: u64, extra: Option<f64>) -> String {
    match extra {
        Some(x) => format!("{triangles} ({})", pct(x)),
        None => triangles.to_string(),
    }
}
