//! Bytes in and out: images (PNG, JPEG, EXR), the `.vdt` model file's encoding, exports (OBJ,
//! GLB, EXR) and the atomic writes every writer goes through.

pub mod export;
pub mod image;
pub mod persist;
pub mod safe_write;
