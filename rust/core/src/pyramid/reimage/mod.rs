//! Re-imaging: updating a built pyramid in place when only views' images changed (painting),
//! instead of building it again. The build's own code is the folder above; what is here is
//! used only by [`crate::model::reimage`], which holds the state it needs between builds.
//!
//! * [`repaint`]: an independent view's new colours into the sums and its cells, marking them;
//! * [`update`]: the flood and filtered cells that depend on the marked ones, refilled;
//! * [`resplat`]: a dependent view's cells re-splatted into the hemisphere arrays, and what was
//!   flooded or filtered from them;
//! * [`terms`]: a dependent view's recorded splat terms, replayed at its next re-image.

pub mod repaint;
pub mod resplat;
pub mod terms;
pub mod update;
