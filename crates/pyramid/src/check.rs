//! The pyramid's self-check.

use crate::model::Pyramid;

/// One violation found by [`check`].
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The level it concerns, if one.
    pub level: Option<u32>,
    pub message: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.level {
            Some(k) => write!(f, "level {k}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

/// Checks everything a pyramid promises and returns every violation found.
pub fn check(p: &Pyramid) -> Vec<Violation> {
    let _ = p;
    todo!("being written")
}
