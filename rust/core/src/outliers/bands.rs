//! The occluder test over hundreds of full-size photos in bounded memory (DESIGN.md §4,
//! "Occluders"). Its observations are 48 bytes each, some 5 MB a photo of 12 MP, and held
//! together they would grow with the photos. The test is per cell, so it runs band by band:
//! ranges of layer-0 cells with about [`BAND_BYTES`] of observations each, the photos'
//! observations of each band spilled to an unnamed temporary file (the OS removes it however the
//! process ends) as the photos come, and each band read back and tested alone. The rejected cells
//! are the same as those of one band in memory, which is what a capture of a few dozen photos
//! gets.

use super::{Observation, consensus, read_observations, write_observations};
use crate::error::{Error, Result};
use crate::files::persist::{Decoder, Encoder};
use crate::view::View;
use crate::view::trust::Rejected;
use std::fs::File;
use std::io::{BufReader, BufWriter, Seek, SeekFrom};
use std::path::Path;

/// Observations a band holds at most (about, by the views' cell counts).
pub const BAND_BYTES: u64 = 256 << 20;
/// What one observation takes, in memory and spilled.
const OBSERVATION_BYTES: u64 = std::mem::size_of::<Observation>() as u64;
/// What error messages call the spill.
const SPILL: &str = "the occluder test's temporary file";

/// The photos' observations at one layer, gathered photo by photo for [`Bands::consensus`].
pub struct Bands {
    k: u32,
    views: usize,
    /// The first layer-0 cell of each band after the first.
    starts: Vec<u32>,
    store: Store,
}

enum Store {
    Memory(Vec<Vec<Observation>>),
    Spilled(Vec<BufWriter<File>>),
}

impl Bands {
    /// For the observations of `views` at layer `k` of a surface of `base` layer-0 cells: in
    /// memory, or in bands of about `band_bytes` by the views' cell counts.
    pub fn new(views: &[&View], k: u32, base: u32, band_bytes: u64) -> Result<Bands> {
        let total: u64 = views.iter().map(|v| v.cells_at(k) as u64).sum::<u64>() * OBSERVATION_BYTES;
        let n = total.div_ceil(band_bytes.max(1)).clamp(1, base.max(1) as u64) as usize;
        if n == 1 {
            return Ok(Bands { k, views: views.len(), starts: Vec::new(), store: Store::Memory(Vec::new()) });
        }
        // Equal shares of the views' layer-0 cells (each a layer-0 cell seen by one view).
        let mut seen = vec![0u64; base as usize];
        for v in views {
            for c in v.base_cells() {
                if let Some(s) = seen.get_mut(c as usize) {
                    *s += 1;
                }
            }
        }
        let all: u64 = seen.iter().sum();
        let mut starts = Vec::with_capacity(n - 1);
        let mut running = 0u64;
        for (c, s) in seen.iter().enumerate() {
            if running * n as u64 >= all * (starts.len() as u64 + 1) && starts.len() + 1 < n {
                starts.push(c as u32);
            }
            running += s;
        }
        Bands::with_starts(k, views.len(), starts)
    }

    /// Bands from the first layer-0 cell of each band after the first.
    fn with_starts(k: u32, views: usize, starts: Vec<u32>) -> Result<Bands> {
        let files = (0..=starts.len())
            .map(|_| tempfile::tempfile().map(BufWriter::new).map_err(spill_error))
            .collect::<Result<_>>()?;
        Ok(Bands { k, views, starts, store: Store::Spilled(files) })
    }

    /// How many bands the test runs in (1: in memory).
    pub fn bands(&self) -> usize {
        self.starts.len() + 1
    }

    /// One view's observations.
    pub fn add(&mut self, obs: Vec<Observation>) -> Result<()> {
        let files = match &mut self.store {
            Store::Memory(held) => {
                held.push(obs);
                return Ok(());
            }
            Store::Spilled(files) => files,
        };
        let mut parts: Vec<Vec<Observation>> = vec![Vec::new(); files.len()];
        for o in obs {
            let base = (o.key >> (2 * self.k)) as u32;
            parts[self.starts.partition_point(|&s| s <= base)].push(o);
        }
        for (f, p) in files.iter_mut().zip(parts) {
            if !p.is_empty() {
                write_observations(&mut Encoder::new(f), &p).map_err(spill_error)?;
            }
        }
        Ok(())
    }

    /// Per view, its rejected cells ([`consensus`]), band after band.
    pub fn consensus(self) -> Result<Vec<Option<Rejected>>> {
        let files = match self.store {
            Store::Memory(held) => return Ok(consensus(held, self.views, self.k)),
            Store::Spilled(files) => files,
        };
        let mut out: Vec<Option<Rejected>> = vec![None; self.views];
        for f in files {
            let mut f = f.into_inner().map_err(|e| spill_error(e.into_error()))?;
            let len = f.seek(SeekFrom::End(0)).map_err(spill_error)?;
            f.seek(SeekFrom::Start(0)).map_err(spill_error)?;
            let mut input = BufReader::new(f);
            let mut d = Decoder::new(&mut input, len, Path::new(SPILL));
            let mut band = Vec::new();
            while d.remaining() > 0 {
                band.push(read_observations(&mut d, self.views)?);
            }
            // Bands ascend, and each band's cells ascend per view.
            for (o, r) in out.iter_mut().zip(consensus(band, self.views, self.k)) {
                if let Some(r) = r {
                    let o = o.get_or_insert_with(|| Rejected { layer: r.layer, ..Default::default() });
                    o.keys.extend(r.keys);
                    o.weights.extend(r.weights);
                }
            }
        }
        Ok(out)
    }
}

fn spill_error(source: std::io::Error) -> Error {
    Error::Io { path: std::env::temp_dir().join("(an unnamed file of the occluder test)"), source }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Observations of 40 cells at layer 1 (10 layer-0 cells) by 12 views on a ring, some of
    /// them occluded; per view, ascending keys.
    fn capture() -> Vec<Vec<Observation>> {
        (0..12u32)
            .map(|v| {
                let a = (v as f32 * 30.0).to_radians();
                (0..40u64)
                    .filter(|c| (c + v as u64) % 5 != 0)
                    .map(|key| {
                        let grey = 0.2 + (key as f32 * 0.618).fract() * 0.6;
                        let occluded = (key * 7 + v as u64 * 3) % 11 == 0;
                        Observation {
                            key,
                            view: v,
                            rgb: if occluded { [0.9, 0.1, 0.5] } else { [grey; 3] },
                            mask: 1.0,
                            dir: Vec3::new(a.cos(), a.sin(), 0.5).normalize(),
                            contrast: 0.0,
                            cos: 1.0,
                        }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn bands_on_disk_reject_what_one_band_in_memory_rejects() {
        let want = consensus(capture(), 12, 1);
        assert!(want.iter().flatten().map(|r| r.keys.len()).sum::<usize>() > 10, "{want:?}");
        for starts in [vec![5], vec![1, 2, 7], (1..10).collect()] {
            let mut b = Bands::with_starts(1, 12, starts.clone()).expect("temporary files");
            assert_eq!(b.bands(), starts.len() + 1);
            for v in capture() {
                b.add(v).expect("spilled");
            }
            assert_eq!(b.consensus().expect("read back"), want, "bands from {starts:?}");
        }
    }
}
