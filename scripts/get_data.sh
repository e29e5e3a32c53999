#!/usr/bin/env bash
# The real data some tests read (about 70 MB). None of it ships with the
# repository, and nothing here downloads it: those tests skip, saying which
# file they miss, until GS2POSE_DATA names a folder that holds it (CI sets
# GS2POSE_REQUIRE_DATA=1, so that there a missing file fails the test).
#
#   bash scripts/get_data.sh          where each file comes from
#   bash scripts/get_data.sh FOLDER   checks FOLDER's layout and prints the export line
set -euo pipefail

usage() {
  cat <<'EOF'
The test data folder holds three parts; assemble it once, anywhere:

  lmo/        BOP Linemod-Occluded (LM-O), test split, BOP layout:
                lmo/camera.json
                lmo/test_targets_bop19.json
                lmo/models/{models_info.json,obj_000001.ply,...}   (objects 1 5 6 8 9 10 11 12)
                lmo/models_eval/obj_0000NN.ply
                lmo/test/000002/{rgb/,scene_gt.json,scene_camera.json,scene_gt_info.json}
              From the BOP website, https://bop.felk.cvut.cz/datasets/ (LM-O):
                unzip lmo_base.zip, lmo_models.zip and lmo_test_bop19.zip
                into one folder, lmo/.
              The tests' counts (100 frames, 761 instances, 728 targets, no
              depth images) are those of the BOP19 half of scene 2 kept in
              github.com/yufu-wang/6D_Pose (data/bop/lmo, MIT): the full BOP
              download has all of scene 2 with depth, and those tests then
              report the other counts.

  3dgs/       donut_sh0.ply: a trained 3DGS object, SH degree 0 (45,624 Gaussians),
                from github.com/douglas0406/GSHairLoD (MIT);
                assets/models/donut_sh0.ply is the same file.
              plane_sh3.ply: a trained 3DGS scene crop, SH degree 3 (13,982
                Gaussians), from github.com/ZhengLong3/structural-classification.

  ycbv_real/  One real YCB-Video RGB-D frame in the original (not BOP) layout,
                data/000001-{color.png,depth.png,label.png,meta.mat,box.txt},
                and models/<class>/points.xyz, from
                github.com/xbliuhnu/6DoF-Pose-Visualization (GPL-3.0).

Then:  bash scripts/get_data.sh FOLDER     (checks it, prints the export line)
Without GS2POSE_DATA the tests look in ../shared/data beside the repository.
EOF
}

if [ $# -eq 0 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  usage
  exit 0
fi
if [ $# -ne 1 ]; then
  echo "usage: bash scripts/get_data.sh [FOLDER]" >&2
  exit 2
fi

dir=$1
if [ ! -d "$dir" ]; then
  echo "get_data.sh: $dir is not a folder" >&2
  exit 1
fi
dir=$(cd "$dir" && pwd)

expected=(
  lmo/camera.json
  lmo/test_targets_bop19.json
  lmo/models/models_info.json
  lmo/test/000002/rgb
  lmo/test/000002/scene_gt.json
  lmo/test/000002/scene_camera.json
  lmo/test/000002/scene_gt_info.json
  3dgs/donut_sh0.ply
  3dgs/plane_sh3.ply
  ycbv_real/data/000001-color.png
  ycbv_real/data/000001-depth.png
  ycbv_real/data/000001-label.png
  ycbv_real/data/000001-meta.mat
  ycbv_real/models
)
for id in 1 5 6 8 9 10 11 12; do
  expected+=("lmo/models/obj_$(printf %06d "$id").ply" "lmo/models_eval/obj_$(printf %06d "$id").ply")
done

missing=0
for path in "${expected[@]}"; do
  if [ ! -e "$dir/$path" ]; then
    echo "missing: $dir/$path"
    missing=$((missing + 1))
  fi
done

if [ "$missing" -gt 0 ]; then
  echo "get_data.sh: $missing of ${#expected[@]} expected paths are missing;" \
    "the tests that need them will skip (run without a folder to see where each comes from)" >&2
  echo "export GS2POSE_DATA=$(printf %q "$dir")"
  exit 1
fi
echo "get_data.sh: $dir has the whole layout" >&2
echo "export GS2POSE_DATA=$(printf %q "$dir")"
