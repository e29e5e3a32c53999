//! What a render gives back, from the CPU reference or read back from the GPU.

/// Per-pixel images of one render, row-major, origin top-left.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderOutput {
    pub width: u32,
    pub height: u32,
    /// `C + T·background`.
    pub rgb: Vec<[f32; 3]>,
    /// Alpha-weighted depth sum `Σ wᵢ·zᵢ` (model units); divide by `alpha`
    /// for the expected depth of the visible surface.
    pub depth: Vec<f32>,
    /// Accumulated opacity `1 − T`.
    pub alpha: Vec<f32>,
    /// Alpha-weighted NOCS colour (no background term).
    pub nocs: Vec<[f32; 3]>,
    /// `T` after the last contributor (what the backward pass starts from).
    pub final_transmittance: Vec<f32>,
    /// Number of entries of the pixel's tile list visited up to and including
    /// the last contributing Gaussian.
    pub last_contributor: Vec<u32>,
}
