//! Reading the BOP JSON files into typed structs, and turning their
//! row-major millimetre poses into metre [`Se3`]s.

use std::path::Path;

use lie::{Se3, So3};
use nalgebra::{Matrix3, Vector3};
use serde::de::DeserializeOwned;
use serde_json::error::Category;

use crate::error::{BopError, Result};

/// The factor from BOP's millimetres to this crate's metres.
pub(crate) const M_PER_MM: f64 = 1e-3;

/// Deserializes a whole file; errors carry the JSON path of the bad field
/// (through `serde_path_to_error`) and serde_json's line and column.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| BopError::io(path, e))?;
    let mut de = serde_json::Deserializer::from_str(&text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        json_error(path, Some(field), e.into_inner())
    })?;
    de.end().map_err(|e| json_error(path, None, e))?;
    Ok(value)
}

fn json_error(path: &Path, field: Option<String>, e: serde_json::Error) -> BopError {
    let (line, column) = (e.line(), e.column());
    match (e.classify(), field) {
        (Category::Data, Some(field)) => BopError::JsonField {
            path: path.into(),
            field,
            line,
            column,
            message: e.to_string(),
        },
        _ => BopError::JsonSyntax {
            path: path.into(),
            line,
            column,
            message: e.to_string(),
        },
    }
}

/// How far from orthonormal (max |RᵀR − I|) a rotation read from a file may
/// be. BOP stores R to 8 decimals, but some annotations are much further off:
/// LM-O's ground truth reaches 9.4e-3. Such rotations are projected onto the
/// nearest rotation here, at the file boundary.
pub const ROTATION_TOLERANCE: f64 = 0.05;

/// A pose from BOP's row-major R and a translation in millimetres; the
/// result's translation is in metres. `key` names the entry for errors.
pub(crate) fn pose_from_bop(
    path: &Path,
    key: impl FnOnce() -> String,
    r: &[f64; 9],
    t_mm: &[f64; 3],
) -> Result<Se3> {
    let t_m = Vector3::from_column_slice(t_mm) * M_PER_MM;
    So3::from_matrix_with_tolerance(&Matrix3::from_row_slice(r), ROTATION_TOLERANCE)
        .and_then(|r| Se3::from_rt(r.matrix(), &t_m))
        .map_err(|source| BopError::Geometry {
            path: path.into(),
            key: key(),
            source,
        })
}

