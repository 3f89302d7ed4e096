//! The layer stacks of a build: the independent layers' gaps filled top-down from the views'
//! summed cells, and the dependent layers splatted from the dependent views and filled the same
//! way (DESIGN.md §4 order). The model decides what goes in ([`crate::model`]); this is the maths.

use super::splat::{self, SplatView, Strength};
use super::{DependentLayer, IndependentLayer, filter, flood};
use crate::directions::partition::Rule;
use crate::geometry::surface::Surface;

/// Top-down gap filling of the independent pyramid: per layer, flood fill, then filtering of what
/// is still missing from the layer above (DESIGN.md §4 order).
///
/// With `agree` (a capture's photos, which no in-place repaint updates), a cell whose four
/// children hold takes their mean first, whatever views it has of its own: views fill different
/// layers (each its depth's), so with view-dependent photos each layer would average another
/// subset of them, and the dependent offsets (made against the coarse layers' colour) would not
/// fit the fine layers a render reads. Held out on spot_glossy: +0.06 dB at the default bias, and
/// no more swings of up to 3 dB between neighbouring biases (benches/README.md, "Captures").
pub fn fill_gaps(surface: &Surface, mut independent: Vec<IndependentLayer>, agree: bool) -> Vec<IndependentLayer> {
    let layers = surface.layers();
    for k in (0..=layers).rev() {
        let rings = flood::flood_rings(k, layers);
        if k < layers {
            let (lo, hi) = independent.split_at_mut(k as usize + 1);
            if agree {
                filter::agree_independent(surface, &hi[0], &mut lo[k as usize], k);
            }
            flood::flood_independent(surface, &mut lo[k as usize], k, rings);
            filter::filter_independent(surface, &hi[0], &mut lo[k as usize], k);
        } else {
            flood::flood_independent(surface, &mut independent[k as usize], k, rings);
        }
    }
    independent
}

/// The dependent pyramid from the dependent views' parts: their cells splatted into hemisphere
/// arrays at every layer up to `top` ([`splat`]), then flooded and filtered top-down. It needs
/// no independent colour. Layers above `top` stay empty.
pub fn build_dependent(
    surface: &Surface,
    views: &[SplatView<'_>],
    n: u32,
    top: u32,
    (strength, reach, rule): (Strength, f32, Rule),
) -> Vec<DependentLayer> {
    let layers = surface.layers();
    let splat = |k| splat::splat_layer(surface, views, k, n, strength, reach, rule);
    let mut dependent: Vec<DependentLayer> =
        (0..=layers).map(|k| if k <= top { splat(k) } else { DependentLayer::new(n) }).collect();
    for k in (0..=top).rev() {
        flood::flood_dependent(surface, &mut dependent[k as usize], k, flood::flood_rings(k, layers), n);
        if k < top {
            let (lo, hi) = dependent.split_at_mut(k as usize + 1);
            filter::filter_dependent(surface, &hi[0], &mut lo[k as usize], k, n);
        }
    }
    dependent
}
