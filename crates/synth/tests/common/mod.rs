//! Small meshes and cameras shared by the tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use bop::Mesh;
use lie::{Camera, Intrinsics};
use synth::Model;

/// A camera with a principal point off the pixel grid, so that analytic
/// edges fall between pixel centres unless a test puts them on one.
pub fn camera(width: u32, height: u32) -> Camera {
    Camera::new(Intrinsics::new(100.0, 110.0, 31.7, 24.3).unwrap(), width, height)
}

pub fn model(vertices_m: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>, colors: Option<Vec<[u8; 3]>>) -> Model {
    Model::from_mesh(&Mesh { vertices_m, normals: None, colors, triangles }, Path::new("test mesh")).unwrap()
}

/// The quadrilateral a-b-c-d as two triangles.
pub fn quad(corners: [[f32; 3]; 4]) -> Model {
    model(corners.to_vec(), vec![[0, 1, 2], [0, 2, 3]], None)
}

/// The camera-frame rectangle that projects onto the image rectangle
/// [u0, u1] × [v0, v1] at depth z.
pub fn screen_rect(camera: &Camera, [u0, u1]: [f64; 2], [v0, v1]: [f64; 2], z: f64) -> Model {
    let p = |u, v| camera.intrinsics.unproject(u, v, z).cast::<f32>().into();
    quad([p(u0, v0), p(u1, v0), p(u1, v1), p(u0, v1)])
}

/// An axis-aligned cube of side `side` centred at the origin.
pub fn cube(side: f32) -> Model {
    let h = side / 2.0;
    let vertices = (0..8).map(|i| [if i & 1 == 0 { -h } else { h }, if i & 2 == 0 { -h } else { h }, if i & 4 == 0 { -h } else { h }]).collect();
    let faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
    let triangles = faces.iter().flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]]).collect();
    model(vertices, triangles, None)
}

/// The LM-O copy of the test data folder; `None` (the test skips) where it
/// is missing.
#[track_caller]
pub fn lmo() -> Option<PathBuf> {
    testdata::require("lmo")
}
