//! Rust errors as Python exceptions.
//!
//! The exception class follows what a Python caller would catch:
//! `FileNotFoundError` when a file or folder is missing, `ValueError` for
//! input that is wrong (arguments, and files whose contents are malformed,
//! as `json.load` does), `NoPoseError` (a `RuntimeError`) when the coarse
//! stage finds no pose in a valid frame, so that a loop over targets can
//! skip that one, `RuntimeError` for everything else (no GPU, a failed
//! device, other I/O errors). The message is the whole error chain, so it
//! names the file, the field and the cause.

use std::error::Error;

use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

pyo3::create_exception!(
    gs2pose,
    NoPoseError,
    PyRuntimeError,
    "The coarse stage found no pose for a target: too few trusted NOCS \
     pixels, or no RANSAC consensus among them. The input was valid; skip \
     the target or give a start pose to Estimator.refine."
);

/// Which Python exception class an error becomes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    FileNotFound,
    Value,
    NoPose,
    Runtime,
}

/// An error of one of the wrapped crates, classified for Python.
pub(crate) trait Classify: Error + 'static {
    fn kind(&self) -> Kind;
}

/// `?` for the wrapped crates' results: `result.py()?`.
pub(crate) trait IntoPyResult<T> {
    fn py(self) -> Result<T, PyErr>;
}

impl<T, E: Classify> IntoPyResult<T> for Result<T, E> {
    fn py(self) -> Result<T, PyErr> {
        self.map_err(|e| to_py_err(&e))
    }
}

pub(crate) fn to_py_err<E: Classify>(error: &E) -> PyErr {
    let message = chain_message(error);
    match error.kind() {
        Kind::FileNotFound => PyFileNotFoundError::new_err(message),
        Kind::Value => PyValueError::new_err(message),
        Kind::NoPose => NoPoseError::new_err(message),
        Kind::Runtime => PyRuntimeError::new_err(message),
    }
}

/// A `ValueError` about the argument `name`: "name: the error chain".
pub(crate) fn argument_error(name: &str, error: &(dyn Error + 'static)) -> PyErr {
    PyValueError::new_err(format!("{name}: {}", chain_message(error)))
}

/// The error and its sources joined by ": ". Most of our errors already
/// print their source inside their own message; those are not repeated.
fn chain_message(error: &(dyn Error + 'static)) -> String {
    let mut message = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !message.contains(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
        source = cause.source();
    }
    message
}

fn io_kind(error: &std::io::Error) -> Kind {
    match error.kind() {
        std::io::ErrorKind::NotFound => Kind::FileNotFound,
        _ => Kind::Runtime,
    }
}

impl Classify for splat::SplatError {
    fn kind(&self) -> Kind {
        match self {
            splat::SplatError::Io { source, .. } => io_kind(source),
            _ => Kind::Value,
        }
    }
}

impl Classify for bop::BopError {
    fn kind(&self) -> Kind {
        match self {
            bop::BopError::MissingFile { .. } => Kind::FileNotFound,
            bop::BopError::Io { source, .. } => io_kind(source),
            _ => Kind::Value,
        }
    }
}

impl Classify for lie::LieError {
    fn kind(&self) -> Kind {
        Kind::Value
    }
}

impl Classify for render::RenderError {
    fn kind(&self) -> Kind {
        use render::RenderError as E;
        match self {
            E::InvalidModel(_)
            | E::TooManyGaussians(_)
            | E::NonFinitePose
            | E::EmptyCamera { .. }
            | E::InvalidIntrinsics(_)
            | E::InvalidSettings(_) => Kind::Value,
            _ => Kind::Runtime,
        }
    }
}

impl Classify for eval::EvalError {
    fn kind(&self) -> Kind {
        use eval::EvalError as E;
        match self {
            E::Bop(inner) => inner.kind(),
            E::Io { source, .. } => io_kind(source),
            E::Synth(_) | E::NeighbourTree { .. } => Kind::Runtime,
            _ => Kind::Value,
        }
    }
}

impl Classify for refine::RefineError {
    fn kind(&self) -> Kind {
        use refine::RefineError as E;
        match self {
            E::NonFiniteInit
            | E::EmptyModel
            | E::SizeMismatch { .. }
            | E::EmptyMask
            | E::BehindCamera { .. }
            | E::CropOutsideImage { .. }
            | E::Crop(_)
            | E::InvalidOption { .. }
            | E::Camera(_) => Kind::Value,
            E::Render(inner) => inner.kind(),
            // Our own inconsistencies or failures under the refiner.
            E::ModelMismatch { .. }
            | E::EmptyTrace
            | E::Loss(_)
            | E::Binning(_)
            | E::Backward(_)
            | E::TraceImage { .. } => Kind::Runtime,
        }
    }
}

impl Classify for pipeline::PipelineError {
    fn kind(&self) -> Kind {
        use pipeline::PipelineError as E;
        match self {
            E::Model { source, .. } => source.kind(),
            E::MissingModel { .. } => Kind::FileNotFound,
            E::Render(inner) => inner.kind(),
            E::Refine(inner) => inner.kind(),
            E::Bop(inner) => inner.kind(),
            E::Io { source, .. } => io_kind(source),
            E::UnusableModel { .. }
            | E::BadFile { .. }
            | E::Invalid(_)
            | E::NoInit(_)
            | E::NoMask(_) => Kind::Value,
            E::Coarse(inner) => inner.kind(),
            E::Synth(_) => Kind::Runtime,
        }
    }
}

impl Classify for coarse::CoarseError {
    fn kind(&self) -> Kind {
        use coarse::CoarseError as E;
        match self {
            E::TooFewCorrespondences { .. } | E::RansacFailed { .. } => Kind::NoPose,
            E::ModelMissing { .. } => Kind::FileNotFound,
            E::EmptyMask
            | E::ShapeMismatch { .. }
            | E::InvalidOption { .. }
            | E::InvalidBox(_)
            | E::ModelCorrupt { .. }
            | E::ModelMetadata { .. }
            | E::UnknownObject { .. } => Kind::Value,
            E::RuntimeMissing { .. } | E::RuntimeLoad { .. } | E::Inference { .. } | E::TemplateFile { .. } => Kind::Runtime,
        }
    }
}
