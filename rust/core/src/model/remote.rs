//! A build whose passes over the photos run in other processes (DESIGN.md §4, "A distributed
//! build"). The client's model holds its photos as summaries ([`crate::view::Summary`]); each
//! pass sends groups of them, with their cameras, gains and rejected cells, to workers
//! ([`Workers`], a Dask cluster bound in Python). A worker makes the views again from its
//! group's photos, which it reads itself, and answers ([`answer`]): the cells for the gains, the
//! observations for the outliers, or the group's independent sums and dependent lists. The
//! client makes of the answers what a local build makes of its own passes, so the model is the
//! same but for the order the sums are added in.

use super::parts::{Cached, Parts};
use super::{Extreme, Model, Release, read};
use crate::directions::fade::FadeCurve;
use crate::error::{Error, Result};
use crate::exposure::Overlaps;
use crate::files::persist::{Decoder, Encoder};
use crate::geometry::camera::Camera;
use crate::geometry::surface::Surface;
use crate::gpu::GpuMesh;
use crate::names::Named;
use crate::outliers;
use crate::pyramid::fill::{self, BaseWeights, DependentPart, StreamedSums};
use crate::pyramid::partial::Partial;
use crate::settings::Settings;
use crate::view::trust::Rejected;
use crate::view::{ImageSource, Summary, View, ViewKind};
use std::path::Path;
use std::sync::{Arc, RwLock};

/// A group's independent sums, coverage sums and each photo's dependent lists (if wanted).
type GroupSums = (Partial, Partial, Vec<Option<Vec<DependentPart>>>);
/// The photos' sums, added, and the dependent lists made, as the model caches them.
type RemoteSums = (Partial, Partial, Vec<(u64, Cached)>);

/// The shards' totals and each group's dependent lists, as messages.
pub type Answers = (Vec<Vec<u8>>, Vec<Vec<u8>>);

/// A pass over the photos that workers run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Each photo's well-exposed cells ([`crate::exposure::usable_cells`]).
    Exposure,
    /// Each photo's observations ([`outliers::observations`]).
    Outliers,
    /// The group's independent sums and its photos' dependent lists.
    Sums,
}

impl Named for Stage {
    const PARAMETER: &'static str = "stage";
    const NAMES: &'static [(&'static str, Stage)] =
        &[("exposure", Stage::Exposure), ("outliers", Stage::Outliers), ("sums", Stage::Sums)];
}

/// Where a build's passes run: `map` answers each request (one group of photos) with the worker's
/// [`answer`], in order, to a sink. `sums` answers [`Stage::Sums`] requests, each answered with `shards`
/// shards of sums and then the group's dependent lists, with each shard's sums over the groups
/// added (a tree of [`add_sums`] per shard, its shape fixed by the groups' order), and each
/// group's dependent lists.
pub trait Workers {
    /// Each request's answer to `sink`, in order, as it comes: the client holds one at a time.
    fn map(&mut self, stage: Stage, requests: Vec<Vec<u8>>, sink: &mut dyn FnMut(Vec<u8>) -> Result<()>) -> Result<()>;
    fn sums(&mut self, requests: Vec<Vec<u8>>, shards: usize) -> Result<Answers>;
}

/// Bytes of sums a shard holds at most (about): the tree's additions then hold a few of them, and
/// workers add the shards of a large pyramid in parallel.
const SHARD_BYTES: u64 = 64 << 20;
/// The most shards.
const MAX_SHARDS: u64 = 64;

/// The shards of a surface's sums: its cells at every layer, independent and coverage sums, 24
/// bytes each, in pieces of [`SHARD_BYTES`].
pub fn shards(surface: &Surface) -> usize {
    let cells: u64 = (0..=surface.layers()).map(|k| surface.num_cells(k)).sum();
    (cells * 48).div_ceil(SHARD_BYTES).clamp(1, MAX_SHARDS.min(surface.num_base_cells() as u64)) as usize
}

/// The first layer-0 cell of each of `n` shards.
fn shard_starts(surface: &Surface, n: usize) -> Vec<u32> {
    let base = surface.num_base_cells() as u64;
    (0..n as u64).map(|i| (i * base / n as u64) as u32).collect()
}

/// What error messages call a message that does not decode.
const MESSAGE: &str = "a message between a build's client and its workers";

fn encoded(body: impl FnOnce(&mut Encoder<'_>) -> std::io::Result<()>) -> Vec<u8> {
    let mut out = Vec::new();
    body(&mut Encoder::new(&mut out)).expect("writing to memory does not fail");
    out
}

fn decoded<T>(bytes: &[u8], body: impl FnOnce(&mut Decoder<'_>) -> Result<T>) -> Result<T> {
    let mut input = bytes;
    let path = Path::new(MESSAGE);
    let mut d = Decoder::new(&mut input, bytes.len() as u64, path);
    let out = body(&mut d)?;
    if d.remaining() != 0 {
        return Err(d.corrupt(format!("{} bytes left over", d.remaining())));
    }
    Ok(out)
}

/// The surface as workers get it (the `.vdt` file's mesh section: they build the same cells).
pub fn surface_bytes(surface: &Surface) -> Vec<u8> {
    encoded(|e| super::saved::write_mesh(e, surface))
}

/// [`surface_bytes`] back.
pub fn surface_from_bytes(bytes: &[u8]) -> Result<Surface> {
    decoded(bytes, super::saved::read_mesh)
}

/// One photo of a request: its index among the build's views, camera, kind, summary, gain,
/// rejected cells, and whether its dependent lists are wanted.
struct Photo {
    index: u32,
    camera: Camera,
    kind: ViewKind,
    summary: Summary,
    gain: [f32; 3],
    rejected: Option<Rejected>,
    parts: bool,
    /// Its colour in coverage images (a photo that feeds the independent pyramid).
    coverage: [f32; 3],
}

fn write_photo(e: &mut Encoder<'_>, p: &Photo) -> std::io::Result<()> {
    e.u32(p.index)?;
    e.slice(&p.camera.k().concat())?;
    e.slice(&p.camera.r().concat())?;
    e.slice(&p.camera.t().to_array())?;
    e.u32(p.camera.size().0)?;
    e.u32(p.camera.size().1)?;
    e.u8(ViewKind::NAMES.iter().position(|(_, k)| *k == p.kind).unwrap_or(0) as u8)?;
    p.summary.write(e)?;
    e.slice(&p.gain)?;
    e.u8(p.rejected.is_some() as u8)?;
    if let Some(r) = &p.rejected {
        e.u32(r.layer)?;
        e.vec(&r.keys)?;
        e.slice(&r.weights)?;
    }
    e.u8(p.parts as u8)?;
    e.slice(&p.coverage)
}

fn read_photo(d: &mut Decoder<'_>) -> Result<Photo> {
    let index = d.u32("photo index")?;
    let k: Vec<f64> = d.slice(9, "camera K")?;
    let r: Vec<f64> = d.slice(9, "camera R")?;
    let t: Vec<f64> = d.slice(3, "camera t")?;
    let size = (d.u32("camera width")?, d.u32("camera height")?);
    let m = |v: &[f64]| [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]];
    let camera = Camera::new(m(&k), m(&r), [t[0], t[1], t[2]], size).map_err(|e| d.corrupt(e))?;
    let kind = match ViewKind::NAMES.get(d.u8("photo kind")? as usize) {
        Some((_, k)) => *k,
        None => return Err(d.corrupt("a photo of an unknown kind")),
    };
    let summary = Summary::read(d)?;
    let g: Vec<f32> = d.slice(3, "photo gain")?;
    let rejected = match d.u8("photo rejected cells")? {
        0 => None,
        _ => {
            let layer = d.u32("rejected layer")?;
            let keys: Vec<u64> = d.vec("rejected keys")?;
            let weights: Vec<f32> = d.slice(keys.len(), "rejected weights")?;
            Some(Rejected { layer, keys, weights })
        }
    };
    let parts = d.u8("photo parts wanted")? != 0;
    let c: Vec<f32> = d.slice(3, "photo coverage colour")?;
    Ok(Photo { index, camera, kind, summary, gain: [g[0], g[1], g[2]], rejected, parts, coverage: [c[0], c[1], c[2]] })
}

fn write_parts(e: &mut Encoder<'_>, parts: &[DependentPart]) -> std::io::Result<()> {
    e.len(parts.len())?;
    for p in parts {
        e.u32(p.layer)?;
        e.f32(p.share)?;
        e.vec(&p.entries.iter().map(|x| x.0).collect::<Vec<u64>>())?;
        e.slice(&p.entries.iter().map(|x| x.1).collect::<Vec<[f32; 4]>>())?;
    }
    Ok(())
}

fn read_parts(d: &mut Decoder<'_>, surface: &Surface) -> Result<Vec<DependentPart>> {
    let n = d.len("dependent parts", 8)?;
    (0..n)
        .map(|_| {
            let layer = d.u32("dependent part layer")?;
            let share = d.f32("dependent part share")?;
            let keys: Vec<u64> = d.vec("dependent part keys")?;
            let values: Vec<[f32; 4]> = d.slice(keys.len(), "dependent part entries")?;
            if layer > surface.layers() || keys.iter().any(|&k| k >= surface.num_cells(layer)) {
                return Err(d.corrupt(format!("a dependent part of layer {layer} beyond the surface")));
            }
            Ok(DependentPart { layer, share, entries: keys.into_iter().zip(values).collect() })
        })
        .collect()
}

/// A request: the stage, its layer (of [`Stage::Sums`]: the shards), the settings and the
/// group's photos.
fn request(stage: Stage, k: u32, settings: &Settings, photos: &[Photo]) -> Vec<u8> {
    encoded(|e| {
        e.u8(Stage::NAMES.iter().position(|(_, s)| *s == stage).unwrap_or(0) as u8)?;
        e.u32(k)?;
        super::saved::write_settings(e, settings)?;
        e.len(photos.len())?;
        photos.iter().try_for_each(|p| write_photo(e, p))
    })
}

/// The worker's side: the answer to `request`, each of its photos' image coming from
/// `sources` (in the request's order). [`Stage::Sums`] answers with a message per shard of sums
/// and one of the dependent lists; the others with one.
pub fn answer(
    surface: &Arc<Surface>,
    mesh: &Arc<GpuMesh>,
    sources: Vec<Arc<dyn ImageSource>>,
    request: &[u8],
) -> Result<Vec<Vec<u8>>> {
    let (stage, k, settings, photos) = decoded(request, |d| {
        let stage = match Stage::NAMES.get(d.u8("stage")? as usize) {
            Some((_, s)) => *s,
            None => return Err(d.corrupt("an unknown stage")),
        };
        let k = d.u32("layer")?;
        let settings = super::saved::read_settings(d)?;
        let n = d.len("photos", 1)?;
        let photos: Vec<Photo> = (0..n).map(|_| read_photo(d)).collect::<Result<_>>()?;
        Ok((stage, k, settings, photos))
    })?;
    if sources.len() != photos.len() {
        return Err(Error::Value(format!("a request of {} photos came with {} sources", photos.len(), sources.len())));
    }
    let shards = (k as usize).clamp(1, surface.num_base_cells().max(1));
    if stage != Stage::Sums && k > surface.layers() {
        return Err(Error::Value(format!("a request for layer {k} of a surface of {} layers", surface.layers())));
    }
    let mut views = Vec::with_capacity(photos.len());
    for (p, source) in photos.iter().zip(sources) {
        let mut v = View::from_summary(
            p.summary.clone(),
            p.camera,
            p.kind,
            settings.supersample,
            source,
            surface.clone(),
            mesh.clone(),
        )?;
        v.set_gain(p.gain)?;
        v.set_rejected(p.rejected.clone(), None)?;
        views.push(v);
    }
    let refs: Vec<&View> = views.iter().collect();
    Ok(match stage {
        Stage::Exposure => {
            let cells = crate::view::map_restored(&refs, |_, v| crate::exposure::usable_cells(v, k))?;
            vec![encoded(|e| {
                cells.iter().try_for_each(|c| {
                    e.vec(&c.iter().map(|x| x.0).collect::<Vec<u64>>())?;
                    e.slice(&c.iter().flat_map(|x| x.1).collect::<Vec<f64>>())
                })
            })]
        }
        Stage::Outliers => {
            let obs = crate::view::map_restored(&refs, |j, v| outliers::observations(surface, v, photos[j].index, k))?;
            vec![encoded(|e| obs.iter().try_for_each(|o| outliers::write_observations(e, o)))]
        }
        Stage::Sums => {
            let wants: Vec<bool> = photos.iter().map(|p| p.parts).collect();
            let paint: Vec<[f32; 3]> = photos.iter().map(|p| p.coverage).collect();
            let (sums, coverage, parts) = group_sums(surface.clone(), settings, views, &wants, &paint)?;
            let starts = shard_starts(surface, shards);
            let mut out: Vec<Vec<u8>> = sums
                .split(&starts)
                .into_iter()
                .zip(coverage.split(&starts))
                .map(|(s, c)| {
                    encoded(|e| {
                        s.write(e)?;
                        c.write(e)
                    })
                })
                .collect();
            out.push(encoded(|e| {
                parts.iter().try_for_each(|p| {
                    e.u8(p.is_some() as u8)?;
                    p.as_deref().map_or(Ok(()), |p| write_parts(e, p))
                })
            }));
            out
        }
    })
}

/// A group's independent sums, its coverage sums (each photo in its colour `paint`, as
/// [`Model::coverage`] makes them) and, where `wants`, its photos' dependent lists: what the
/// local build's streamed pass and a save make of them, in a model of the group alone with the
/// same settings, one raster per photo.
fn group_sums(
    surface: Arc<Surface>,
    settings: Settings,
    views: Vec<View>,
    wants: &[bool],
    paint: &[[f32; 3]],
) -> Result<GroupSums> {
    let mut m = Model::new(surface.clone(), settings)?;
    for v in views {
        let mesh = v.released_mesh().ok_or_else(|| Error::Value("a worker's view keeps its raster".into()))?;
        let release = Release { source: None, mesh, keep_raster: false };
        m.add_view(Arc::new(RwLock::new(v)), Extreme::None, FadeCurve::Smoothstep, Some(release))?;
    }
    let guards: Vec<_> = m.views.iter().map(|mv| read(&mv.view)).collect::<Result<_>>()?;
    let all: Vec<&View> = guards.iter().map(|g| &**g).collect();
    let members: Vec<usize> = (0..all.len()).filter(|&i| m.views[i].streams(all[i])).collect();
    let views: Vec<&View> = members.iter().map(|&i| all[i]).collect();
    let (layers, num_base) = (surface.layers(), surface.num_base_cells());
    let mut sums = StreamedSums::new(&views, layers, num_base);
    let mut coverage = StreamedSums::new(&views, layers, num_base);
    let (lod, coverage_lod) = (m.lod(), super::render::coverage_lod());
    let mut parts: Vec<Option<Vec<DependentPart>>> = vec![None; all.len()];
    crate::view::for_each_restored(&views, |j, v| {
        let i = members[j];
        if wants[i] && v.kind().dependent() {
            parts[i] = m.parts_of(v, true)?.dependent().map(<[DependentPart]>::to_vec);
        }
        let base = BaseWeights::new(&surface, v, m.settings.weighting);
        sums.add(v, &fill::independent_shares(v, lod), &base, None)?;
        coverage.add(v, &fill::independent_shares(v, coverage_lod), &base, Some(paint[i]))
    })?;
    // Dependent-only photos are not summed: restored for their lists alone.
    let others: Vec<usize> = (0..all.len()).filter(|&i| wants[i] && !members.contains(&i)).collect();
    let some: Vec<&View> = others.iter().map(|&i| all[i]).collect();
    let made = crate::view::map_restored(&some, |_, v| m.parts_of(v, true))?;
    for (i, p) in others.into_iter().zip(made) {
        parts[i] = p.dependent().map(<[DependentPart]>::to_vec);
    }
    Ok((sums.finish(), coverage.finish(), parts))
}

/// The sums of two answers to [`Stage::Sums`] (for a tree of them): independent and coverage.
pub fn add_sums(surface: &Surface, a: &[u8], b: &[u8]) -> Result<Vec<u8>> {
    let read = |d: &mut Decoder<'_>| Ok((Partial::read(d, surface)?, Partial::read(d, surface)?));
    let (a, b) = (decoded(a, read)?, decoded(b, read)?);
    let (s, c) = (Partial::add(&a.0, &b.0), Partial::add(&a.1, &b.1));
    Ok(encoded(|e| {
        s.write(e)?;
        c.write(e)
    }))
}

/// The client's side, for [`Model::build`].
impl Model {
    /// Refuses a build on workers of views other than released photos.
    pub(super) fn check_remote(&self) -> Result<()> {
        for (i, mv) in self.views.iter().enumerate() {
            if !mv.photo || read(&mv.view)?.keeps_raster() {
                return Err(Error::Value(format!(
                    "view {i} is not a photo added without its raster (add_records, keep_raster=False): \
                     a build on workers reads every photo from its file"
                )));
            }
        }
        Ok(())
    }

    /// The views in groups of `per_task`, as requests of `stage` (`parts`: which views' dependent
    /// lists are wanted).
    fn requests(&self, stage: Stage, k: u32, per_task: usize, parts: &[bool]) -> Result<Vec<Vec<u8>>> {
        let mut photos = Vec::with_capacity(self.views.len());
        let mut independent = 0;
        for (i, mv) in self.views.iter().enumerate() {
            let v = read(&mv.view)?;
            // As [`Model::coverage_colors`] numbers them.
            let coverage = super::render::coverage_color(independent);
            independent += v.kind().independent() as usize;
            photos.push(Photo {
                index: i as u32,
                camera: *v.camera(),
                kind: v.kind(),
                summary: v.summary(),
                gain: v.gain(),
                rejected: v.rejected().cloned(),
                parts: parts.get(i).copied().unwrap_or(false),
                coverage,
            });
        }
        Ok(photos.chunks(per_task.max(1)).map(|g| request(stage, k, &self.settings, g)).collect())
    }

    /// Every photo's usable cells at layer `k`, from the workers.
    pub(super) fn remote_cells(&self, w: &mut dyn Workers, k: u32, per_task: usize) -> Result<Overlaps> {
        let mut out = Overlaps::new(self.views.len());
        self.each_answer(w, Stage::Exposure, k, per_task, |d, photo| {
            let keys: Vec<u64> = d.vec("cell keys")?;
            let ln: Vec<f64> = d.slice(keys.len() * 3, "cell colours")?;
            out.add(photo, keys.into_iter().zip(ln.chunks(3).map(|c| [c[0], c[1], c[2]])).collect());
            Ok(())
        })?;
        Ok(out)
    }

    /// Every photo's observations at layer `k`, from the workers, into `bands`.
    pub(super) fn remote_observations(
        &self,
        w: &mut dyn Workers,
        k: u32,
        per_task: usize,
        bands: &mut outliers::Bands,
    ) -> Result<()> {
        let views = self.views.len();
        self.each_answer(w, Stage::Outliers, k, per_task, |d, _| bands.add(outliers::read_observations(d, views)?))
    }

    /// Each photo's part of the workers' answers to a calibration `stage` at layer `k`, in order,
    /// to `take(answer, photo)`, as the answers come.
    fn each_answer(
        &self,
        w: &mut dyn Workers,
        stage: Stage,
        k: u32,
        per_task: usize,
        mut take: impl FnMut(&mut Decoder<'_>, usize) -> Result<()>,
    ) -> Result<()> {
        let mut groups = self.views.chunks(per_task.max(1));
        let mut n = 0;
        w.map(stage, self.requests(stage, k, per_task, &[])?, &mut |a| {
            let g = groups.next().ok_or_else(|| self.answered(n + 1))?;
            decoded(&a, |d| {
                for _ in g {
                    take(d, n)?;
                    n += 1;
                }
                Ok(())
            })
        })?;
        self.check_answers(n)
    }

    /// The photos' independent and coverage sums, added, and the dependent lists of those at
    /// `parts` (made with their cached generation), from the workers.
    pub(super) fn remote_sums(&self, w: &mut dyn Workers, per_task: usize, parts: &[bool]) -> Result<RemoteSums> {
        let n = shards(&self.surface);
        let (totals, lists) = w.sums(self.requests(Stage::Sums, n as u32, per_task, parts)?, n)?;
        if totals.len() != n {
            return Err(Error::Value(format!("the workers answered {} shards of sums, not {n}", totals.len())));
        }
        let (mut sums, mut coverage) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for t in &totals {
            let (s, c) = decoded(t, |d| Ok((Partial::read(d, &self.surface)?, Partial::read(d, &self.surface)?)))?;
            sums.push(s);
            coverage.push(c);
        }
        drop(totals);
        let (sums, coverage) = (Partial::join(sums), Partial::join(coverage));
        let mut made = Vec::new();
        let mut i = 0;
        for (a, g) in lists.iter().zip(self.views.chunks(per_task.max(1))) {
            decoded(a, |d| {
                for mv in g {
                    if d.u8("parts made")? != 0 {
                        let p = read_parts(d, &self.surface)?;
                        let v = read(&mv.view)?;
                        let parts = match v.kind() {
                            ViewKind::Dependent => Parts::Dependent(p),
                            _ => Parts::Streamed(None, p),
                        };
                        made.push((mv.id, Cached { generation: v.generation(), parts }));
                    }
                    i += 1;
                }
                Ok(())
            })?;
        }
        self.check_answers(i)?;
        Ok((sums, coverage, made))
    }

    fn check_answers(&self, n: usize) -> Result<()> {
        match n == self.views.len() {
            true => Ok(()),
            false => Err(self.answered(n)),
        }
    }

    fn answered(&self, n: usize) -> Error {
        Error::Value(format!("the workers answered for {n} photos of {}", self.views.len()))
    }
}

/// A view's summary as a worker sends it to the client.
pub fn summary_bytes(v: &View) -> Vec<u8> {
    encoded(|e| v.summary().write(e))
}

/// [`summary_bytes`] back.
pub fn summary_from_bytes(bytes: &[u8]) -> Result<Summary> {
    decoded(bytes, Summary::read)
}
