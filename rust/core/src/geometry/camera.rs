//! Pinhole cameras in the OpenCV/COLMAP convention: x_cam = R·X + t, x right, y down, z forward,
//! pixel (x, y) = (fx·x/z + s·y/z + cx, fy·y/z + cy), the top-left pixel's centre at (0.5, 0.5).
//! Other conventions (look-at, NeRF's OpenGL camera-to-world) are converted at the edge.

use crate::error::{Error, Result};
use glam::{DMat3, DVec2, DVec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    k: DMat3,
    r: DMat3,
    t: DVec3,
    size: (u32, u32),
}

/// Largest deviation of R·Rᵀ from the identity accepted as orthonormal (float32 input is ~1e-7).
const ORTHONORMAL_TOL: f64 = 1e-4;

impl Camera {
    /// `k` and `r` are row-major 3×3 matrices, `size` is (width, height) in pixels.
    pub fn new(k: [[f64; 3]; 3], r: [[f64; 3]; 3], t: [f64; 3], size: (u32, u32)) -> Result<Camera> {
        let bad = |what: &str| Err(Error::Camera(what.to_string()));
        if k.iter().flatten().any(|v| !v.is_finite()) {
            return bad("K has non-finite entries; expected a finite 3×3 intrinsic matrix");
        }
        if r.iter().flatten().any(|v| !v.is_finite()) || t.iter().any(|v| !v.is_finite()) {
            return bad("R or t has non-finite entries; expected a finite rotation and translation");
        }
        if size.0 == 0 || size.1 == 0 {
            return Err(Error::Camera(format!("size must be positive (width, height), got {size:?}")));
        }
        if k[1][0] != 0.0 || k[2][0] != 0.0 || k[2][1] != 0.0 || (k[2][2] - 1.0).abs() > 1e-9 {
            return Err(Error::Camera(format!("K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {k:?}")));
        }
        if k[0][0] <= 0.0 || k[1][1] <= 0.0 {
            return Err(Error::Camera(format!(
                "K is singular or flipped (fx = {}, fy = {}); expected fx > 0 and fy > 0",
                k[0][0], k[1][1]
            )));
        }
        let r = DMat3::from_cols_array_2d(&r).transpose(); // glam is column-major
        let dev = (r * r.transpose() - DMat3::IDENTITY).to_cols_array().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if dev > ORTHONORMAL_TOL {
            return Err(Error::Camera(format!(
                "R is not orthonormal (max |R·Rᵀ − I| = {dev:.2e}); expected a rotation matrix"
            )));
        }
        if r.determinant() < 0.0 {
            return bad("R has determinant −1 (a reflection); expected a rotation with determinant +1");
        }
        Ok(Camera { k: DMat3::from_cols_array_2d(&k).transpose(), r, t: DVec3::from(t), size })
    }

    /// The same camera for an image of another size: K scaled per axis, so every pixel keeps the
    /// same place on the image plane.
    pub fn resized(&self, size: (u32, u32)) -> Result<Camera> {
        if size.0 == 0 || size.1 == 0 {
            return Err(Error::Camera(format!("size must be positive (width, height), got {size:?}")));
        }
        let (sx, sy) = (size.0 as f64 / self.size.0 as f64, size.1 as f64 / self.size.1 as f64);
        let mut k = self.k;
        k.x_axis.x *= sx;
        k.y_axis.x *= sx;
        k.z_axis.x *= sx;
        k.y_axis.y *= sy;
        k.z_axis.y *= sy;
        Ok(Camera { k, size, ..*self })
    }

    pub fn fx(&self) -> f64 {
        self.k.x_axis.x
    }
    pub fn fy(&self) -> f64 {
        self.k.y_axis.y
    }
    pub fn skew(&self) -> f64 {
        self.k.y_axis.x
    }
    pub fn cx(&self) -> f64 {
        self.k.z_axis.x
    }
    pub fn cy(&self) -> f64 {
        self.k.z_axis.y
    }
    pub fn size(&self) -> (u32, u32) {
        self.size
    }
    /// K, row-major.
    pub fn k(&self) -> [[f64; 3]; 3] {
        self.k.transpose().to_cols_array_2d()
    }
    /// R, row-major.
    pub fn r(&self) -> [[f64; 3]; 3] {
        self.r.transpose().to_cols_array_2d()
    }
    pub fn rotation(&self) -> DMat3 {
        self.r
    }
    pub fn t(&self) -> DVec3 {
        self.t
    }
    /// Camera centre in world coordinates, −Rᵀt.
    pub fn position(&self) -> DVec3 {
        -(self.r.transpose() * self.t)
    }
    /// World point in camera coordinates.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        self.r * p + self.t
    }
    /// Pixel coordinates and camera-space depth z of a world point.
    pub fn project(&self, p: DVec3) -> (DVec2, f64) {
        let c = self.to_camera(p);
        let x = c.x / c.z;
        let y = c.y / c.z;
        (DVec2::new(self.fx() * x + self.skew() * y + self.cx(), self.fy() * y + self.cy()), c.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: [[f64; 3]; 3] = [[100.0, 0.0, 32.0], [0.0, 120.0, 24.0], [0.0, 0.0, 1.0]];
    const I: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    #[test]
    fn projects_in_the_opencv_convention() {
        let c = Camera::new(K, I, [0.0, 0.0, 5.0], (64, 48)).unwrap();
        let (px, z) = c.project(DVec3::new(0.5, -0.25, 0.0));
        assert!((px - DVec2::new(32.0 + 100.0 * 0.1, 24.0 - 120.0 * 0.05)).length() < 1e-12);
        assert_eq!(z, 5.0);
        assert!((c.position() - DVec3::new(0.0, 0.0, -5.0)).length() < 1e-12);
    }

    #[test]
    fn rejects_bad_cameras() {
        let mut k = K;
        k[0][0] = 0.0;
        assert!(Camera::new(k, I, [0.0; 3], (64, 48)).unwrap_err().to_string().contains("singular"));
        let r = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(Camera::new(K, r, [0.0; 3], (64, 48)).unwrap_err().to_string().contains("orthonormal"));
        let r = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(Camera::new(K, r, [0.0; 3], (64, 48)).unwrap_err().to_string().contains("reflection"));
        assert!(Camera::new(K, I, [f64::NAN, 0.0, 0.0], (64, 48)).unwrap_err().to_string().contains("non-finite"));
        assert!(Camera::new(K, I, [0.0; 3], (0, 48)).unwrap_err().to_string().contains("size"));
    }
}
