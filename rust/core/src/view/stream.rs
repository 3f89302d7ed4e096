//! Views that do not keep their raster (DESIGN.md §3, "Streaming photos"): a photo's id pixels
//! (8 bytes each, 4 per image pixel at supersample 2) and its image are what a capture's memory
//! grows with. A released view keeps its camera, depth and a summary of the cells it sees; when a
//! build needs its pixels again, its image comes back from its [`ImageSource`] (the photo on disk,
//! or the image itself) and is rasterised again — one GPU pass, the same id pixels — for as long
//! as that step needs it. [`for_each_restored`] and [`map_restored`] hold at most two such views at
//! a time, restoring the next while the current one is used.

use super::{Image, Pixels, View};
use crate::error::{Error, Result};
use crate::geometry::surface::Surface;
use crate::gpu::GpuMesh;
use rayon::prelude::*;
use std::borrow::Cow;
use std::ops::Deref;
use std::sync::Arc;

/// Where a released view's image comes back from.
pub trait ImageSource: Send + Sync {
    /// The image, as it was when the view was made (checked against its fingerprint).
    fn image(&self) -> Result<Image>;
    /// What errors name: the photo's file, or "the view's image".
    fn name(&self) -> String;
    /// Bytes it holds in memory.
    fn bytes(&self) -> usize {
        0
    }
}

/// A view's own image kept in memory: the source of a view released without another one (its
/// id pixels dropped, its image kept: a fifth of the memory at supersample 2).
impl ImageSource for Image {
    fn image(&self) -> Result<Image> {
        Ok(self.clone())
    }
    fn name(&self) -> String {
        "the view's image".into()
    }
    fn bytes(&self) -> usize {
        self.len() * if matches!(self.pixels, Pixels::U8(_)) { 4 } else { 16 }
    }
}

/// What a released view keeps in place of its raster.
pub(super) struct Released {
    pub(super) source: Arc<dyn ImageSource>,
    pub(super) surface: Arc<Surface>,
    pub(super) mesh: Arc<GpuMesh>,
    /// Of the image's pixels: a source that gives other pixels is refused.
    pub(super) fingerprint: u64,
    pub(super) num_samples: usize,
    /// The layer-0 cells seen, ascending, and how many cells of each layer 0..=L are seen.
    pub(super) base_cells: Vec<u32>,
    pub(super) cells_at: Vec<usize>,
}

/// A view with its raster: the view itself when it keeps it, else made again for the caller.
pub enum Restored<'a> {
    Kept(&'a View),
    Made(Box<View>),
}

impl Deref for Restored<'_> {
    type Target = View;
    fn deref(&self) -> &View {
        match self {
            Restored::Kept(v) => v,
            Restored::Made(v) => v,
        }
    }
}

impl View {
    /// Whether the view keeps its id pixels and image ([`View::release`] drops them).
    pub fn keeps_raster(&self) -> bool {
        self.released.is_none()
    }

    /// Drops the id pixels (and the image, when `source` can give it back): what the view needs
    /// later comes from [`View::restored`], which rasterises `surface` (uploaded as `mesh`)
    /// again. Without a source the image itself is kept as one.
    pub fn release(&mut self, source: Option<Arc<dyn ImageSource>>, surface: Arc<Surface>, mesh: Arc<GpuMesh>) {
        if self.released.is_some() {
            return;
        }
        let layers = self.layers;
        let cells_at: Vec<usize> = (0..=layers).map(|k| self.cells_at(k)).collect();
        let fingerprint = fingerprint(&self.image);
        let image = std::mem::replace(&mut self.image, Image { width: 0, height: 0, pixels: Pixels::U8(Vec::new()) });
        let source = source.unwrap_or_else(|| Arc::new(image));
        self.released = Some(Box::new(Released {
            source,
            surface,
            mesh,
            fingerprint,
            num_samples: self.samples.len(),
            base_cells: self.base_cells(),
            cells_at,
        }));
        self.samples = Vec::new();
        self.hits = Vec::new();
    }

    /// The uploaded surface a released view is rasterised again with.
    pub fn released_mesh(&self) -> Option<Arc<GpuMesh>> {
        self.released.as_ref().map(|r| r.mesh.clone())
    }

    /// The view with its raster: itself, or for a released view its image from its source,
    /// rasterised again (its gain, trust map and generation carried over).
    pub fn restored(&self) -> Result<Restored<'_>> {
        let Some(r) = &self.released else { return Ok(Restored::Kept(self)) };
        let image = self.source_image()?.into_owned();
        let mut v = View::new(&r.surface, &r.mesh, self.camera, image, self.kind, self.supersample)?;
        if v.samples.len() != r.num_samples {
            return Err(Error::Gpu(format!(
                "{}: rasterised again it covers {} id pixels, not the {} it covered when added",
                r.source.name(),
                v.samples.len(),
                r.num_samples
            )));
        }
        v.generation = self.generation;
        v.gain = self.gain;
        // Its trust map, made again from the cells rejected (and what it distrusts, told back).
        v.trust = v.trust_map(self.rejected.as_ref())?;
        v.rejected = self.rejected.clone();
        let d = v.distrusted_of(&v.trust);
        v.set_distrusted(d);
        self.set_distrusted(d);
        Ok(Restored::Made(Box::new(v)))
    }

    /// The view's image: the one it keeps, or a released view's from its source.
    pub fn source_image(&self) -> Result<Cow<'_, Image>> {
        let Some(r) = &self.released else { return Ok(Cow::Borrowed(&self.image)) };
        let image = r.source.image()?;
        if (image.width, image.height) != self.camera.size() || fingerprint(&image) != r.fingerprint {
            return Err(Error::Value(format!(
                "{}: the image is not the one its view was made from ({}×{} pixels, {} expected, or other \
                 colours); was the file changed? Add the view again",
                r.source.name(),
                image.width,
                image.height,
                {
                    let (w, h) = self.camera.size();
                    format!("{w}×{h}")
                }
            )));
        }
        Ok(Cow::Owned(image))
    }

    /// A released view's new image (painting) becomes its source; a view that keeps its raster
    /// gets the image back.
    pub(super) fn replace_released_image(&mut self, image: Image) -> Option<Image> {
        let Some(r) = &mut self.released else { return Some(image) };
        r.fingerprint = fingerprint(&image);
        r.source = Arc::new(image);
        None
    }

    pub(super) fn released_summary(&self) -> Option<(usize, &[u32], &[usize])> {
        self.released.as_deref().map(|r| (r.num_samples, r.base_cells.as_slice(), r.cells_at.as_slice()))
    }

    /// What a released view's source holds in memory (an image kept as its own source).
    pub(super) fn released_bytes(&self) -> usize {
        match &self.released {
            Some(r) => r.source.bytes() + r.base_cells.len() * 4 + r.cells_at.len() * 8,
            None => 0,
        }
    }
}

/// A 64-bit fingerprint of an image's pixels (not cryptographic: it tells a changed photo from
/// its own), the same on any thread count.
pub fn fingerprint(image: &Image) -> u64 {
    fn mix(h: u64, x: u64) -> u64 {
        (h.rotate_left(23) ^ x).wrapping_mul(0x9e37_79b9_7f4a_7c15)
    }
    let bytes: &[u8] = match &image.pixels {
        Pixels::U8(p) => bytemuck::cast_slice(p),
        Pixels::F32(p) => bytemuck::cast_slice(p),
    };
    const CHUNK: usize = 1 << 20;
    let parts: Vec<u64> = bytes
        .par_chunks(CHUNK)
        .map(|c| {
            let mut h = 0xcbf2_9ce4_8422_2325u64;
            let mut words = c.chunks_exact(8);
            for w in &mut words {
                h = mix(h, u64::from_le_bytes(w.try_into().expect("8 bytes")));
            }
            for &b in words.remainder() {
                h = mix(h, b as u64);
            }
            h
        })
        .collect();
    parts.into_iter().fold(mix(image.width as u64, image.height as u64), mix)
}

/// Calls `f(i, view)` for each view in order, with its raster. Released views are restored one
/// at a time, the next one on a second thread while `f` uses this one: at most two restored
/// views are held.
pub fn for_each_restored(views: &[&View], mut f: impl FnMut(usize, &View) -> Result<()>) -> Result<()> {
    std::thread::scope(|scope| {
        let restore = |i: usize| {
            let v = views[i];
            scope.spawn(move || v.restored().map(|r| if let Restored::Made(m) = r { Some(m) } else { None }))
        };
        let released: Vec<usize> = (0..views.len()).filter(|&i| !views[i].keeps_raster()).collect();
        let mut next = released.first().map(|&i| restore(i));
        let mut r = 0;
        for (i, v) in views.iter().enumerate() {
            if v.keeps_raster() {
                f(i, v)?;
                continue;
            }
            let made = next.take().expect("restoring").join().map_err(|_| panic_error())??;
            r += 1;
            next = released.get(r).map(|&j| restore(j));
            f(i, made.as_deref().unwrap_or(v))?;
        }
        Ok(())
    })
}

/// `f(i, view)` for each view with its raster, in parallel over the views that keep theirs,
/// one at a time (as [`for_each_restored`]) over the released ones; results in view order.
pub fn map_restored<T: Send>(views: &[&View], f: impl Fn(usize, &View) -> Result<T> + Sync) -> Result<Vec<T>> {
    let mut out: Vec<Option<T>> = (0..views.len()).map(|_| None).collect();
    visit_restored(views, f, |i, t| {
        out[i] = Some(t);
        Ok(())
    })?;
    Ok(out.into_iter().map(|t| t.expect("every view mapped")).collect())
}

/// `sink(i, f(i, view))` for each view, as [`map_restored`] makes them, without holding them all:
/// the views that keep their rasters first, a few at a time in parallel, then the released ones
/// in order. What a calibration gathers from hundreds of photos goes straight into its bounded
/// store.
pub fn visit_restored<T: Send>(
    views: &[&View],
    f: impl Fn(usize, &View) -> Result<T> + Sync,
    mut sink: impl FnMut(usize, T) -> Result<()>,
) -> Result<()> {
    let kept: Vec<usize> = (0..views.len()).filter(|&i| views[i].keeps_raster()).collect();
    for chunk in kept.chunks(2 * rayon::current_num_threads().max(1)) {
        let made: Vec<(usize, T)> = chunk.par_iter().map(|&i| Ok((i, f(i, views[i])?))).collect::<Result<_>>()?;
        for (i, t) in made {
            sink(i, t)?;
        }
    }
    let released: Vec<&View> = views.iter().copied().filter(|v| !v.keeps_raster()).collect();
    let index: Vec<usize> = (0..views.len()).filter(|&i| !views[i].keeps_raster()).collect();
    for_each_restored(&released, |j, v| sink(index[j], f(index[j], v)?))
}

fn panic_error() -> Error {
    Error::Value("restoring a view's raster panicked".into())
}
