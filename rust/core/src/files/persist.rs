//! The container of the model file `.vdt` (DESIGN.md §8): versioned, checksummed, written
//! atomically. What a model puts in it is in `model/saved.rs`; this file knows bytes only.
//!
//! Layout, every integer and float little-endian:
//!
//! | offset  | size | field                                                 |
//! |---------|------|-------------------------------------------------------|
//! | 0       | 8    | magic `VDTEXMDL`                                      |
//! | 8       | 4    | format version, u32 ([`VERSION`])                     |
//! | 12      | 4    | CRC-32 of the other 20 header bytes (0..12 and 16..24) |
//! | 16      | 8    | payload length N, u64                                 |
//! | 24      | N    | payload: sections                                     |
//! | 24 + N  | 4    | CRC-32 of the payload                                 |
//!
//! The header is the same in every format version, so a reader tells a newer file from a corrupt
//! one. A section is a 4-byte tag, its body length (u64) and the body; arrays are written as they
//! lie in memory (no per-element framing), their lengths before them.
//!
//! Writing streams through a 1 MiB buffer into a temporary file that is synced and renamed over
//! the target ([`crate::files::safe_write::write_atomically`]): the payload is never held twice. Reading first
//! checks the header, the length and the checksum in one streamed pass, then decodes; every length
//! read from the file is checked against the bytes that remain before anything is allocated.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

pub const MAGIC: [u8; 8] = *b"VDTEXMDL";
/// The format version this vdtex writes; it reads [`OLDEST`]..=VERSION. Version 3 added the
/// dependent views' extreme points to the view summaries, version 4 the exposure setting and
/// each view's gain, version 5 the outliers setting and each view's share of outlier pixels,
/// version 6 the fitted partition (`partition="fit"`, code 3; the layout is that of version 5).
pub const VERSION: u32 = 6;
/// The oldest format version this vdtex reads.
pub const OLDEST: u32 = 2;
pub const HEADER_LEN: u64 = 24;
pub const TRAILER_LEN: u64 = 4;
const BUFFER: usize = 1 << 20;

/// Scalars stored as they are in memory on a little-endian machine.
pub trait Scalar: bytemuck::Pod {
    /// The value with its bytes in little-endian order (a no-op on little-endian machines).
    fn to_le(self) -> Self;
    /// Whether the value is finite (integers always are): a model holds no NaN or infinity, so
    /// a file that does is corrupt, whatever its checksum says.
    fn is_finite(&self) -> bool {
        true
    }
}

macro_rules! scalar_int {
    ($($t:ty),*) => {$(impl Scalar for $t { fn to_le(self) -> Self { <$t>::to_le(self) } })*};
}
scalar_int!(u8, u16, u32, u64);
impl Scalar for f32 {
    fn to_le(self) -> Self {
        f32::from_bits(self.to_bits().to_le())
    }
    fn is_finite(&self) -> bool {
        f32::is_finite(*self)
    }
}
impl Scalar for f64 {
    fn to_le(self) -> Self {
        f64::from_bits(self.to_bits().to_le())
    }
    fn is_finite(&self) -> bool {
        f64::is_finite(*self)
    }
}
impl<const N: usize> Scalar for [f32; N]
where
    [f32; N]: bytemuck::Pod,
{
    fn to_le(self) -> Self {
        self.map(Scalar::to_le)
    }
    fn is_finite(&self) -> bool {
        self.iter().all(|x| x.is_finite())
    }
}
impl<const N: usize> Scalar for [u16; N]
where
    [u16; N]: bytemuck::Pod,
{
    fn to_le(self) -> Self {
        self.map(u16::to_le)
    }
}

/// The 24 header bytes for a payload of `payload_len` bytes.
pub fn header(version: u32, payload_len: u64) -> [u8; HEADER_LEN as usize] {
    let mut h = [0u8; HEADER_LEN as usize];
    h[..8].copy_from_slice(&MAGIC);
    h[8..12].copy_from_slice(&version.to_le_bytes());
    h[16..24].copy_from_slice(&payload_len.to_le_bytes());
    let crc = header_crc(&h);
    h[12..16].copy_from_slice(&crc.to_le_bytes());
    h
}

fn header_crc(h: &[u8; HEADER_LEN as usize]) -> u32 {
    let mut c = crc32fast::Hasher::new();
    c.update(&h[..12]);
    c.update(&h[16..]);
    c.finalize()
}

/// Checks the start of a file of `file_len` bytes (`start` holds its first
/// min(file_len, 24) bytes) and returns the payload length and format version. The errors name
/// the problem: not a model file, truncated, corrupt header, another format version, trailing data.
pub fn check_header(path: &Path, start: &[u8], file_len: u64) -> Result<(u64, u32)> {
    let fail = |what: String| Err(Error::Format(format!("{}: {what}", path.display())));
    if file_len == 0 {
        return fail("not a vdtex model file (the file is empty)".into());
    }
    let n = start.len().min(MAGIC.len());
    if start[..n] != MAGIC[..n] {
        return fail(format!(
            "not a vdtex model file (it starts with {}, a model file with {})",
            escaped(&start[..n]),
            escaped(&MAGIC)
        ));
    }
    let min = HEADER_LEN + TRAILER_LEN;
    if file_len < HEADER_LEN {
        return fail(format!("truncated: expected at least {min} bytes (a header and a checksum), found {file_len}"));
    }
    let h: &[u8; HEADER_LEN as usize] = start
        .get(..HEADER_LEN as usize)
        .and_then(|h| h.try_into().ok())
        .ok_or_else(|| Error::Format(format!("{}: truncated: could not read the header", path.display())))?;
    let stored = u32::from_le_bytes([h[12], h[13], h[14], h[15]]);
    if stored != header_crc(h) {
        return fail("corrupt: header checksum mismatch".into());
    }
    let version = u32::from_le_bytes([h[8], h[9], h[10], h[11]]);
    if !(OLDEST..=VERSION).contains(&version) {
        let hint = if version > VERSION { "; upgrade vdtex to read it" } else { "" };
        return fail(format!("format version {version}, this vdtex reads {OLDEST} to {VERSION}{hint}"));
    }
    let payload = u64::from_le_bytes([h[16], h[17], h[18], h[19], h[20], h[21], h[22], h[23]]);
    let Some(expected) = payload.checked_add(min) else {
        return fail(format!("corrupt: the header gives a payload of {payload} bytes"));
    };
    if file_len < expected {
        return fail(format!("truncated: expected {expected} bytes, found {file_len}"));
    }
    if file_len > expected {
        return fail(format!("corrupt: expected {expected} bytes, found {file_len} (data after the end)"));
    }
    Ok((payload, version))
}

fn escaped(b: &[u8]) -> String {
    format!("b\"{}\"", b.escape_ascii())
}

/// Writes `Write` calls through to a sink, counting bytes and hashing them.
struct Tally<W> {
    inner: W,
    bytes: u64,
    crc: Option<crc32fast::Hasher>,
}

impl<W: Write> Write for Tally<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        if let Some(c) = self.crc.as_mut() {
            c.update(&buf[..n]);
        }
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Encodes a payload. Every method writes little-endian bytes; nothing is length-prefixed unless
/// it says so.
pub struct Encoder<'a> {
    out: &'a mut dyn Write,
    written: u64,
}

impl<'a> Encoder<'a> {
    pub fn new(out: &'a mut dyn Write) -> Encoder<'a> {
        Encoder { out, written: 0 }
    }
    /// Bytes written so far.
    pub fn written(&self) -> u64 {
        self.written
    }
    pub fn bytes(&mut self, b: &[u8]) -> io::Result<()> {
        self.out.write_all(b)?;
        self.written += b.len() as u64;
        Ok(())
    }
    pub fn u8(&mut self, v: u8) -> io::Result<()> {
        self.bytes(&[v])
    }
    pub fn u32(&mut self, v: u32) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }
    pub fn u64(&mut self, v: u64) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }
    pub fn f32(&mut self, v: f32) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }
    pub fn f64(&mut self, v: f64) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }
    /// A count (u64).
    pub fn len(&mut self, n: usize) -> io::Result<()> {
        self.u64(n as u64)
    }
    /// The elements of a slice, without their count.
    pub fn slice<T: Scalar>(&mut self, v: &[T]) -> io::Result<()> {
        if cfg!(target_endian = "little") {
            return self.bytes(bytemuck::cast_slice(v));
        }
        for chunk in v.chunks(8192) {
            let le: Vec<T> = chunk.iter().map(|x| x.to_le()).collect();
            self.bytes(bytemuck::cast_slice(&le))?;
        }
        Ok(())
    }
    /// A count and the elements.
    pub fn vec<T: Scalar>(&mut self, v: &[T]) -> io::Result<()> {
        self.len(v.len())?;
        self.slice(v)
    }
    /// `None` → 0; `Some(v)` → 1 and v.
    pub fn option_f32(&mut self, v: Option<f32>) -> io::Result<()> {
        self.u8(v.is_some() as u8)?;
        self.f32(v.unwrap_or(0.0))
    }
    /// A UTF-8 string: its byte count and bytes.
    pub fn str(&mut self, s: &str) -> io::Result<()> {
        self.len(s.len())?;
        self.bytes(s.as_bytes())
    }
    /// A section: `tag`, the body's length, the body. `body` runs twice, first to measure it.
    pub fn section(&mut self, tag: [u8; 4], body: impl Fn(&mut Encoder<'_>) -> io::Result<()>) -> io::Result<()> {
        let len = measure(&body)?;
        self.bytes(&tag)?;
        self.u64(len)?;
        let start = self.written;
        body(self)?;
        check_measured(self.written - start, len)
    }
}

/// Bytes `body` writes, without keeping them.
fn measure(body: &impl Fn(&mut Encoder<'_>) -> io::Result<()>) -> io::Result<u64> {
    let mut sink = io::sink();
    let mut e = Encoder::new(&mut sink);
    body(&mut e)?;
    Ok(e.written)
}

fn check_measured(wrote: u64, measured: u64) -> io::Result<()> {
    if wrote != measured {
        return Err(io::Error::other(format!(
            "the data changed while it was written ({measured} bytes, then {wrote})"
        )));
    }
    Ok(())
}

/// Writes a file: header, the payload `payload` writes, its checksum — atomically (a temporary
/// file beside `path`, synced, then renamed over it), so a failed write leaves nothing behind and
/// an existing file is replaced whole or not at all. `payload` runs twice, first to measure it.
pub fn write_file(path: &Path, payload: impl Fn(&mut Encoder<'_>) -> io::Result<()>) -> Result<()> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !parent.is_dir() {
        let why = format!("the folder {} does not exist; create it first", parent.display());
        return Err(Error::io(path)(io::Error::new(io::ErrorKind::NotFound, why)));
    }
    let io_err = Error::io(path);
    let len = measure(&payload).map_err(io_err)?;
    crate::files::safe_write::write_atomically(path, |file| {
        let write = || -> io::Result<()> {
            let mut buf = BufWriter::with_capacity(BUFFER, file);
            buf.write_all(&header(VERSION, len))?;
            let mut tally = Tally { inner: &mut buf, bytes: 0, crc: Some(crc32fast::Hasher::new()) };
            payload(&mut Encoder::new(&mut tally))?;
            check_measured(tally.bytes, len)?;
            let crc = tally.crc.take().map_or(0, |c| c.finalize());
            buf.write_all(&crc.to_le_bytes())?;
            buf.flush()
        };
        write().map_err(io_err)
    })
}

/// Decodes a payload: reads are bounded by the bytes left in the current section, and arrays are
/// allocated only after their byte count is known to be there.
pub struct Decoder<'a> {
    input: &'a mut dyn Read,
    remaining: u64,
    path: &'a Path,
    version: u32,
}

impl<'a> Decoder<'a> {
    /// A decoder of the next `len` bytes of `input`; `path` names the file in errors.
    pub fn new(input: &'a mut dyn Read, len: u64, path: &'a Path) -> Decoder<'a> {
        Decoder { input, remaining: len, path, version: VERSION }
    }

    /// The format version of the file being read.
    pub fn version(&self) -> u32 {
        self.version
    }
    /// Bytes left to decode (in the current section).
    pub fn remaining(&self) -> u64 {
        self.remaining
    }
    /// A `Format` error "corrupt: {what}" naming the file.
    pub fn corrupt(&self, what: impl std::fmt::Display) -> Error {
        Error::Format(format!("{}: corrupt: {what}", self.path.display()))
    }
    fn take(&mut self, n: u64, what: &str) -> Result<()> {
        if n > self.remaining {
            return Err(self.corrupt(format!("{what} needs {n} bytes but only {} remain", self.remaining)));
        }
        self.remaining -= n;
        Ok(())
    }
    fn fill(&mut self, buf: &mut [u8]) -> Result<()> {
        self.input.read_exact(buf).map_err(|e| match e.kind() {
            io::ErrorKind::UnexpectedEof => {
                Error::Format(format!("{}: truncated: the file ended while it was read", self.path.display()))
            }
            _ => Error::io(self.path)(e),
        })
    }
    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        self.take(N as u64, what)?;
        let mut b = [0u8; N];
        self.fill(&mut b)?;
        Ok(b)
    }
    pub fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.array::<1>(what)?[0])
    }
    pub fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }
    pub fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }
    pub fn f32(&mut self, what: &str) -> Result<f32> {
        let v = f32::from_le_bytes(self.array(what)?);
        if !v.is_finite() {
            return Err(self.corrupt(format!("{what} is not finite ({v})")));
        }
        Ok(v)
    }
    pub fn f64(&mut self, what: &str) -> Result<f64> {
        let v = f64::from_le_bytes(self.array(what)?);
        if !v.is_finite() {
            return Err(self.corrupt(format!("{what} is not finite ({v})")));
        }
        Ok(v)
    }
    /// A `Format` error naming the first value of `v` that is not finite.
    fn finite<T: Scalar + std::fmt::Debug>(&self, v: &[T], what: &str) -> Result<()> {
        match v.iter().position(|x| !x.is_finite()) {
            None => Ok(()),
            Some(i) => Err(self.corrupt(format!("{what}: item {i} of {} is not finite ({:?})", v.len(), v[i]))),
        }
    }
    /// A count of items of `item_bytes` bytes each, checked against the bytes that remain.
    pub fn len(&mut self, what: &str, item_bytes: u64) -> Result<usize> {
        let n = self.u64(what)?;
        self.check_fits(n, item_bytes, what)?;
        usize::try_from(n).map_err(|_| self.corrupt(format!("{what}: {n} items do not fit in memory")))
    }
    fn check_fits(&self, n: u64, item_bytes: u64, what: &str) -> Result<()> {
        match n.checked_mul(item_bytes) {
            Some(b) if b <= self.remaining => Ok(()),
            _ => Err(self
                .corrupt(format!("{what}: {n} items of {item_bytes} bytes, but only {} bytes remain", self.remaining))),
        }
    }
    /// `n` elements (their count known from elsewhere).
    pub fn slice<T: Scalar + std::fmt::Debug>(&mut self, n: usize, what: &str) -> Result<Vec<T>> {
        let size = std::mem::size_of::<T>() as u64;
        self.check_fits(n as u64, size, what)?;
        self.take(n as u64 * size, what)?;
        let mut v = vec![T::zeroed(); n];
        self.fill(bytemuck::cast_slice_mut(&mut v))?;
        if cfg!(target_endian = "big") {
            for x in v.iter_mut() {
                *x = x.to_le();
            }
        }
        self.finite(&v, what)?;
        Ok(v)
    }
    /// A count and the elements.
    pub fn vec<T: Scalar + std::fmt::Debug>(&mut self, what: &str) -> Result<Vec<T>> {
        let n = self.len(what, std::mem::size_of::<T>() as u64)?;
        self.slice(n, what)
    }
    pub fn option_f32(&mut self, what: &str) -> Result<Option<f32>> {
        let some = self.u8(what)?;
        let v = self.f32(what)?;
        match some {
            0 => Ok(None),
            1 => Ok(Some(v)),
            x => Err(self.corrupt(format!("{what}: flag {x}, expected 0 or 1"))),
        }
    }
    pub fn str(&mut self, what: &str) -> Result<String> {
        let b: Vec<u8> = self.vec(what)?;
        String::from_utf8(b).map_err(|_| self.corrupt(format!("{what} is not UTF-8")))
    }
    /// A section written by [`Encoder::section`]: its tag must be `tag` and `body` must read it
    /// exactly.
    pub fn section<T>(&mut self, tag: [u8; 4], body: impl FnOnce(&mut Decoder<'_>) -> Result<T>) -> Result<T> {
        let name = String::from_utf8_lossy(&tag).into_owned();
        let found: [u8; 4] = self.array(&format!("section {name}"))?;
        if found != tag {
            return Err(self.corrupt(format!("expected section {name}, found {}", escaped(&found))));
        }
        let len = self.u64(&format!("section {name}"))?;
        if len > self.remaining {
            return Err(self.corrupt(format!("section {name} has {len} bytes but only {} remain", self.remaining)));
        }
        let outer = self.remaining - len;
        self.remaining = len;
        let out = body(self)?;
        if self.remaining != 0 {
            return Err(self.corrupt(format!("section {name} has {} bytes more than it holds", self.remaining)));
        }
        self.remaining = outer;
        Ok(out)
    }
}

/// Reads a file written by [`write_file`]: checks magic, version, length and checksum (one
/// streamed pass), then runs `payload` on the payload, which it must read exactly.
pub fn read_file<T>(path: &Path, payload: impl FnOnce(&mut Decoder<'_>) -> Result<T>) -> Result<T> {
    let io_err = Error::io(path);
    let mut file = File::open(path).map_err(io_err)?;
    let meta = file.metadata().map_err(io_err)?;
    if meta.is_dir() {
        return Err(Error::Format(format!("{}: not a vdtex model file (it is a folder)", path.display())));
    }
    let file_len = meta.len();
    let mut start = Vec::with_capacity(HEADER_LEN as usize);
    (&mut file).take(HEADER_LEN).read_to_end(&mut start).map_err(io_err)?;
    let (len, version) = check_header(path, &start, file_len)?;
    // Checksum pass.
    let mut reader = BufReader::with_capacity(BUFFER, file);
    let mut crc = crc32fast::Hasher::new();
    let mut left = len;
    let mut chunk = vec![0u8; BUFFER];
    let truncated = || Error::Format(format!("{}: truncated: the file ended while it was read", path.display()));
    while left > 0 {
        let n = (left.min(BUFFER as u64)) as usize;
        reader.read_exact(&mut chunk[..n]).map_err(|e| match e.kind() {
            io::ErrorKind::UnexpectedEof => truncated(),
            _ => io_err(e),
        })?;
        crc.update(&chunk[..n]);
        left -= n as u64;
    }
    drop(chunk);
    let mut stored = [0u8; 4];
    reader.read_exact(&mut stored).map_err(|e| match e.kind() {
        io::ErrorKind::UnexpectedEof => truncated(),
        _ => io_err(e),
    })?;
    let (stored, computed) = (u32::from_le_bytes(stored), crc.finalize());
    if stored != computed {
        return Err(Error::Format(format!(
            "{}: corrupt: checksum mismatch (stored {stored:08x}, computed {computed:08x})",
            path.display()
        )));
    }
    // Decoding pass.
    reader.seek(SeekFrom::Start(HEADER_LEN)).map_err(io_err)?;
    let mut d = Decoder::new(&mut reader, len, path);
    d.version = version;
    let out = payload(&mut d)?;
    if d.remaining() != 0 {
        return Err(d.corrupt(format!("{} bytes after the last section", d.remaining())));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vdtex-persist-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn sample(e: &mut Encoder<'_>) -> io::Result<()> {
        e.section(*b"ONE_", |e| {
            e.u8(7)?;
            e.u32(0xdead_beef)?;
            e.f64(-1.5)?;
            e.option_f32(Some(0.25))?;
            e.option_f32(None)?;
            e.str("grün")
        })?;
        e.section(*b"TWO_", |e| {
            e.vec(&[1u64, 2, u64::MAX])?;
            e.vec::<f32>(&[0.5, 1e30])?;
            e.vec::<u8>(&[])
        })
    }

    type Sample = (u8, u32, f64, Option<f32>, Option<f32>, String, Vec<u64>, Vec<f32>, Vec<u8>);

    fn read_sample(d: &mut Decoder<'_>) -> Result<Sample> {
        let (a, b, c, o1, o2, s) = d.section(*b"ONE_", |d| {
            Ok((d.u8("a")?, d.u32("b")?, d.f64("c")?, d.option_f32("o1")?, d.option_f32("o2")?, d.str("s")?))
        })?;
        let (v, f, e) = d.section(*b"TWO_", |d| Ok((d.vec("v")?, d.vec("f")?, d.vec("e")?)))?;
        Ok((a, b, c, o1, o2, s, v, f, e))
    }

    fn format_error(r: Result<impl std::fmt::Debug>) -> String {
        match r {
            Err(Error::Format(m)) => m,
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn round_trip_and_layout() {
        let dir = scratch("round");
        let path = dir.join("a.vdt");
        write_file(&path, sample).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"VDTEXMDL");
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), VERSION);
        let n = u64::from_le_bytes(bytes[16..24].try_into().unwrap());
        assert_eq!(bytes.len() as u64, HEADER_LEN + n + TRAILER_LEN);
        let crc = crc32fast::hash(&bytes[24..bytes.len() - 4]);
        assert_eq!(bytes[bytes.len() - 4..], crc.to_le_bytes());
        assert_eq!(&bytes[24..28], b"ONE_");
        let got = read_file(&path, read_sample).unwrap();
        assert_eq!(
            got,
            (7, 0xdead_beef, -1.5, Some(0.25), None, "grün".into(), vec![1, 2, u64::MAX], vec![0.5, 1e30], vec![])
        );
        // Only the file: no temporary left beside it.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn non_finite_values_are_corrupt_whatever_the_checksum() {
        let dir = scratch("finite");
        let path = dir.join("a.vdt");
        for (bad, want) in [
            (vec![0.5, f32::NAN], "corrupt: f: item 1 of 2 is not finite (NaN)"),
            (vec![f32::NEG_INFINITY], "corrupt: f: item 0 of 1 is not finite (-inf)"),
        ] {
            write_file(&path, |e| e.section(*b"TWO_", |e| e.vec::<f32>(&bad))).unwrap();
            let m = format_error(read_file(&path, |d| d.section(*b"TWO_", |d| d.vec::<f32>("f"))));
            assert!(m.contains(want), "{m}");
        }
        write_file(&path, |e| e.f64(f64::INFINITY)).unwrap();
        let m = format_error(read_file(&path, |d| d.f64("depth")));
        assert!(m.contains("corrupt: depth is not finite (inf)"), "{m}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_a_format_error() {
        let dir = scratch("damage");
        let path = dir.join("a.vdt");
        write_file(&path, sample).unwrap();
        let good = std::fs::read(&path).unwrap();
        let bad = dir.join("b.vdt");
        for cut in 1..good.len() {
            std::fs::write(&bad, &good[..cut]).unwrap();
            let m = format_error(read_file(&bad, read_sample));
            assert!(m.contains("truncated"), "cut at {cut}: {m}");
        }
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 0x10;
            std::fs::write(&bad, &b).unwrap();
            let m = format_error(read_file(&bad, read_sample));
            let want = match i {
                0..8 => "not a vdtex model file",
                // The version and length are covered by the header checksum.
                8..24 => "corrupt: header checksum mismatch",
                _ => "corrupt: checksum mismatch",
            };
            assert!(m.contains(want), "byte {i}: {m}");
        }
        let mut longer = good.clone();
        longer.push(0);
        std::fs::write(&bad, &longer).unwrap();
        assert!(format_error(read_file(&bad, read_sample)).contains("data after the end"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn foreign_empty_newer_and_missing_files() {
        let dir = scratch("foreign");
        let p = dir.join("x");
        std::fs::write(&p, b"").unwrap();
        assert!(format_error(read_file(&p, read_sample)).contains("not a vdtex model file (the file is empty)"));
        std::fs::write(&p, b"\x89PNG\r\n\x1a\n0000000000000000000000").unwrap();
        let m = format_error(read_file(&p, read_sample));
        assert!(m.contains("not a vdtex model file") && m.contains("PNG"), "{m}");
        let mut h = header(VERSION + 1, 0).to_vec();
        h.extend_from_slice(&crc32fast::hash(&[]).to_le_bytes());
        std::fs::write(&p, &h).unwrap();
        let want = format!("format version {}, this vdtex reads {OLDEST} to {VERSION}", VERSION + 1);
        assert!(format_error(read_file(&p, read_sample)).contains(&want));
        let missing = read_file(&dir.join("missing.vdt"), read_sample).unwrap_err();
        assert!(matches!(&missing, Error::Io { source, .. } if source.kind() == io::ErrorKind::NotFound));
        assert!(format_error(read_file(&dir, read_sample)).contains("folder"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn lengths_are_checked_before_allocating() {
        // A well-formed container whose payload claims 2^61 u64s: an error, not an allocation.
        let dir = scratch("lengths");
        let p = dir.join("big.vdt");
        write_file(&p, |e| e.section(*b"TWO_", |e| e.u64(1 << 61))).unwrap();
        let m = format_error(read_file(&p, |d| d.section(*b"TWO_", |d| d.vec::<u64>("keys"))));
        assert!(m.contains("corrupt: keys: 2305843009213693952 items of 8 bytes, but only 0 bytes remain"), "{m}");
        // A count whose byte size overflows u64.
        write_file(&p, |e| e.u64(u64::MAX)).unwrap();
        let m = format_error(read_file(&p, |d| d.vec::<f64>("values")));
        assert!(m.contains("corrupt: values"), "{m}");
        // A section longer than what is left, and a section read short.
        write_file(&p, |e| {
            e.bytes(b"TWO_")?;
            e.u64(1000)
        })
        .unwrap();
        let m = format_error(read_file(&p, |d| d.section(*b"TWO_", |_| Ok(()))));
        assert!(m.contains("section TWO_ has 1000 bytes but only 0 remain"), "{m}");
        write_file(&p, |e| e.section(*b"TWO_", |e| e.u64(5))).unwrap();
        let m = format_error(read_file(&p, |d| d.section(*b"TWO_", |_| Ok(()))));
        assert!(m.contains("8 bytes more than it holds"), "{m}");
        let m = format_error(read_file(&p, |d| d.section(*b"ONE_", |_| Ok(()))));
        assert!(m.contains("expected section ONE_"), "{m}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_writes_leave_nothing_and_replacing_is_whole() {
        let dir = scratch("atomic");
        let e = write_file(&dir.join("no/such/a.vdt"), sample).unwrap_err();
        assert!(
            matches!(&e, Error::Io { source, .. } if source.kind() == io::ErrorKind::NotFound)
                && e.to_string().contains("does not exist"),
            "{e}"
        );
        let path = dir.join("a.vdt");
        write_file(&path, sample).unwrap();
        // A payload that fails half-way: the old file stays, no temporary is left.
        // (The first call measures the payload; the second writes it.)
        let calls = std::cell::Cell::new(0);
        let fails = |e: &mut Encoder<'_>| -> io::Result<()> {
            calls.set(calls.get() + 1);
            sample(e)?;
            if calls.get() == 2 { Err(io::Error::other("disk full")) } else { Ok(()) }
        };
        let before = std::fs::read(&path).unwrap();
        let e = write_file(&path, fails).unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), before);
        write_file(&path, |e| e.section(*b"TWO_", |e| e.vec(&[9u64]))).unwrap();
        let v = read_file(&path, |d| d.section(*b"TWO_", |d| d.vec::<u64>("v"))).unwrap();
        assert_eq!(v, [9]);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
