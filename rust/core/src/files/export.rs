//! Export of a textured surface: OBJ + MTL + PNG atlas, binary glTF (GLB).
//!
//! Pure functions on a [`TexturedMesh`] and an [`AtlasImage`]; every file goes through
//! [`write_atomically`], so a failed export leaves no half-written file.

use crate::error::{Error, Result};
use crate::files::image::to_rgba8;
use crate::files::safe_write::write_atomically;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::cell::Cell;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A mesh ready to export: `quads` index `positions`/`normals`/`uvs` (one entry per quad corner,
/// corners P00, P10, P11, P01); each quad is written as the two triangles (0, 1, 2) and (0, 2, 3)
/// — that split is the surface's own parameterisation, so it is kept exactly. `uvs` are atlas
/// coordinates in [0, 1] with origin at the TOP-left of the atlas image (row 0 = first row of
/// `rgba`).
#[derive(Clone, Debug, Default)]
pub struct TexturedMesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub quads: Vec<[u32; 4]>,
}

/// The texture atlas: float RGBA (colours in [0, 1]), row-major, top row first. It is stored as
/// 8-bit RGBA PNG; alpha is kept (texels no quad uses have alpha 0).
#[derive(Clone, Copy, Debug)]
pub struct AtlasImage<'a> {
    pub width: u32,
    pub height: u32,
    pub rgba: &'a [[f32; 4]],
}

/// The two triangles of a quad, in the surface's own split.
fn triangles(q: &[u32; 4]) -> [[u32; 3]; 2] {
    [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
}

fn check_mesh(mesh: &TexturedMesh) -> Result<()> {
    let n = mesh.positions.len();
    if n == 0 || mesh.quads.is_empty() {
        return Err(Error::Value(format!(
            "the mesh is empty: {n} positions and {} quads, expected at least one of each",
            mesh.quads.len()
        )));
    }
    if n > u32::MAX as usize {
        return Err(Error::Value(format!("positions has {n} entries, expected at most {}", u32::MAX)));
    }
    for (name, len) in [("normals", mesh.normals.len()), ("uvs", mesh.uvs.len())] {
        if len != n {
            return Err(Error::Value(format!("{name} has {len} entries, expected {n} (one per position)")));
        }
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::Value(format!("positions[{i}] = {} is not finite", mesh.positions[i])));
    }
    if let Some(i) = mesh.normals.iter().position(|p| !p.is_finite()) {
        return Err(Error::Value(format!("normals[{i}] = {} is not finite", mesh.normals[i])));
    }
    if let Some(i) = mesh.uvs.iter().position(|p| !p.is_finite()) {
        return Err(Error::Value(format!("uvs[{i}] = {} is not finite", mesh.uvs[i])));
    }
    if let Some(i) = mesh.quads.par_iter().position_first(|q| q.iter().any(|&v| v as usize >= n)) {
        return Err(Error::Value(format!(
            "quads[{i}] = {:?} has an index out of range, expected indices below {n} (the number of positions)",
            mesh.quads[i]
        )));
    }
    Ok(())
}

fn check_atlas(atlas: &AtlasImage) -> Result<()> {
    let (w, h) = (atlas.width, atlas.height);
    if w == 0 || h == 0 {
        return Err(Error::Value(format!("the atlas is {w}×{h}, expected a positive width and height")));
    }
    let expected = w as usize * h as usize;
    if atlas.rgba.len() != expected {
        return Err(Error::Value(format!(
            "atlas rgba has {} pixels, expected {expected} for a {w}×{h} atlas",
            atlas.rgba.len()
        )));
    }
    Ok(())
}

/// The name of the exported files: no path separators, no whitespace (OBJ and MTL statements
/// end at a space).
fn check_name(name: &str) -> Result<()> {
    if name.is_empty()
        || name == "."
        || name == ".."
        || name.chars().any(|c| c == '/' || c == '\\' || c.is_whitespace() || c.is_control())
    {
        return Err(Error::Value(format!(
            "export name {name:?} is not usable, expected a non-empty file stem without slashes or whitespace"
        )));
    }
    Ok(())
}

/// The atlas as an 8-bit RGBA PNG, in memory.
fn encode_png(atlas: &AtlasImage) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&to_rgba8(atlas.rgba), atlas.width, atlas.height, image::ExtendedColorType::Rgba8)
        .map_err(|e| Error::Format(format!("could not encode the atlas as PNG ({e})")))?;
    Ok(png)
}

/// Writes `{name}.obj`, `{name}.mtl` and `{name}.png` into `folder` (created if missing) and
/// returns their paths in that order.
///
/// Positions, normals and texture coordinates are written with 6 decimals; texture coordinates
/// are flipped to OBJ's bottom-left origin (`vt u 1−v`). Each quad becomes the faces (0, 1, 2)
/// and (0, 2, 3). The three files are all encoded before any is renamed into place; if one
/// fails, those already renamed are removed, so no partial set is left behind.
pub fn write_obj(folder: &Path, name: &str, mesh: &TexturedMesh, atlas: &AtlasImage) -> Result<Vec<PathBuf>> {
    check_name(name)?;
    check_mesh(mesh)?;
    check_atlas(atlas)?;
    // The folders this creates, removed again if the export fails (a full disk left an empty
    // folder behind).
    let created =
        folder.ancestors().take_while(|a| !a.as_os_str().is_empty() && !a.exists()).last().map(Path::to_path_buf);
    std::fs::create_dir_all(folder).map_err(Error::io(folder))?;
    let out = write_obj_set(folder, name, mesh, atlas);
    if let (Err(_), Some(top)) = (&out, created) {
        for dir in folder.ancestors() {
            // Stops at the first folder that is not empty (or not ours).
            if std::fs::remove_dir(dir).is_err() || dir == top {
                break;
            }
        }
    }
    out
}

/// [`write_obj`]'s files, into an existing `folder`.
fn write_obj_set(folder: &Path, name: &str, mesh: &TexturedMesh, atlas: &AtlasImage) -> Result<Vec<PathBuf>> {
    let obj = folder.join(format!("{name}.obj"));
    let mtl = folder.join(format!("{name}.mtl"));
    let png = folder.join(format!("{name}.png"));
    let png_bytes = encode_png(atlas)?;
    let mtl_text = format!(
        "# vdtex {}\nnewmtl {name}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {name}.png\n",
        env!("CARGO_PKG_VERSION")
    );
    // Nested so that all three are written before the first rename (PNG, then MTL, then OBJ).
    let (png_done, mtl_done) = (Cell::new(false), Cell::new(false));
    let out = write_atomically(&obj, |obj_file| {
        write_obj_file(obj_file, &obj, name, mesh)?;
        write_atomically(&mtl, |mtl_file| {
            mtl_file.write_all(mtl_text.as_bytes()).map_err(Error::io(&mtl))?;
            write_atomically(&png, |png_file| png_file.write_all(&png_bytes).map_err(Error::io(&png)))?;
            png_done.set(true);
            Ok(())
        })?;
        mtl_done.set(true);
        Ok(())
    });
    if out.is_err() {
        for (done, path) in [(png_done, &png), (mtl_done, &mtl)] {
            if done.get() {
                let _ = std::fs::remove_file(path);
            }
        }
    }
    out.map(|()| vec![obj, mtl, png])
}

fn write_obj_file(file: &mut std::fs::File, obj: &Path, name: &str, mesh: &TexturedMesh) -> Result<()> {
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let write = |w: &mut std::io::BufWriter<&mut std::fs::File>| -> std::io::Result<()> {
        writeln!(w, "# vdtex {}", env!("CARGO_PKG_VERSION"))?;
        writeln!(w, "# {} vertices, {} triangles", mesh.positions.len(), 2 * mesh.quads.len())?;
        writeln!(w, "mtllib {name}.mtl")?;
        write_lines(w, &mesh.positions, |b, p| {
            b.extend_from_slice(b"v ");
            push_vec(b, &p.to_array());
        })?;
        write_lines(w, &mesh.uvs, |b, t| {
            b.extend_from_slice(b"vt ");
            push_vec(b, &[t.x, 1.0 - t.y]);
        })?;
        write_lines(w, &mesh.normals, |b, n| {
            b.extend_from_slice(b"vn ");
            push_vec(b, &n.to_array());
        })?;
        writeln!(w, "usemtl {name}")?;
        write_lines(w, &mesh.quads, |b, q| {
            for t in triangles(q) {
                b.push(b'f');
                for v in t {
                    // OBJ indices are 1-based; position, texture and normal share the index.
                    let v = u64::from(v) + 1;
                    b.push(b' ');
                    push_u64(b, v);
                    b.push(b'/');
                    push_u64(b, v);
                    b.push(b'/');
                    push_u64(b, v);
                }
                b.push(b'\n');
            }
        })?;
        w.flush()
    };
    write(&mut w).map_err(Error::io(obj))
}

/// Formats `items` in parallel, a batch at a time (bounded memory), and writes them in order.
fn write_lines<T: Sync>(
    w: &mut impl Write,
    items: &[T],
    line: impl Fn(&mut Vec<u8>, &T) + Sync,
) -> std::io::Result<()> {
    const BATCH: usize = 1 << 18;
    const CHUNK: usize = 1 << 13;
    for batch in items.chunks(BATCH) {
        let parts: Vec<Vec<u8>> = batch
            .par_chunks(CHUNK)
            .map(|c| {
                let mut b = Vec::with_capacity(c.len() * 40);
                for t in c {
                    line(&mut b, t);
                }
                b
            })
            .collect();
        for p in &parts {
            w.write_all(p)?;
        }
    }
    Ok(())
}

/// `x y z\n` with 6 decimals each.
fn push_vec(b: &mut Vec<u8>, xs: &[f32]) {
    for (i, &x) in xs.iter().enumerate() {
        if i > 0 {
            b.push(b' ');
        }
        push_f6(b, x);
    }
    b.push(b'\n');
}

/// Appends `x` as `format!("{x:.6}")` would, without the formatting machinery: an f32 times 10^6
/// is exact in f64 (24 + 14 mantissa bits), so rounding it half-to-even gives the same digits.
fn push_f6(b: &mut Vec<u8>, x: f32) {
    let s = f64::from(x) * 1e6;
    if !s.is_finite() || s.abs() >= 1e18 {
        // Huge or non-finite (never written by `write_obj`, which rejects non-finite input).
        let _ = write!(b, "{x:.6}");
        return;
    }
    let s = s.round_ties_even();
    if s.is_sign_negative() {
        b.push(b'-');
    }
    let m = s.abs() as u64;
    push_u64(b, m / 1_000_000);
    b.push(b'.');
    let mut frac = m % 1_000_000;
    let mut digits = [b'0'; 6];
    for d in digits.iter_mut().rev() {
        *d = b'0' + (frac % 10) as u8;
        frac /= 10;
    }
    b.extend_from_slice(&digits);
}

fn push_u64(b: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    b.extend_from_slice(&digits[i..]);
}

const GLB_MAGIC: u32 = 0x4654_6C67; // "glTF"
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"

/// Writes a binary glTF 2.0 file: one mesh with POSITION, NORMAL, TEXCOORD_0 and u32 triangle
/// indices (each quad as (0, 1, 2), (0, 2, 3)), one material whose base colour is the atlas
/// (embedded as PNG, linear filtering, clamp-to-edge), metallic 0 and roughness 1.
///
/// glTF's texture origin is the top-left, like the atlas, so texture coordinates are written as
/// they are. Normals are normalised, as glTF requires unit normals (a zero normal becomes +Z).
pub fn write_glb(path: &Path, mesh: &TexturedMesh, atlas: &AtlasImage) -> Result<()> {
    check_mesh(mesh)?;
    check_atlas(atlas)?;
    let png = encode_png(atlas)?;
    let layout = GlbLayout::new(mesh, png.len());
    let json = layout.json(mesh);
    let total = 12 + 8 + json.len() + 8 + layout.bin_len;
    let Ok(total) = u32::try_from(total) else {
        return Err(Error::Value(format!(
            "the mesh and atlas make a GLB of {total} bytes, expected at most {} (the format's 4 GiB limit)",
            u32::MAX
        )));
    };
    write_atomically(path, |file| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        let mut write = || -> std::io::Result<()> {
            for word in [GLB_MAGIC, 2, total, json.len() as u32, CHUNK_JSON] {
                w.write_all(&word.to_le_bytes())?;
            }
            w.write_all(&json)?;
            for word in [layout.bin_len as u32, CHUNK_BIN] {
                w.write_all(&word.to_le_bytes())?;
            }
            write_bin(&mut w, mesh, &png, layout.bin_len)?;
            w.flush()
        };
        write().map_err(Error::io(path))
    })
}

fn pad4(len: usize) -> usize {
    len.div_ceil(4) * 4
}

/// The BIN chunk: positions, normals, uvs, indices, PNG, then zeros to a multiple of 4 bytes. All
/// sections but the PNG are multiples of 4 bytes, so every bufferView starts 4-aligned.
struct GlbLayout {
    views: [usize; 5],
    offsets: [usize; 5],
    bin_len: usize,
}

impl GlbLayout {
    fn new(mesh: &TexturedMesh, png_len: usize) -> Self {
        let n = mesh.positions.len();
        let views = [12 * n, 12 * n, 8 * n, 4 * 6 * mesh.quads.len(), png_len];
        let mut offsets = [0usize; 5];
        for i in 1..5 {
            offsets[i] = offsets[i - 1] + views[i - 1];
        }
        GlbLayout { views, offsets, bin_len: pad4(offsets[4] + png_len) }
    }

    /// The JSON chunk, padded with spaces to a multiple of 4 bytes.
    fn json(&self, mesh: &TexturedMesh) -> Vec<u8> {
        let (lo, hi) = mesh
            .positions
            .par_iter()
            .fold(|| (Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)))
            .reduce(|| (Vec3::INFINITY, Vec3::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)));
        // f32's Display is the shortest decimal that reads back as the same f32, as the spec's
        // exact min/max need; positions are finite (checked), so these are valid JSON numbers.
        let v3 = |v: Vec3| format!("[{},{},{}]", v.x, v.y, v.z);
        let (o, l) = (self.offsets, self.views);
        let json = format!(
            concat!(
                r#"{{"asset":{{"version":"2.0","generator":"vdtex {version}"}},"#,
                r#""scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"#,
                r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"TEXCOORD_0":2}},"#,
                r#""indices":3,"material":0,"mode":4}}]}}],"#,
                r#""materials":[{{"name":"vdtex","pbrMetallicRoughness":{{"baseColorTexture":{{"index":0}},"#,
                r#""metallicFactor":0,"roughnessFactor":1}}}}],"#,
                r#""textures":[{{"sampler":0,"source":0}}],"#,
                r#""images":[{{"bufferView":4,"mimeType":"image/png"}}],"#,
                r#""samplers":[{{"magFilter":9729,"minFilter":9729,"wrapS":33071,"wrapT":33071}}],"#,
                r#""accessors":["#,
                r#"{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":{lo},"max":{hi}}},"#,
                r#"{{"bufferView":1,"componentType":5126,"count":{n},"type":"VEC3"}},"#,
                r#"{{"bufferView":2,"componentType":5126,"count":{n},"type":"VEC2"}},"#,
                r#"{{"bufferView":3,"componentType":5125,"count":{ni},"type":"SCALAR"}}],"#,
                r#""bufferViews":["#,
                r#"{{"buffer":0,"byteOffset":{o0},"byteLength":{l0},"target":34962}},"#,
                r#"{{"buffer":0,"byteOffset":{o1},"byteLength":{l1},"target":34962}},"#,
                r#"{{"buffer":0,"byteOffset":{o2},"byteLength":{l2},"target":34962}},"#,
                r#"{{"buffer":0,"byteOffset":{o3},"byteLength":{l3},"target":34963}},"#,
                r#"{{"buffer":0,"byteOffset":{o4},"byteLength":{l4}}}],"#,
                r#""buffers":[{{"byteLength":{bin_len}}}]}}"#
            ),
            version = env!("CARGO_PKG_VERSION"),
            n = mesh.positions.len(),
            ni = 6 * mesh.quads.len(),
            lo = v3(lo),
            hi = v3(hi),
            o0 = o[0],
            o1 = o[1],
            o2 = o[2],
            o3 = o[3],
            o4 = o[4],
            l0 = l[0],
            l1 = l[1],
            l2 = l[2],
            l3 = l[3],
            l4 = l[4],
            bin_len = self.bin_len,
        );
        let mut json = json.into_bytes();
        json.resize(pad4(json.len()), b' ');
        json
    }
}

/// Streams the BIN chunk's content (little-endian), a block of elements at a time.
fn write_bin(w: &mut impl Write, mesh: &TexturedMesh, png: &[u8], bin_len: usize) -> std::io::Result<()> {
    const BLOCK: usize = 1 << 16;
    let mut buf: Vec<u8> = Vec::with_capacity(BLOCK * 24);
    let mut put = |w: &mut dyn Write, floats: &mut dyn Iterator<Item = u32>| -> std::io::Result<()> {
        buf.clear();
        buf.extend(floats.flat_map(u32::to_le_bytes));
        w.write_all(&buf)
    };
    for c in mesh.positions.chunks(BLOCK) {
        put(w, &mut c.iter().flat_map(|p| p.to_array()).map(f32::to_bits))?;
    }
    for c in mesh.normals.chunks(BLOCK) {
        put(w, &mut c.iter().flat_map(|n| n.normalize_or(Vec3::Z).to_array()).map(f32::to_bits))?;
    }
    for c in mesh.uvs.chunks(BLOCK) {
        put(w, &mut c.iter().flat_map(|t| t.to_array()).map(f32::to_bits))?;
    }
    for c in mesh.quads.chunks(BLOCK) {
        put(w, &mut c.iter().flat_map(triangles).flatten())?;
    }
    w.write_all(png)?;
    let written = 32 * mesh.positions.len() + 24 * mesh.quads.len() + png.len();
    w.write_all(&[0u8; 3][..bin_len - written])
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{vec2, vec3};

    /// A fresh, empty folder for one test.
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vdtex-export-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn listing(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    /// Two quads side by side, 4 corners each, each quad on its own half of a 4×2 atlas.
    fn two_quads() -> TexturedMesh {
        let mut m = TexturedMesh::default();
        for q in 0..2u32 {
            let x0 = q as f32;
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                m.positions.push(vec3(x0 + dx, dy, [0.0, -0.25][q as usize]));
                m.normals.push(vec3(0.0, 0.0, 2.0)); // not unit: GLB normalises, OBJ keeps
                m.uvs.push(vec2(0.5 * (x0 + dx) / 2.0 + 0.125, 0.25 + 0.5 * dy));
            }
            m.quads.push([4 * q, 4 * q + 1, 4 * q + 2, 4 * q + 3]);
        }
        m
    }

    fn atlas_pixels() -> Vec<[f32; 4]> {
        (0..8).map(|i| [i as f32 / 7.0, 1.0 - i as f32 / 7.0, 0.5, if i == 5 { 0.0 } else { 1.0 }]).collect()
    }

    fn parse3(s: &str) -> Vec<f32> {
        s.split(' ').map(|t| t.parse().unwrap()).collect()
    }

    #[test]
    fn obj_mtl_png_round_trip() {
        let dir = scratch("obj").join("sub/folder");
        let mesh = two_quads();
        let px = atlas_pixels();
        let atlas = AtlasImage { width: 4, height: 2, rgba: &px };
        let paths = write_obj(&dir, "tex", &mesh, &atlas).unwrap();
        assert_eq!(paths, [dir.join("tex.obj"), dir.join("tex.mtl"), dir.join("tex.png")]);
        assert_eq!(listing(&dir), ["tex.mtl", "tex.obj", "tex.png"]);

        let obj = std::fs::read_to_string(&paths[0]).unwrap();
        let lines: Vec<&str> = obj.lines().collect();
        let with = |p: &str| lines.iter().filter_map(|l| l.strip_prefix(p)).collect::<Vec<_>>();
        assert_eq!(with("mtllib "), ["tex.mtl"]);
        assert_eq!(with("usemtl "), ["tex"]);
        let (v, vt, vn, f) = (with("v "), with("vt "), with("vn "), with("f "));
        assert_eq!((v.len(), vt.len(), vn.len(), f.len()), (8, 8, 8, 4));
        assert_eq!(v[6], "2.000000 1.000000 -0.250000");
        for i in 0..8 {
            assert_eq!(parse3(v[i]), mesh.positions[i].to_array());
            assert_eq!(parse3(vn[i]), mesh.normals[i].to_array());
            // OBJ's texture origin is the bottom-left: v is flipped.
            let t = parse3(vt[i]);
            assert_eq!(t, [mesh.uvs[i].x, 1.0 - mesh.uvs[i].y], "vt {i}");
        }
        assert_eq!(vt[2], "0.375000 0.250000");
        assert_eq!(f, ["1/1/1 2/2/2 3/3/3", "1/1/1 3/3/3 4/4/4", "5/5/5 6/6/6 7/7/7", "5/5/5 7/7/7 8/8/8"]);
        // Every v/vt/vn precedes the faces that use them.
        let first_f = lines.iter().position(|l| l.starts_with("f ")).unwrap();
        assert!(lines[first_f..].iter().all(|l| l.starts_with("f ")));

        let mtl = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(mtl.lines().any(|l| l == "newmtl tex"));
        assert!(mtl.lines().any(|l| l == "Kd 1 1 1"));
        assert!(mtl.lines().any(|l| l == "map_Kd tex.png"));

        let png = image::open(&paths[2]).unwrap();
        assert!(matches!(png, image::DynamicImage::ImageRgba8(_)));
        assert_eq!(png.into_rgba8().into_raw(), to_rgba8(&px));
        assert_eq!(to_rgba8(&px)[5 * 4 + 3], 0, "unused texels keep alpha 0");

        // Writing again replaces the set.
        write_obj(&dir, "tex", &mesh, &atlas).unwrap();
        assert_eq!(listing(&dir), ["tex.mtl", "tex.obj", "tex.png"]);
        std::fs::remove_dir_all(scratch("obj")).unwrap();
    }

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
    }

    /// The numbers following each `"key":` in `json`, in order.
    fn numbers_after(json: &str, key: &str) -> Vec<usize> {
        let pat = format!("\"{key}\":");
        json.match_indices(&pat)
            .map(|(i, _)| {
                let rest = &json[i + pat.len()..];
                rest[..rest.find(|c: char| !c.is_ascii_digit()).unwrap()].parse().unwrap()
            })
            .collect()
    }

    #[test]
    fn glb_layout_and_content() {
        let dir = scratch("glb");
        let mesh = two_quads();
        let px = atlas_pixels();
        let path = dir.join("m.glb");
        write_glb(&path, &mesh, &AtlasImage { width: 4, height: 2, rgba: &px }).unwrap();
        assert_eq!(listing(&dir), ["m.glb"]);
        let b = std::fs::read(&path).unwrap();

        assert_eq!(&b[0..4], b"glTF");
        assert_eq!(u32_at(&b, 4), 2);
        assert_eq!(u32_at(&b, 8) as usize, b.len());
        let json_len = u32_at(&b, 12) as usize;
        assert_eq!(&b[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json = std::str::from_utf8(&b[20..20 + json_len]).unwrap();
        assert!(json.starts_with('{') && json.trim_end().ends_with('}'));
        let bin_at = 20 + json_len;
        let bin_len = u32_at(&b, bin_at) as usize;
        assert_eq!(&b[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(bin_len % 4, 0);
        assert_eq!(bin_at + 8 + bin_len, b.len());
        let bin = &b[bin_at + 8..];

        assert!(json.contains(r#""version":"2.0""#));
        assert_eq!(numbers_after(json, "count"), [8, 8, 8, 12]);
        assert!(json.contains(r#""min":[0,0,-0.25],"max":[2,1,0]"#), "{json}");
        assert!(json.contains(r#""mimeType":"image/png""#));
        assert!(json.contains(r#""metallicFactor":0,"roughnessFactor":1"#));
        assert!(json.contains(r#""wrapS":33071,"wrapT":33071"#));
        assert_eq!(numbers_after(json, "byteLength").last(), Some(&bin_len));
        let offsets = numbers_after(json, "byteOffset");
        let lengths = numbers_after(json, "byteLength");
        assert_eq!(offsets[..4], [0, 96, 192, 256]);
        assert!(offsets.iter().all(|o| o % 4 == 0));

        let f32s = |at: usize, n: usize| {
            (0..n).map(|i| f32::from_le_bytes(bin[at + 4 * i..at + 4 * i + 4].try_into().unwrap())).collect::<Vec<_>>()
        };
        assert_eq!(f32s(0, 24), mesh.positions.iter().flat_map(|p| p.to_array()).collect::<Vec<_>>());
        assert_eq!(f32s(96, 3), [0.0, 0.0, 1.0], "normals are normalised");
        // glTF's texture origin is the top-left, like the atlas: no flip.
        assert_eq!(f32s(192, 16), mesh.uvs.iter().flat_map(|t| t.to_array()).collect::<Vec<_>>());
        let indices: Vec<u32> = (0..12).map(|i| u32_at(bin, 256 + 4 * i)).collect();
        assert_eq!(indices, [0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7]);

        let png = &bin[offsets[4]..offsets[4] + lengths[4]];
        let img = image::load_from_memory_with_format(png, image::ImageFormat::Png).unwrap();
        assert_eq!((img.width(), img.height()), (4, 2));
        assert_eq!(img.into_rgba8().into_raw(), to_rgba8(&px));
        assert!(bin[offsets[4] + lengths[4]..].iter().all(|&z| z == 0), "BIN is padded with zeros");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn invalid_input_is_rejected_by_name() {
        let dir = scratch("invalid");
        let px = atlas_pixels();
        let atlas = AtlasImage { width: 4, height: 2, rgba: &px };
        let value_err = |r: Result<()>, want: &str| match r {
            Err(Error::Value(m)) => assert!(m.contains(want), "{m:?} lacks {want:?}"),
            other => panic!("expected Error::Value containing {want:?}, got {other:?}"),
        };
        let check = |mesh: &TexturedMesh, atlas: &AtlasImage, want: &str| {
            value_err(write_glb(&dir.join("x.glb"), mesh, atlas), want);
            value_err(write_obj(&dir, "x", mesh, atlas).map(drop), want);
        };
        check(&TexturedMesh::default(), &atlas, "empty");
        let mut m = two_quads();
        m.quads.clear();
        check(&m, &atlas, "empty");
        let mut m = two_quads();
        m.normals.pop();
        check(&m, &atlas, "normals has 7 entries, expected 8");
        let mut m = two_quads();
        m.uvs.push(Vec2::ZERO);
        check(&m, &atlas, "uvs has 9 entries, expected 8");
        let mut m = two_quads();
        m.quads[1][2] = 8;
        check(&m, &atlas, "quads[1] = [4, 5, 8, 7]");
        let mut m = two_quads();
        m.positions[3].y = f32::NAN;
        check(&m, &atlas, "positions[3]");
        let mesh = two_quads();
        check(&mesh, &AtlasImage { width: 3, height: 2, rgba: &px }, "atlas rgba has 8 pixels, expected 6");
        check(&mesh, &AtlasImage { width: 0, height: 2, rgba: &[] }, "atlas is 0×2");
        for name in ["", "a b", "../x", "a/b"] {
            value_err(write_obj(&dir, name, &mesh, &atlas).map(drop), "export name");
        }
        assert!(listing(&dir).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_writes_leave_nothing_behind() {
        let dir = scratch("failed");
        let mesh = two_quads();
        let px = atlas_pixels();
        let atlas = AtlasImage { width: 4, height: 2, rgba: &px };
        // The folder is a file.
        std::fs::write(dir.join("file"), b"x").unwrap();
        assert!(matches!(write_obj(&dir.join("file"), "m", &mesh, &atlas), Err(Error::Io { .. })));
        assert!(write_glb(&dir.join("file/m.glb"), &mesh, &atlas).is_err());
        assert_eq!(listing(&dir), ["file"]);
        // The OBJ is renamed last: when that fails, the PNG and MTL already in place go too.
        std::fs::create_dir(dir.join("m.obj")).unwrap();
        assert!(write_obj(&dir, "m", &mesh, &atlas).is_err());
        assert_eq!(listing(&dir), ["file", "m.obj"]);
        std::fs::remove_dir(dir.join("m.obj")).unwrap();
        // Likewise when the MTL's rename fails, and when the PNG's does.
        for blocked in ["m.mtl", "m.png"] {
            std::fs::create_dir(dir.join(blocked)).unwrap();
            assert!(write_obj(&dir, "m", &mesh, &atlas).is_err());
            assert_eq!(listing(&dir), ["file", blocked]);
            std::fs::remove_dir(dir.join(blocked)).unwrap();
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn fixed_point_formatting_matches_std() {
        let mut x = 0x1234_5678u32;
        let mut values = vec![0.0f32, -0.0, 1.0, -1.0, 0.5e-6, 1.5e-6, 2.5e-6, -0.5e-6, 123456.79, 1e11, -3e12, 1e30];
        for _ in 0..100_000 {
            // xorshift: random bit patterns, finite ones kept.
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let f = f32::from_bits(x);
            if f.is_finite() {
                values.push(f);
            }
            values.push((x as f32 / u32::MAX as f32 - 0.5) * 20.0);
        }
        let mut b = Vec::new();
        for v in values {
            b.clear();
            push_f6(&mut b, v);
            assert_eq!(std::str::from_utf8(&b).unwrap(), format!("{v:.6}"), "{v:e}");
        }
        for v in [0u64, 7, 10, 99, 1234567890, u64::MAX] {
            b.clear();
            push_u64(&mut b, v);
            assert_eq!(std::str::from_utf8(&b).unwrap(), v.to_string());
        }
    }
}
