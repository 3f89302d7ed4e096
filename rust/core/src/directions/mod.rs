//! Directions on a cell's hemisphere: the disk mapping and the n×n arrays over it, where a
//! dependent view is valid (fade curves, the partition of unity of `extreme_points="auto"` and
//! the fit that may replace it), and
//! the conservative bounds that rule out lookups a camera cannot reach.

pub mod cull;
pub mod fade;
pub mod fit;
pub mod hemisphere;
pub mod partition;
