//! The one error type of this crate. Every variant names the file it is about,
//! so a message read in a log of a long run points at the bad input.

use std::path::PathBuf;

use lie::LieError;

/// Anything that can go wrong reading or writing BOP files.
#[derive(Debug, thiserror::Error)]
pub enum BopError {
    #[error("{}: file or folder not found", path.display())]
    MissingFile { path: PathBuf },

    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },

    /// Not JSON at all (bad syntax or cut short).
    #[error("{}:{line}:{column}: malformed JSON: {message}", path.display())]
    JsonSyntax {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },

    /// Valid JSON that does not have the BOP shape: a missing field, a value
    /// of the wrong type or length. `field` is the path inside the document,
    /// e.g. `8[2].cam_R_m2c`.
    #[error("{}:{line}:{column}: at `{field}`: {message}", path.display())]
    JsonField {
        path: PathBuf,
        field: String,
        line: usize,
        column: usize,
        message: String,
    },

    /// A value that parsed but makes no sense, e.g. a negative diameter or
    /// `scene_gt_info.json` disagreeing with `scene_gt.json`.
    #[error("{}: {field}: {reason}", path.display())]
    InvalidValue {
        path: PathBuf,
        field: String,
        reason: String,
    },

    /// A rotation that is not orthonormal, a non-pinhole K, ...; `key` says
    /// which entry of the file (image, instance, field).
    #[error("{}: {key}: {source}", path.display())]
    Geometry {
        path: PathBuf,
        key: String,
        source: LieError,
    },

    /// The file has no entry for the id asked for (an image of a scene, an object).
    #[error("{}: no entry for {key}", path.display())]
    MissingEntry { path: PathBuf, key: String },

    #[error("{}: bad PLY header: {reason}", path.display())]
    PlyHeader { path: PathBuf, reason: String },

    #[error("{}: PLY element `{element}` has no property `{property}`", path.display())]
    PlyMissingProperty {
        path: PathBuf,
        element: String,
        property: String,
    },

    /// The data ended before the counts in the header were reached.
    #[error("{}: PLY data ends after {read} of {expected} `{element}` entries", path.display())]
    PlyTruncated {
        path: PathBuf,
        element: String,
        expected: usize,
        read: usize,
    },

    /// One entry could not be read; most often the header's count does not
    /// match the data, so a line of the next element is read as this one.
    #[error("{}: PLY `{element}` entry {index}: {reason} (does the header's count match the data?)", path.display())]
    PlyBadEntry {
        path: PathBuf,
        element: String,
        index: usize,
        reason: String,
    },

    /// Data after the last element: the header's counts are too small.
    #[error("{}: PLY data continues after the counts in the header; do they match the data?", path.display())]
    PlyTrailingData { path: PathBuf },

    #[error("{}: PLY face {face} uses vertex {index}, but there are {vertex_count} vertices", path.display())]
    PlyFaceIndexOutOfRange {
        path: PathBuf,
        face: usize,
        index: u32,
        vertex_count: usize,
    },

    #[error("{}: PLY face {face} has {corners} corners; only triangles are supported", path.display())]
    PlyNotTriangle {
        path: PathBuf,
        face: usize,
        corners: usize,
    },

    #[error("{}: cannot decode image: {source}", path.display())]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },

    #[error("{}: image is {actual_width}x{actual_height}, camera.json says {width}x{height}", path.display())]
    ImageSize {
        path: PathBuf,
        width: u32,
        height: u32,
        actual_width: u32,
        actual_height: u32,
    },

    #[error("{}: expected {expected}, found {found}", path.display())]
    ImageFormat {
        path: PathBuf,
        expected: &'static str,
        found: String,
    },

    /// A results CSV line that `bop_toolkit`'s `load_bop_results` would reject.
    #[error("{}:{line}: {reason}", path.display())]
    CsvLine {
        path: PathBuf,
        line: usize,
        reason: String,
    },

    /// Another process (a second run with the same output) holds the lock.
    #[error("{}: another process is writing this file (it holds its lock); give each run its own output", path.display())]
    Locked { path: PathBuf },
}

pub type Result<T, E = BopError> = std::result::Result<T, E>;

impl BopError {
    /// Maps an I/O error, turning "not found" into [`BopError::MissingFile`].
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        let path = path.into();
        if source.kind() == std::io::ErrorKind::NotFound {
            BopError::MissingFile { path }
        } else {
            BopError::Io { path, source }
        }
    }
}
