//! Level tolerances: `--levels 40,20,10` (height units) or `--levels 5%,2%,1%` (of the z range).

use std::str::FromStr;

/// One level's tolerance as the user wrote it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tolerance {
    /// In height units.
    Absolute(f64),
    /// In percent of the z range of the data.
    Percent(f64),
}

/// The tolerances of all levels, coarsest first.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelSpec(pub Vec<Tolerance>);

/// The default: six levels, geometric from 5% to 0.1% of the z range
/// (5%, 2.29%, 1.05%, 0.48%, 0.22%, 0.1%).
pub const DEFAULT_LEVELS: usize = 6;
pub const DEFAULT_COARSEST_PERCENT: f64 = 5.0;
pub const DEFAULT_FINEST_PERCENT: f64 = 0.1;

impl Default for LevelSpec {
    fn default() -> Self {
        let n = DEFAULT_LEVELS;
        let ratio = (DEFAULT_FINEST_PERCENT / DEFAULT_COARSEST_PERCENT).powf(1.0 / (n - 1) as f64);
        LevelSpec(
            (0..n)
                .map(|i| Tolerance::Percent(DEFAULT_COARSEST_PERCENT * ratio.powi(i as i32)))
                .collect(),
        )
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LevelError {
    #[error(
        "level {index}: cannot read {text:?} as a tolerance (a number, or a number followed by %)"
    )]
    Parse { index: usize, text: String },
    #[error("level {index}: the tolerance must be a positive finite number, got {text:?}")]
    NotPositive { index: usize, text: String },
    #[error("levels must be strictly decreasing (coarsest first): level {index} is {value} after {previous}")]
    NotDecreasing {
        index: usize,
        value: f64,
        previous: f64,
    },
    #[error("no levels given")]
    Empty,
}

impl FromStr for LevelSpec {
    type Err = LevelError;
    fn from_str(s: &str) -> Result<Self, LevelError> {
        let mut out = Vec::new();
        for (index, part) in s.split(',').map(str::trim).enumerate() {
            if part.is_empty() {
                return Err(LevelError::Parse {
                    index,
                    text: part.into(),
                });
            }
            let (num, pct) = match part.strip_suffix('%') {
                Some(n) => (n.trim(), true),
                None => (part, false),
            };
            let v: f64 = num.parse().map_err(|_| LevelError::Parse {
                index,
                text: part.into(),
            })?;
            if !(v.is_finite() && v > 0.0) {
                return Err(LevelError::NotPositive {
                    index,
                    text: part.into(),
                });
            }
            out.push(if pct {
                Tolerance::Percent(v)
            } else {
                Tolerance::Absolute(v)
            });
        }
        if out.is_empty() {
            return Err(LevelError::Empty);
        }
        Ok(LevelSpec(out))
    }
}

impl LevelSpec {
    /// The tolerances in height units for data whose z range is `z_range`.
    ///
    /// # Errors
    /// [`LevelError::NotDecreasing`] unless the resolved tolerances strictly decrease.
    pub fn resolve(&self, z_range: f64) -> Result<Vec<f64>, LevelError> {
        let eps: Vec<f64> = self
            .0
            .iter()
            .map(|t| match *t {
                Tolerance::Absolute(v) => v,
                Tolerance::Percent(p) => p / 100.0 * z_range,
            })
            .collect();
        for i in 1..eps.len() {
            if eps[i].partial_cmp(&eps[i - 1]) != Some(std::cmp::Ordering::Less) {
                return Err(LevelError::NotDecreasing {
                    index: i,
                    value: eps[i],
                    previous: eps[i - 1],
                });
            }
        }
        if eps.is_empty() {
            return Err(LevelError::Empty);
        }
        Ok(eps)
    }
}

impl std::fmt::Display for LevelSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self
            .0
            .iter()
            .map(|t| match t {
                Tolerance::Absolute(v) => format!("{v}"),
                Tolerance::Percent(p) => format!("{p}%"),
            })
            .collect();
        write!(f, "{}", parts.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_resolves() {
        let s: LevelSpec = "5%,2%,1%".parse().unwrap();
        assert_eq!(s.resolve(1000.0).unwrap(), vec![50.0, 20.0, 10.0]);
        let a: LevelSpec = "40, 20,10".parse().unwrap();
        assert_eq!(a.resolve(1.0).unwrap(), vec![40.0, 20.0, 10.0]);
        assert!(matches!(
            "4,x".parse::<LevelSpec>(),
            Err(LevelError::Parse { index: 1, .. })
        ));
        assert!(matches!(
            "4,-1".parse::<LevelSpec>(),
            Err(LevelError::NotPositive { index: 1, .. })
        ));
        assert!(matches!(
            "1,2".parse::<LevelSpec>().unwrap().resolve(1.0),
            Err(LevelError::NotDecreasing { .. })
        ));
        let d = LevelSpec::default().resolve(100.0).unwrap();
        assert_eq!(d.len(), 6);
        assert!((d[0] - 5.0).abs() < 1e-12 && (d[5] - 0.1).abs() < 1e-12);
    }
}
