//! Parsers for the numbers users type on the command line.

use anyhow::{bail, Context, Result};
use lie::{Intrinsics, Matrix3, Se3, So3, Vector3};

/// `N` numbers separated by spaces and/or commas.
pub fn numbers<const N: usize>(text: &str, what: &str) -> Result<[f64; N]> {
    let values: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().with_context(|| format!("{what}: '{s}' is not a number")))
        .collect::<Result<_>>()?;
    match values.try_into() {
        Ok(array) => Ok(array),
        Err(values) => bail!("{what}: expected {N} numbers, got {} in '{text}'", values.len()),
    }
}

/// "fx fy cx cy".
pub fn intrinsics(text: &str) -> Result<Intrinsics> {
    let [fx, fy, cx, cy] = numbers::<4>(text, "--K")?;
    Intrinsics::new(fx, fy, cx, cy).context("--K")
}

/// "WxH", e.g. "640x480".
pub fn size(text: &str) -> Result<(u32, u32)> {
    let (w, h) = text.split_once(['x', 'X']).with_context(|| format!("--size: expected WxH, got '{text}'"))?;
    let parse = |s: &str| s.trim().parse::<u32>().with_context(|| format!("--size: '{s}' is not a whole number"));
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 {
        bail!("--size: the image must not be empty, got {w}x{h}");
    }
    Ok((w, h))
}

/// "r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3": R row-major, as BOP's
/// `cam_R_m2c`, then t, in the model's units. R is taken as the files'
/// reader takes it: BOP's annotations are only near orthonormal, so within
/// [`bop::ROTATION_TOLERANCE`] it is projected onto the nearest rotation.
pub fn cam_from_obj(text: &str) -> Result<Se3> {
    let v = numbers::<12>(text, "--cam-from-obj")?;
    let r = So3::from_matrix_with_tolerance(&Matrix3::from_row_slice(&v[..9]), bop::ROTATION_TOLERANCE)
        .context("--cam-from-obj")?;
    let t = Vector3::new(v[9], v[10], v[11]);
    Se3::from_rt(r.matrix(), &t).context("--cam-from-obj")
}

/// "x0,y0,w,h": a window of the camera's image, which may extend past it.
pub fn crop(text: &str) -> Result<(i64, i64, u32, u32)> {
    let [x0, y0, w, h] = numbers::<4>(text, "--crop")?;
    let whole = |v: f64| v.fract() == 0.0;
    if !(whole(x0) && whole(y0) && whole(w) && whole(h)) || w < 1.0 || h < 1.0 {
        bail!("--crop: expected whole numbers x0,y0,w,h with w,h ≥ 1, got '{text}'");
    }
    Ok((x0 as i64, y0 as i64, w as u32, h as u32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_bop_style_pose() {
        let pose = cam_from_obj("0 -1 0 1 0 0 0 0 1 10 20 300").unwrap();
        let p = pose.transform(&Vector3::new(1.0, 0.0, 0.0));
        assert!((p - Vector3::new(10.0, 21.0, 300.0)).norm() < 1e-9);
        // As LM-O's scene_gt.json writes it: 2.9e-4 from orthonormal.
        let lmo = "0.89556014 0.43540977 0.09319581 0.43772791 -0.82255369 -0.36341162 -0.08157829 0.36621224 \
                   -0.92709042 -24.87779034 -15.64017889 1097.18626032";
        let r = *cam_from_obj(lmo).unwrap().rotation.matrix();
        assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12 && (r[(0, 0)] - 0.89556014).abs() < 1e-3);
    }

    #[test]
    fn rejects_bad_numbers_with_the_flag_name() {
        let err = format!("{:#}", cam_from_obj("1 0 0 0 2 0 0 0 1 0 0 1").unwrap_err());
        assert!(err.contains("--cam-from-obj") && err.contains("orthonormal"), "{err}");
        assert!(format!("{:#}", intrinsics("500 500 320").unwrap_err()).contains("expected 4 numbers"));
        assert!(format!("{:#}", intrinsics("500 0 320 240").unwrap_err()).contains("positive"));
        assert!(format!("{:#}", size("640x0").unwrap_err()).contains("empty"));
        assert!(format!("{:#}", crop("1,2,0,4").unwrap_err()).contains("--crop"));
        assert_eq!(size("77x53").unwrap(), (77, 53));
        assert_eq!(crop("-5, 10, 64, 64").unwrap(), (-5, 10, 64, 64));
    }
}
