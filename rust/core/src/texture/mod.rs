//! Per camera, the texture: each atlas texel reconstructed from the pyramids at the camera's
//! depth ([`recon`]), independent and dependent colours mixed by the blend function ([`blend`]).

pub mod blend;
pub mod recon;
