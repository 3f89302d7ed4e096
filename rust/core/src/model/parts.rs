//! A view's contributions to the pyramids (its parts), as the model caches them between builds:
//! made by [`super::build`], updated by [`super::reimage`].

use crate::pyramid::fill::{DependentPart, IndependentPart};

pub(super) enum Parts {
    Independent(Vec<IndependentPart>),
    Dependent(Vec<DependentPart>),
    /// A capture photo (kind `Both`), or an independent view that released its raster: its
    /// independent parts (at its bracketing layers, biased) and its dependent ones (at its depth,
    /// moved down to the highest dependent layer; none for an independent view). The independent
    /// ones, the larger by far, are made again for each build that needs them and dropped after
    /// it: such a view is not repainted in place, and its cache then costs its coarse dependent
    /// lists.
    Streamed(Option<Vec<IndependentPart>>, Vec<DependentPart>),
}

impl Parts {
    pub(super) fn independent(&self) -> Option<&[IndependentPart]> {
        match self {
            Parts::Independent(p) | Parts::Streamed(Some(p), _) => Some(p),
            Parts::Streamed(None, _) => None,
            Parts::Dependent(_) => None,
        }
    }
    pub(super) fn dependent(&self) -> Option<&[DependentPart]> {
        match self {
            Parts::Dependent(p) | Parts::Streamed(_, p) => Some(p),
            Parts::Independent(_) => None,
        }
    }
    pub(super) fn bytes(&self) -> usize {
        let i: usize = self.independent().map_or(0, |p| p.iter().map(|(_, e)| e.len() * 24).sum());
        let d: usize = self.dependent().map_or(0, |p| p.iter().map(DependentPart::bytes).sum());
        i + d
    }
}

pub(super) struct Cached {
    pub(super) generation: u64,
    pub(super) parts: Parts,
}
