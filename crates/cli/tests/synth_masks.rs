//! `gs2pose synth`, then `gs2pose masks --vis` on a copy stripped of its
//! masks: the recomputed masks are synth's (the visible ones up to what
//! the depth sensor hides), and there is an overlay per frame.

use std::path::Path;

use bop::Dataset;

mod common;

use common::{fresh_dir, gs2pose, gs2pose_output, lmo_model_subset, path_arg};

const SIZE: (u32, u32) = (160, 120);

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_tree(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

#[test]
fn masks_recomputed_from_depth_match_synths_and_come_with_overlays() {
    let dir = fresh_dir("synth_masks");
    let Some(models) = lmo_model_subset(&dir, &[1, 9]) else { return };
    let (synthetic, stripped, vis) = (dir.join("synthetic"), dir.join("stripped"), dir.join("vis"));
    let (w, h) = (SIZE.0.to_string(), SIZE.1.to_string());
    // LM-O's ape and duck alone, so that only two small meshes are read; the
    // clutter is then boxes.
    gs2pose([
        "synth",
        "--models",
        path_arg(&models),
        "--out",
        path_arg(&synthetic),
        "--objects",
        "1,9",
        "--scenes",
        "1",
        "--frames",
        "2",
        "--seed",
        "5",
        "--width",
        w.as_str(),
        "--height",
        h.as_str(),
        "--distance-mm",
        "350,600",
    ]);
    copy_tree(&synthetic, &stripped);
    let scene_dir = stripped.join("test/000000");
    std::fs::remove_dir_all(scene_dir.join("mask")).unwrap();
    std::fs::remove_dir_all(scene_dir.join("mask_visib")).unwrap();
    std::fs::remove_file(scene_dir.join("scene_gt_info.json")).unwrap();
    gs2pose(["masks", "--dataset", path_arg(&stripped), "--vis", path_arg(&vis)]);

    let (ours, again) = (Dataset::open(&synthetic).unwrap(), Dataset::open(&stripped).unwrap());
    let (ours, again) = (ours.split("test").unwrap().scene(0).unwrap(), again.split("test").unwrap().scene(0).unwrap());
    let mut instances = 0;
    for (frame, frame_again) in ours.frames().iter().zip(again.frames()) {
        let depth = frame.depth_m().unwrap();
        for gt_index in 0..frame.gt.len() {
            instances += 1;
            let (info, info_again) = (frame.gt[gt_index].info.unwrap(), frame_again.gt[gt_index].info.unwrap());
            let context = format!("image {} instance {gt_index}", frame.im_id);
            // The silhouette does not depend on depth at all.
            assert_eq!(frame.mask(gt_index).unwrap(), frame_again.mask(gt_index).unwrap(), "{context}");
            assert_eq!((info.px_count_all, info.px_count_valid), (info_again.px_count_all, info_again.px_count_valid), "{context}");
            // BOP leaves the box empty when nothing is visible, and an
            // instance hidden in the z-buffer may show through holes.
            if info.px_count_visib > 0 {
                assert_eq!(info.bbox_obj, info_again.bbox_obj, "{context}");
            }
            // synth's visible mask is the exact z-buffer one; masks decides
            // from the noisy depth with BOP's δ = 15 mm. The noise (σ < 2 mm
            // at these distances) cannot push a visible surface 15 mm
            // behind the measurement, so nothing is lost. What is gained is
            // where the sensor measured nothing (holes at depth edges and
            // grazing angles, dropouts: BOP counts those as visible) and
            // where an occluder's surface lies within δ in front.
            let (visib, visib_again) = (frame.mask_visib(gt_index).unwrap(), frame_again.mask_visib(gt_index).unwrap());
            assert_eq!(visib_again.count() as u64, info_again.px_count_visib, "{context}");
            let (mut lost, mut gained_at_holes, mut gained_measured) = (0, 0, 0);
            for (i, (&exact, &from_depth)) in visib.inside.iter().zip(&visib_again.inside).enumerate() {
                match (exact, from_depth) {
                    (true, false) => lost += 1,
                    (false, true) if depth.depth_m[i] <= 0.0 => gained_at_holes += 1,
                    (false, true) => gained_measured += 1,
                    _ => {}
                }
            }
            eprintln!("{context}: {} visible px exact, {gained_at_holes} more at holes, {gained_measured} more at measured pixels", visib.count());
            assert_eq!(lost, 0, "{context}");
            // The objects' bounding spheres do not overlap, so an occluder
            // rarely comes within δ of what it hides.
            assert!(gained_measured * 100 <= visib_again.count(), "{context}: {gained_measured} pixels visible through a measured occluder");
        }
        let overlay = image::open(vis.join(format!("000000_{:06}.png", frame.im_id))).unwrap().to_rgb8();
        assert_eq!(overlay.dimensions(), SIZE);
        // Drawn on the frame: untouched outside every box, tinted on the
        // visible masks.
        let rgb = frame_again.rgb().unwrap();
        let boxes: Vec<_> = frame_again.gt.iter().map(|g| g.info.unwrap().bbox_obj).collect();
        let in_a_box = |x: u32, y: u32| boxes.iter().any(|b| (b.x..=b.x + b.width).contains(&(x as i32)) && (b.y..=b.y + b.height).contains(&(y as i32)));
        assert!(overlay.enumerate_pixels().all(|(x, y, p)| in_a_box(x, y) || p == rgb.get_pixel(x, y)), "image {}", frame.im_id);
        let visible: Vec<(u32, u32)> = (0..frame.gt.len())
            .flat_map(|i| {
                let m = frame_again.mask_visib(i).unwrap();
                (0..SIZE.1).flat_map(move |y| (0..SIZE.0).map(move |x| (x, y))).filter(move |&(x, y)| m.get(x, y))
            })
            .collect();
        let tinted = visible.iter().filter(|&&(x, y)| overlay.get_pixel(x, y) != rgb.get_pixel(x, y)).count();
        assert!(tinted * 10 >= visible.len() * 9, "image {}: {tinted} of {} visible pixels tinted", frame.im_id, visible.len());
    }
    assert!(instances >= 3, "only {instances} instances placed");
    assert_eq!(std::fs::read_dir(&vis).unwrap().count(), ours.frames().len());
}

#[test]
fn masks_on_a_missing_folder_fails_naming_it() {
    let missing = fresh_dir("synth_masks_missing").join("no_such_dataset");
    let output = gs2pose_output(["masks", "--dataset", path_arg(&missing)]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains(missing.to_str().unwrap()), "{stderr}");
}
