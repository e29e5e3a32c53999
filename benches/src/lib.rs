//! Benchmarks live in `benches/benches/`; the cases they share with the
//! profiling example (`examples/profile_refine.rs`) live here.

use lie::{Camera, Intrinsics, Se3, So3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use refine::{ObservedFrame, RefineOptions, Refiner};
use render::{GpuContext, GpuModel};
use splat::{GaussianModel, RenderOutput, RenderSettings};

/// `n` Gaussians in a ball of radius 0.1 (an object 20 cm across, in metres), SH degree 3.
pub fn object_model(rng: &mut impl Rng, n: usize) -> GaussianModel {
    let mut model = GaussianModel { sh_degree: 3, ..Default::default() };
    for _ in 0..n {
        let dir = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0f32));
        let p = dir.normalize() * 0.1 * rng.random::<f32>().cbrt();
        model.means.push([p.x, p.y, p.z]);
        model.log_scales.push(std::array::from_fn(|_| rng.random_range(0.002f32..0.012).ln()));
        model.rotations.push(std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)));
        model.opacity_logits.push(rng.random_range(-2.0..4.0));
        for c in 0..16 {
            let spread = if c == 0 { 1.5 } else { 0.3 };
            model.sh.push(std::array::from_fn(|_| rng.random_range(-spread..spread)));
        }
    }
    model
}

/// `refine/iteration/128px/20k`: a 20k-Gaussian object in a 640×480 frame
/// where it spans ≈ 200 px, so that the crop (the box plus 15 % a side) is
/// compared at 128² (rendered natively and binned, by default); the refiner starts 0.6° / 1 cm
/// off and runs one object-refiner phase without early stop or outlier pass.
pub struct RefineCase {
    pub host: GaussianModel,
    pub model: GpuModel,
    pub observed: RenderOutput,
    pub mask: Vec<bool>,
    pub camera: Camera,
    pub init: Se3,
    pub options: RefineOptions,
}

impl RefineCase {
    /// The case with `iterations` per refine call; panics where a benchmark would.
    pub fn new(ctx: &GpuContext, refiner: &mut Refiner, iterations: u32) -> Self {
        let host = object_model(&mut ChaCha8Rng::seed_from_u64(20), 20_000);
        let model = GpuModel::upload(ctx, &host).expect("upload");
        let camera = Camera::new(Intrinsics::new(600.0, 600.0, 320.0, 240.0).expect("intrinsics"), 640, 480);
        let truth = Se3::new(So3::from_quaternion(0.9, 0.2, -0.3, 0.1).expect("rotation"), Vector3::new(0.01, -0.02, 0.6));
        let observed =
            refiner.renderer().render(ctx, &model, &truth, &camera, &RenderSettings::default()).expect("render").read(ctx).expect("read");
        let mask = observed.alpha.iter().map(|&a| a > 0.5).collect();
        let init = truth.left_perturb(&Vector6::new(0.005, -0.003, 0.01, 0.05, -0.08, 0.03));
        let mut options = RefineOptions::default();
        options.min_step = 0.0;
        options.outliers = None;
        options.phases = vec![options.phases[1].clone()];
        options.phases[0].iterations = iterations;
        let case = Self { host, model, observed, mask, camera, init, options };
        let warm = refiner.refine(ctx, &case.frame(), &case.model, &case.host, case.init, &case.options).expect("warm-up");
        let side = warm.crop.camera.width.max(warm.crop.camera.height);
        assert_eq!(side, 128, "the crop must be rendered at 128 px");
        case
    }

    pub fn frame(&self) -> ObservedFrame<'_> {
        ObservedFrame { rgb: &self.observed.rgb, depth: None, mask: &self.mask, occluders: None, camera: self.camera }
    }
}
