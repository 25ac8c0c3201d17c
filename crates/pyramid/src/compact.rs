//! Compact per-point arrays for the builds that hold every data point (the tiled build's
//! coarse levels and merge): a level per point in one byte, a mark per point in one bit, and
//! the levels of the few points that have one (the vertices: about 1% of a terrain's points)
//! at a bit and a half a point plus a byte a vertex.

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

/// A level for each point of a fixed set (the vertices), none for the others, found in
/// constant time: a bit per point (whether it has a level), the number of points with one
/// before each 64 (a `u32` a 64 points), and the levels of those that have one in id order
/// ([`LevelOf`] over them: a byte each while there are fewer than 255 levels).
pub(crate) struct LevelIndex {
    bits: Vec<u64>,
    before: Vec<u32>,
    levels: LevelOf,
    n: usize,
}

impl Default for LevelIndex {
    /// No points.
    fn default() -> Self {
        LevelIndex::new(0, 0, Vec::new())
    }
}

impl LevelIndex {
    /// `n` points of which those of `of` (point, level; any order, each point once) have a
    /// level, for levels `0..levels`.
    pub(crate) fn new(n: usize, levels: usize, mut of: Vec<(u32, u32)>) -> Self {
        of.sort_unstable();
        let words = n.div_ceil(64);
        let mut bits = vec![0u64; words];
        let mut level_of = LevelOf::new(of.len(), levels);
        for (i, &(p, l)) in of.iter().enumerate() {
            debug_assert!((p as usize) < n && (i == 0 || of[i - 1].0 < p));
            bits[p as usize / 64] |= 1 << (p % 64);
            level_of.set(i as u32, l);
        }
        let mut before = Vec::with_capacity(words);
        let mut count = 0u32;
        for w in &bits {
            before.push(count);
            count += w.count_ones();
        }
        LevelIndex {
            bits,
            before,
            levels: level_of,
            n,
        }
    }

    /// The index of [`LevelOf`] `f`'s points with a level.
    pub(crate) fn of_levels(f: &LevelOf, levels: usize) -> Self {
        let of = (0..f.len() as u32)
            .filter_map(|p| f.level(p).map(|l| (p, l)))
            .collect();
        LevelIndex::new(f.len(), levels, of)
    }

    /// The level of point `p`, `u32::MAX` for none.
    #[inline]
    pub(crate) fn get(&self, p: u32) -> u32 {
        let (w, b) = (p as usize / 64, p % 64);
        let word = self.bits[w];
        if word >> b & 1 == 0 {
            return NONE;
        }
        let below = (word & ((1u64 << b) - 1)).count_ones();
        self.levels.get(self.before[w] + below)
    }

    /// The level of point `p`, `None` for none.
    #[inline]
    pub(crate) fn level(&self, p: u32) -> Option<u32> {
        Some(self.get(p)).filter(|&l| l != NONE)
    }

    /// The points with a level, ascending, with it.
    pub(crate) fn members(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.bits
            .iter()
            .enumerate()
            .flat_map(|(w, &word)| {
                let mut rest = word;
                std::iter::from_fn(move || {
                    (rest != 0).then(|| {
                        let b = rest.trailing_zeros();
                        rest &= rest - 1;
                        w as u32 * 64 + b
                    })
                })
            })
            .enumerate()
            .map(|(i, p)| (p, self.levels.get(i as u32)))
    }

    /// Every point's level, `None` for none.
    pub(crate) fn to_options(&self) -> Vec<Option<u32>> {
        let mut out = vec![None; self.n];
        for (p, l) in self.members() {
            out[p as usize] = Some(l);
        }
        out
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
    fn an_index_gives_its_members_levels_and_none_to_the_others() {
        for (n, levels) in [
            (0usize, 6usize),
            (1, 6),
            (63, 6),
            (64, 6),
            (65, 6),
            (1000, 6),
            (1000, 300),
        ] {
            // Every third point and the last, in descending order, levels cycling.
            let of: Vec<(u32, u32)> = (0..n as u32)
                .rev()
                .filter(|&p| p % 3 == 0 || p + 1 == n as u32)
                .map(|p| (p, (p * 7) % levels as u32))
                .collect();
            let index = LevelIndex::new(n, levels, of.clone());
            for p in 0..n as u32 {
                let want = of.iter().find(|x| x.0 == p).map(|x| x.1);
                assert_eq!(index.level(p), want, "point {p} of {n}");
                assert_eq!(index.get(p), want.unwrap_or(u32::MAX));
            }
            let mut sorted = of.clone();
            sorted.sort_unstable();
            assert_eq!(index.members().collect::<Vec<_>>(), sorted);
            let options = index.to_options();
            let mut f = LevelOf::new(n, levels);
            for &(p, l) in &of {
                f.set(p, l);
                assert_eq!(options[p as usize], Some(l));
            }
            assert_eq!(options.iter().filter(|o| o.is_some()).count(), of.len());
            assert_eq!(
                LevelIndex::of_levels(&f, levels)
                    .members()
                    .collect::<Vec<_>>(),
                sorted
            );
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
