//! The level of detail of the independent colour: which layers a view fills and a render reads.
//!
//! Renders read the depth plus the model's level-of-detail bias (cells finer than a pixel hold the
//! average of many views), but no finer than the atlas's texels (log2 of its texels per layer-0
//! cell; finer cells would alias, as a texel point-samples them) — and never coarser than the
//! depth itself. Views fill by the same rule [`FILL_FINER`] layers finer, so what renders read
//! is filtered from finer cells, and no view fills cells that no render needs.

/// Layers finer than renders read that views fill.
pub const FILL_FINER: f64 = 1.0;

/// The model's level-of-detail bias and its atlas's layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lod {
    /// Layers added to a depth (may be negative).
    pub bias: f64,
    /// log2 of the atlas's texels per layer-0 cell side.
    pub atlas_layer: f64,
}

impl Lod {
    pub fn new(bias: f64, texels_per_cell: u32) -> Lod {
        Lod { bias, atlas_layer: (texels_per_cell.max(1) as f64).log2() }
    }

    /// The bias at `depth`: `bias`, cut back so that depth + bias stays within the atlas's layer
    /// (or the depth, where that is finer).
    pub fn bias_at(&self, depth: f64) -> f64 {
        self.bias.min((self.atlas_layer - depth).max(0.0))
    }

    /// The bias a view at `depth` fills with: [`Lod::bias_at`] one layer finer, so the layers
    /// renders read are filtered from finer cells (an area average, as a texel's footprint is)
    /// rather than binned at their own size.
    pub fn fill_bias_at(&self, depth: f64) -> f64 {
        Lod { atlas_layer: self.atlas_layer + FILL_FINER, ..*self }.bias_at(depth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bias_stops_at_the_atlas_layer_and_never_below_the_depth() {
        let lod = Lod::new(1.5, 8); // atlas layer 3
        assert_eq!(lod.bias_at(1.0), 1.5); // 2.5: within the atlas
        assert_eq!(lod.bias_at(2.0), 1.0); // 3.0: stops at the atlas
        assert_eq!(lod.bias_at(3.5), 0.0); // deeper than the atlas: the depth itself
        assert_eq!(Lod::new(-0.5, 8).bias_at(3.5), -0.5); // a negative bias is kept
        // Views fill one layer finer than renders read.
        assert_eq!(lod.fill_bias_at(2.0), 1.5);
        assert_eq!(lod.fill_bias_at(3.0), 1.0);
        assert_eq!(lod.fill_bias_at(4.5), 0.0);
    }
}
