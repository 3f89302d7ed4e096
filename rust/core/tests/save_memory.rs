//! Saving a model costs no second copy of it (issue 14, item 4): the file is streamed through a
//! buffer with a running checksum, and the coverage pyramid the file holds is summed one view at
//! a time. Measured with a counting global allocator, so the figures are bytes, not RSS noise.

#[path = "../../../benches/scene.rs"]
mod scene;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, counting the bytes live now and the most live since [`reset_peak`].
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded unchanged to the system allocator.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Starts a measurement: the peak becomes the bytes live now, which it also returns.
fn reset_peak() -> usize {
    let now = LIVE.load(Ordering::Relaxed);
    PEAK.store(now, Ordering::Relaxed);
    now
}

#[test]
fn saving_allocates_no_second_copy_of_the_model() {
    let surface = Arc::new(scene::torus(24, 12, 5));
    // Many photos of a small object, as in a capture: each view's cells together hold far more
    // than the coverage pyramid that sums them.
    let model = scene::model(&surface, None, 16, 2, (384, 384));
    let resident = model.resident_bytes().expect("resident bytes");
    let dir = std::env::temp_dir().join(format!("vdtex-save-memory-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("model.vdt");

    let before = reset_peak();
    model.save(&path).expect("save");
    let extra = PEAK.load(Ordering::Relaxed) - before;
    let bytes = std::fs::read(&path).expect("saved file");
    std::fs::remove_dir_all(&dir).expect("remove temp dir");
    let (file, coverage) = (bytes.len(), section_len(&bytes, b"COVR"));

    // What the save may add: the coverage pyramid it writes, its per-layer sums, and the write
    // buffer. A file built in memory would add the file, and the views' cells in coverage colours
    // several times the coverage pyramid.
    eprintln!("resident {resident} B, file {file} B, coverage {coverage} B, save added at most {extra} B");
    let allowed = 3 * coverage + (4 << 20);
    assert!(
        extra <= allowed,
        "saving added {extra} bytes at its peak, more than three times the coverage pyramid ({coverage} B) and the \
         buffer; the model holds {resident} B and the file is {file} B"
    );
    assert!(extra < file / 2, "saving added {extra} bytes at its peak, the file is {file} B");
}

/// The body length of the section `tag` of a `.vdt` file (its layout: `rust/core/src/persist.rs`).
fn section_len(file: &[u8], tag: &[u8; 4]) -> usize {
    let mut at = 24;
    while at + 12 <= file.len() - 4 {
        let len = u64::from_le_bytes(file[at + 4..at + 12].try_into().expect("8 bytes")) as usize;
        if &file[at..at + 4] == tag {
            return len;
        }
        at += 12 + len;
    }
    panic!("the file has no {} section", String::from_utf8_lossy(tag));
}
