//! The object and the cameras: the mesh, the surface of quad cells over it and their keys, cameras,
//! the texture atlas's texels on the surface, and the level of detail a depth picks. Nothing
//! here knows of views' colours or of directions on the hemisphere.

pub mod atlas;
pub mod camera;
pub mod cells;
pub mod lod;
pub mod mesh;
pub mod surface;
pub mod visible;
