//! The coarse pose from the object model alone: each model's template bank
//! ([`coarse::templates`]), rendered from its 3DGS once and cached beside
//! the model file as `obj_XXXXXX.templates`, matched against the target's
//! mask and colours.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use coarse::templates::{fingerprint, view_rotations, RenderedView, TemplateBankBuilder, TemplateGeometry};
use coarse::{MatchOptions, TemplateBank, TemplateHypothesis, TemplateObservation, TemplateOptions};
use lie::{Camera, Se3, Vector3};
use render::{GpuContext, GpuFrame, Renderer};
use splat::{GaussianModel, RenderSettings};

use crate::error::{PipelineError, Result};
use crate::models::ObjectModel;

/// The template banks of a run's models, loaded or built on first use.
pub struct TemplateInit {
    pub options: TemplateOptions,
    pub matching: MatchOptions,
    /// Cache each bank beside its model file ([`bank_path`]).
    pub cache: bool,
    banks: BTreeMap<u32, TemplateBank>,
}

impl Default for TemplateInit {
    fn default() -> Self {
        Self::new(TemplateOptions::default(), MatchOptions::default())
    }
}

impl TemplateInit {
    pub fn new(options: TemplateOptions, matching: MatchOptions) -> Self {
        Self { options, matching, cache: true, banks: BTreeMap::new() }
    }

    /// The bank of `model`: from memory, else from its cache file if that
    /// was made from this model with these options, else rendered (and
    /// cached). `log` hears what was done, for a user who waits.
    pub fn bank(&mut self, ctx: &GpuContext, renderer: &mut Renderer, model: &ObjectModel, log: &mut dyn FnMut(&str)) -> Result<&TemplateBank> {
        let wanted = model_fingerprint(&model.host);
        if self.banks.get(&model.obj_id).is_some_and(|b| b.model_fingerprint() != wanted || *b.options() != self.options) {
            self.banks.remove(&model.obj_id);
        }
        if !self.banks.contains_key(&model.obj_id) {
            let path = bank_path(model);
            // A model from memory has no file to keep its bank beside.
            let cache = self.cache && model.path.is_file();
            let cached = match (cache, path.is_file()) {
                (true, true) => match TemplateBank::load(&path) {
                    Ok(bank) if bank.model_fingerprint() == wanted && *bank.options() == self.options => Some(bank),
                    Ok(_) => {
                        log(&format!("templates: {} was made from another model or other options; rebuilding", path.display()));
                        None
                    }
                    Err(e) => {
                        log(&format!("templates: {e}; rebuilding"));
                        None
                    }
                },
                _ => None,
            };
            let bank = match cached {
                Some(bank) => bank,
                None => {
                    let started = Instant::now();
                    let bank = build_bank(ctx, renderer, model, &self.options)?;
                    log(&format!("templates: object {}: {} rotations rendered in {:.1} s", model.obj_id, bank.len(), started.elapsed().as_secs_f64()));
                    if cache {
                        bank.save(&path)?;
                        log(&format!("templates: cached in {}", path.display()));
                    }
                    bank
                }
            };
            self.banks.insert(model.obj_id, bank);
        }
        Ok(&self.banks[&model.obj_id])
    }

    /// The best distinct template poses of `model` for the object inside
    /// `mask` of the frame `rgb` (`hidden`: where other objects may hide it).
    #[allow(clippy::too_many_arguments)]
    pub fn hypotheses(
        &mut self,
        ctx: &GpuContext,
        renderer: &mut Renderer,
        model: &ObjectModel,
        camera: &Camera,
        rgb: &[[f32; 3]],
        mask: &[bool],
        hidden: Option<&[bool]>,
        log: &mut dyn FnMut(&str),
    ) -> Result<Vec<TemplateHypothesis>> {
        let matching = self.matching;
        let bank = self.bank(ctx, renderer, model, log)?;
        let observation = TemplateObservation { width: camera.width, height: camera.height, mask, rgb, hidden };
        Ok(bank.hypotheses(&observation, &camera.intrinsics, &matching)?)
    }
}

/// Where the bank of `model` is cached: `obj_000001.ply` → `obj_000001.templates`.
pub fn bank_path(model: &ObjectModel) -> PathBuf {
    model.path.with_extension("templates")
}

/// Template views rendered in one batch ([`Renderer::render_views_into`]).
const TEMPLATE_BATCH: usize = 16;

/// Renders every view of `options` and collects the bank.
pub fn build_bank(ctx: &GpuContext, renderer: &mut Renderer, model: &ObjectModel, options: &TemplateOptions) -> Result<TemplateBank> {
    let (lo, hi) = means_box(&model.host);
    let geometry = TemplateGeometry::for_box(lo, hi, options.render_side_px)?;
    let camera = Camera::new(geometry.intrinsics(), geometry.side_px, geometry.side_px);
    let mut builder = TemplateBankBuilder::new(geometry, *options, model_fingerprint(&model.host))?;
    let mut frame = GpuFrame::new(ctx);
    for rotations in view_rotations(options.views).chunks(TEMPLATE_BATCH) {
        let poses: Vec<Se3> = rotations.iter().map(|rotation| geometry.cam_from_obj(rotation)).collect();
        renderer.render_views_into(ctx, &mut frame, &model.gpu, &poses, &camera, &RenderSettings::default())?;
        for (rotation, rendered) in rotations.iter().zip(frame.read_views(ctx)?) {
            // On a black background the colour is premultiplied by alpha.
            let rgb: Vec<[f32; 3]> =
                rendered.rgb.iter().zip(&rendered.alpha).map(|(c, &a)| if a > 1e-3 { c.map(|v| (v / a).min(1.0)) } else { [0.0; 3] }).collect();
            builder.add_view(rotation, &RenderedView { alpha: &rendered.alpha, rgb: &rgb })?;
        }
    }
    builder.finish().map_err(|e| PipelineError::UnusableModel { obj_id: model.obj_id, path: model.path.clone(), reason: e.to_string() })
}

/// The object-frame box of the Gaussians' centres.
fn means_box(model: &GaussianModel) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for m in &model.means {
        let p = Vector3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    (lo, hi)
}

/// Names a model by its content (in metres), so that a bank made from
/// another version of the file is not used.
fn model_fingerprint(model: &GaussianModel) -> u64 {
    let mut bytes: Vec<u8> = Vec::new();
    bytes.extend_from_slice(bytemuck::cast_slice(&model.means));
    bytes.extend_from_slice(bytemuck::cast_slice(&model.log_scales));
    bytes.extend_from_slice(bytemuck::cast_slice(&model.rotations));
    bytes.extend_from_slice(bytemuck::cast_slice(&model.opacity_logits));
    bytes.extend_from_slice(bytemuck::cast_slice(&model.sh));
    fingerprint(&bytes)
}
