// Shared declarations of the reverse-mode kernels (src/backward.rs), prepended
// after render_common.wgsl. Never pasted.

// Floats of dL/d(one projected Gaussian) in `v_projected`, in this order
// (the fields of splat::gradients::Gradients2d):
// mean2d x, y | conic x, y, z | opacity | rgb | depth | nocs.
const V_STRIDE: u32 = 13u;
const V_MEAN2D: u32 = 0u;
const V_CONIC: u32 = 2u;
const V_OPACITY: u32 = 5u;
const V_RGB: u32 = 6u;
const V_DEPTH: u32 = 9u;
const V_NOCS: u32 = 10u;

// Which gradients the caller asked for (BackwardOptions); 0 or 1.
struct Wanted {
    pose: u32,
    geometry: u32,
    sh: u32,
}

// What the 2D stage of the projection backward hands to the 3D stage, per
// Gaussian (64 bytes).
struct CameraGradient {
    // dL/dp (camera-frame mean) through the 2D mean and the depth; w: 1 if
    // the Gaussian is visible, 0 if culled (then everything else is 0).
    v_p_visible: vec4<f32>,
    // dL/d(a, b, c) of the dilated 2D covariance [[a, b], [b, c]] (b counted
    // once, as it enters det = a·c − b²); w unused.
    v_cov2d: vec4<f32>,
    // dL/d(view direction before normalisation) = dL/dμ through the SH
    // colour; −this is dL/d(camera centre in the object frame).
    v_view: vec4<f32>,
    // dL/dμ through the view direction and the NOCS colour.
    v_mean_direct: vec4<f32>,
}

// The rotation R of cam_from_obj (the Frame stores its rows).
fn frame_rotation() -> mat3x3<f32> {
    return transpose(mat3x3<f32>(frame.rot_row0.xyz, frame.rot_row1.xyz, frame.rot_row2.xyz));
}

// The Frame as view `pose` of a batch sees it (Frame.views): its pose, and
// its own camera's height where the whole image's would be. For one view
// these are the Frame's own values, so a batch's view computes what that
// pose's render alone does.
fn view_frame(f: Frame, pose: ViewPose) -> Frame {
    var v = f;
    v.rot_row0 = pose.rot_row0;
    v.rot_row1 = pose.rot_row1;
    v.rot_row2 = pose.rot_row2;
    v.translation = pose.translation;
    v.cam_center_obj = pose.cam_center_obj;
    v.image_size.y = f.view_height;
    return v;
}
