//! Compact per-point arrays for the builds that hold every data point (the tiled build's
//! merge): a level per point in one byte, a mark per point in one bit.

/// No level.
const NONE: u32 = u32::MAX;

/// A level or none per point: one byte a point while there are fewer than 255 levels (the
/// byte 255 is none), four bytes a point otherwise.
pub(crate) enum LevelOf {
    Byte(Vec<u8>),
    Word(Vec<u32>),
}

impl Default for LevelOf {
    /// No points.
    fn default() -> Self {
        LevelOf::Byte(Vec::new())
    }
}

impl LevelOf {
    /// `n` points without a level, for levels `0..levels`.
    pub(crate) fn new(n: usize, levels: usize) -> Self {
        if levels < u8::MAX as usize {
            LevelOf::Byte(vec![u8::MAX; n])
        } else {
            LevelOf::Word(vec![NONE; n])
        }
    }

    /// The level of point `p`, `u32::MAX` for none.
    #[inline]
    pub(crate) fn get(&self, p: u32) -> u32 {
        match self {
            LevelOf::Byte(v) => match v[p as usize] {
                u8::MAX => NONE,
                l => l as u32,
            },
            LevelOf::Word(v) => v[p as usize],
        }
    }

    /// Sets the level of point `p` (one of the levels it was made for).
    #[inline]
    pub(crate) fn set(&mut self, p: u32, l: u32) {
        match self {
            LevelOf::Byte(v) => {
                debug_assert!(l < u8::MAX as u32);
                v[p as usize] = l as u8;
            }
            LevelOf::Word(v) => v[p as usize] = l,
        }
    }

    /// The level of point `p`, `None` for none.
    #[inline]
    pub(crate) fn level(&self, p: u32) -> Option<u32> {
        Some(self.get(p)).filter(|&l| l != NONE)
    }

    /// The number of points.
    pub(crate) fn len(&self) -> usize {
        match self {
            LevelOf::Byte(v) => v.len(),
            LevelOf::Word(v) => v.len(),
        }
    }

    /// Every point's level, `None` for none.
    pub(crate) fn to_options(&self) -> Vec<Option<u32>> {
        (0..self.len() as u32).map(|p| self.level(p)).collect()
    }
}

/// A mark per point, one bit each.
pub(crate) struct Marks(Vec<u64>);

impl Marks {
    /// `n` points, none marked.
    pub(crate) fn new(n: usize) -> Self {
        Marks(vec![0; n.div_ceil(64)])
    }

    /// Marks point `p`; whether it was not marked before.
    #[inline]
    pub(crate) fn mark(&mut self, p: u32) -> bool {
        let (word, bit) = (&mut self.0[p as usize / 64], 1u64 << (p % 64));
        let new = *word & bit == 0;
        *word |= bit;
        new
    }

    /// Whether point `p` is marked.
    #[inline]
    pub(crate) fn is_marked(&self, p: u32) -> bool {
        self.0[p as usize / 64] & (1u64 << (p % 64)) != 0
    }

    /// Unmarks every point.
    pub(crate) fn clear(&mut self) {
        self.0.fill(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_kept_in_a_byte_or_a_word() {
        for levels in [6, 254, 255, 300] {
            let mut f = LevelOf::new(5, levels);
            assert_eq!(matches!(f, LevelOf::Byte(_)), levels < 255);
            f.set(1, 0);
            f.set(3, levels as u32 - 1);
            assert_eq!(
                f.to_options(),
                [None, Some(0), None, Some(levels as u32 - 1), None]
            );
            assert_eq!(f.get(0), u32::MAX);
        }
    }

    #[test]
    fn a_point_is_marked_once_until_the_marks_are_cleared() {
        let mut m = Marks::new(130);
        assert!(m.mark(129) && m.mark(0) && m.mark(64));
        assert!(!m.mark(129) && m.is_marked(64) && !m.is_marked(63));
        m.clear();
        assert!(!m.is_marked(129) && m.mark(129));
    }
}
