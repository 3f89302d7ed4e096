//! The independent sums of a group of views, before they become cells (DESIGN.md §4, "A
//! distributed build"): per layer, each seen cell's [Σ w·m·r, Σ w·m·g, Σ w·m·b, Σ w·m], keys
//! ascending. Sums add, so groups of photos summed on other machines are added in a tree and
//! the client makes the layers from the total.

use super::{IndependentLayer, provenance};
use crate::error::Result;
use crate::files::persist::{Decoder, Encoder};
use crate::geometry::surface::Surface;
use std::io;

/// One layer's sums: keys ascending, no zero weight.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PartialLayer {
    pub keys: Vec<u64>,
    pub sums: Vec<[f32; 4]>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Partial {
    pub layers: Vec<PartialLayer>,
}

impl Partial {
    /// The sums of both groups (a cell's sums added as a's + b's, so the order of a tree of
    /// additions fixes the result).
    pub fn add(a: &Partial, b: &Partial) -> Partial {
        let n = a.layers.len().max(b.layers.len());
        let empty = PartialLayer::default();
        let layers = (0..n)
            .map(|k| {
                let (x, y) = (a.layers.get(k).unwrap_or(&empty), b.layers.get(k).unwrap_or(&empty));
                merge(x, y)
            })
            .collect();
        Partial { layers }
    }

    /// The layers' view cells: colour = Σ w·m·c / Σ w·m.
    pub fn into_layers(self) -> Vec<IndependentLayer> {
        self.layers
            .into_iter()
            .map(|l| IndependentLayer {
                rgb: l.sums.iter().map(|s| [s[0] / s[3], s[1] / s[3], s[2] / s[3]]).collect(),
                weight: l.sums.iter().map(|s| s[3]).collect(),
                provenance: vec![provenance::VIEW; l.keys.len()],
                keys: l.keys,
            })
            .collect()
    }

    /// The sums in `starts.len()` shards by layer-0 cell: shard i holds the cells of the layer-0
    /// cells from `starts[i]` to the next start (ascending, the first 0).
    pub fn split(&self, starts: &[u32]) -> Vec<Partial> {
        let mut out: Vec<Partial> = starts.iter().map(|_| Partial { layers: Vec::new() }).collect();
        for (k, l) in self.layers.iter().enumerate() {
            let cut = |i: usize| match starts.get(i) {
                Some(&b) => l.keys.partition_point(|&key| key >> (2 * k) < b as u64),
                None => l.keys.len(),
            };
            for (i, shard) in out.iter_mut().enumerate() {
                let (a, b) = (cut(i), cut(i + 1));
                shard.layers.push(PartialLayer { keys: l.keys[a..b].to_vec(), sums: l.sums[a..b].to_vec() });
            }
        }
        out
    }

    /// Shards of [`Partial::split`], in order, joined again.
    pub fn join(shards: Vec<Partial>) -> Partial {
        let n = shards.iter().map(|s| s.layers.len()).max().unwrap_or(0);
        let mut layers: Vec<PartialLayer> = (0..n).map(|_| PartialLayer::default()).collect();
        for s in shards {
            for (k, l) in s.layers.into_iter().enumerate() {
                layers[k].keys.extend(l.keys);
                layers[k].sums.extend(l.sums);
            }
        }
        Partial { layers }
    }

    /// Bytes it holds (and about what it takes on the wire).
    pub fn bytes(&self) -> usize {
        self.layers.iter().map(|l| l.keys.len() * 24).sum()
    }

    pub fn write(&self, e: &mut Encoder<'_>) -> io::Result<()> {
        e.len(self.layers.len())?;
        for l in &self.layers {
            e.vec(&l.keys)?;
            e.slice(&l.sums)?;
        }
        Ok(())
    }

    /// Reads sums of `surface`'s cells, checked: keys ascending and within each layer, weights
    /// positive.
    pub fn read(d: &mut Decoder<'_>, surface: &Surface) -> Result<Partial> {
        let n = d.len("partial sums layers", 8)?;
        if n > surface.layers() as usize + 1 {
            return Err(d.corrupt(format!("partial sums of {n} layers; the surface has {}", surface.layers() + 1)));
        }
        let mut layers = Vec::with_capacity(n);
        for k in 0..n {
            let keys: Vec<u64> = d.vec("partial sums keys")?;
            let sums: Vec<[f32; 4]> = d.slice(keys.len(), "partial sums")?;
            let cells = surface.num_cells(k as u32);
            if keys.windows(2).any(|w| w[0] >= w[1]) || keys.last().is_some_and(|&c| c >= cells) {
                return Err(d.corrupt(format!("partial sums of layer {k}: keys not ascending or beyond {cells}")));
            }
            if sums.iter().any(|s| s[3] <= 0.0) {
                return Err(d.corrupt(format!("partial sums of layer {k}: a cell of weight 0 or less")));
            }
            layers.push(PartialLayer { keys, sums });
        }
        Ok(Partial { layers })
    }
}

fn merge(a: &PartialLayer, b: &PartialLayer) -> PartialLayer {
    let mut out = PartialLayer {
        keys: Vec::with_capacity(a.keys.len() + b.keys.len()),
        sums: Vec::with_capacity(a.keys.len() + b.keys.len()),
    };
    let (mut i, mut j) = (0, 0);
    while i < a.keys.len() || j < b.keys.len() {
        let take_a = j == b.keys.len() || (i < a.keys.len() && a.keys[i] < b.keys[j]);
        let take_b = i == a.keys.len() || (j < b.keys.len() && b.keys[j] < a.keys[i]);
        if take_a {
            out.keys.push(a.keys[i]);
            out.sums.push(a.sums[i]);
            i += 1;
        } else if take_b {
            out.keys.push(b.keys[j]);
            out.sums.push(b.sums[j]);
            j += 1;
        } else {
            let (x, y) = (a.sums[i], b.sums[j]);
            out.keys.push(a.keys[i]);
            out.sums.push([x[0] + y[0], x[1] + y[1], x[2] + y[2], x[3] + y[3]]);
            i += 1;
            j += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_add_cell_by_cell_and_keep_keys_ascending() {
        let a = Partial { layers: vec![PartialLayer { keys: vec![1, 4], sums: vec![[1.0, 0.0, 0.0, 1.0]; 2] }] };
        let b = Partial {
            layers: vec![
                PartialLayer { keys: vec![2, 4], sums: vec![[0.0, 2.0, 0.0, 2.0]; 2] },
                PartialLayer { keys: vec![40], sums: vec![[3.0, 3.0, 3.0, 3.0]] },
            ],
        };
        let c = Partial::add(&a, &b);
        assert_eq!(c.layers[0].keys, vec![1, 2, 4]);
        assert_eq!(c.layers[0].sums[2], [1.0, 2.0, 0.0, 3.0]);
        assert_eq!(c.layers[1].keys, vec![40]);
        assert_eq!(Partial::add(&b, &a), c);
        let shards = c.split(&[0, 3, 9]);
        assert_eq!(shards[0].layers[0].keys, vec![1, 2]);
        assert_eq!(shards[1].layers[0].keys, vec![4]);
        // Layer 1's key 40 lies in layer-0 cell 10: the last shard.
        assert!(shards[2].layers[0].keys.is_empty() && shards[2].layers[1].keys == vec![40]);
        assert!(shards[0].layers[1].keys.is_empty());
        assert_eq!(Partial::join(shards), c);
        let l = c.into_layers();
        assert_eq!(l[0].rgb[2], [1.0 / 3.0, 2.0 / 3.0, 0.0]);
        assert_eq!(l[0].weight, vec![1.0, 2.0, 3.0]);
    }
}
