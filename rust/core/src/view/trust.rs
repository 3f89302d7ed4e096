//! A view's trust map (`outliers="reject"`, [`crate::outliers`]): from the cells whose colours
//! its neighbouring photos do not support, one byte per image pixel. It is made where the view's
//! raster is: at once for a view that keeps it, at each restore for a released one (which keeps
//! only the rejected cells, not the map).

use super::View;
use crate::error::Result;

/// Growth reaches pixels this near in colour to the seed (largest channel difference, of 1).
pub const GROW_COLOUR: f32 = 0.08;
/// Growth reaches at most this many pixels from the seeds.
pub const GROW: usize = 24;
/// Rejected pixels are widened by this many pixels in the photo.
pub const WIDEN: usize = 2;

/// A view's rejected cells at one layer: keys ascending, each with its weight (below 1).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rejected {
    pub layer: u32,
    pub keys: Vec<u64>,
    pub weights: Vec<f32>,
}

/// The largest channel difference of two colours.
pub fn distance(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max)
}

/// The view's trust per pixel: the least weight of the rejected cells its id pixels fall in, grown over the occluder ([`grow`]), then the least
/// within [`WIDEN`] pixels.
pub fn pixel_trust(v: &View, r: &Rejected) -> Result<Vec<u8>> {
    let (k, keys, w) = (r.layer, r.keys.as_slice(), r.weights.as_slice());
    let (width, height) = v.camera().size();
    let mut t = vec![255u8; width as usize * height as usize];
    let mut seen = vec![false; t.len()];
    let mut i = 0;
    v.for_each_sample(k, |key, pixel| {
        seen[pixel] = true;
        // Samples come in key order: the cursor only moves forward.
        while i < keys.len() && keys[i] < key {
            i += 1;
        }
        if i < keys.len() && keys[i] == key {
            let b = (w[i] * 255.0).round() as u8;
            t[pixel] = t[pixel].min(b);
        }
    })?;
    grow(&mut t, &seen, width as usize, |p| v.image().rgba(p));
    widen(&mut t, width as usize, WIDEN);
    Ok(t)
}

/// Rejected pixels (trust 0) spread their trust to the pixels of the object
/// connected to them whose colour is within [`GROW_COLOUR`] of theirs, up to [`GROW`] pixels
/// away: an occluder is a shape of its own colour, and where it reaches the object's outline
/// the cells, seen at grazing angles, are too uncertain to reject it by themselves.
fn grow(t: &mut [u8], seen: &[bool], width: usize, rgba: impl Fn(usize) -> [f32; 4]) {
    let height = t.len() / width.max(1);
    // Breadth first from every seed at once, each pixel reached keeping its seed's colour.
    let mut front: Vec<(usize, [f32; 3], u8)> = (0..t.len())
        .filter(|&p| seen[p] && t[p] == 0)
        .map(|p| {
            let c = rgba(p);
            (p, [c[0], c[1], c[2]], t[p])
        })
        .collect();
    let mut reached = vec![false; t.len()];
    front.iter().for_each(|f| reached[f.0] = true);
    for _ in 0..GROW {
        let mut next = Vec::new();
        for &(p, colour, trust) in &front {
            let (x, y) = (p % width, p / width);
            let around = [
                (x > 0).then(|| p - 1),
                (x + 1 < width).then(|| p + 1),
                (y > 0).then(|| p - width),
                (y + 1 < height).then(|| p + width),
            ];
            for q in around.into_iter().flatten() {
                if reached[q] || !seen[q] {
                    continue;
                }
                let c = rgba(q);
                if distance(&colour, &[c[0], c[1], c[2]]) <= GROW_COLOUR {
                    reached[q] = true;
                    t[q] = t[q].min(trust);
                    next.push((q, colour, trust));
                }
            }
        }
        if next.is_empty() {
            break;
        }
        front = next;
    }
}

/// A running minimum over (2r + 1) × (2r + 1) pixels, separably, in place.
fn widen(t: &mut [u8], width: usize, r: usize) {
    if r == 0 || width == 0 {
        return;
    }
    let height = t.len() / width;
    let mut row = vec![0u8; width.max(height)];
    for y in 0..height {
        let line = &mut t[y * width..(y + 1) * width];
        row[..width].copy_from_slice(line);
        for x in 0..width {
            line[x] = *row[x.saturating_sub(r)..(x + r + 1).min(width)].iter().min().unwrap_or(&255);
        }
    }
    for x in 0..width {
        for y in 0..height {
            row[y] = t[y * width + x];
        }
        for y in 0..height {
            t[y * width + x] = *row[y.saturating_sub(r)..(y + r + 1).min(height)].iter().min().unwrap_or(&255);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejection_grows_over_the_occluders_colour_and_stops_at_the_object() {
        // A 12 × 4 image: an occluder of colour 0.9 over x < 8, the object (0.3) beyond; the
        // object is seen everywhere but column 5 of row 0. One pixel is rejected.
        let (w, h) = (12, 4);
        let grey = |p: usize| if p % w < 8 { 0.9 } else { 0.3 };
        let seen: Vec<bool> = (0..w * h).map(|p| p != 5).collect();
        let mut t = vec![255u8; w * h];
        t[w + 1] = 0;
        grow(&mut t, &seen, w, |p| [grey(p); 4]);
        for p in 0..w * h {
            let want = if p % w < 8 && seen[p] { 0 } else { 255 };
            assert_eq!(t[p], want, "pixel ({}, {})", p % w, p / w);
        }
    }

    #[test]
    fn widening_takes_the_least_within_the_radius() {
        let mut t = vec![255u8; 7 * 5];
        t[2 * 7 + 3] = 10;
        widen(&mut t, 7, 1);
        for y in 0..5 {
            for x in 0..7 {
                let near = (1..=3).contains(&y) && (2..=4).contains(&x);
                assert_eq!(t[y * 7 + x], if near { 10 } else { 255 }, "({x}, {y})");
            }
        }
    }
}
