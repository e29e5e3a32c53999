"""Writes a tiny ONNX model with Pose-Unet's signature and metadata, for the
coarse crate's tests: `nocs` is the (normalised) RGB input itself and
`confidence` the mask channel, so a test can check where each crop pixel was
sampled from. Usage: python3 make_tiny_posenet.py OUT.onnx SIZE
[TRAINING_DATA TRAINING_COMMAND] (the optional provenance keys; without
them the model is as exports before those keys were).
"""
import json
import sys

import onnx
from onnx import TensorProto, helper


def main(out_path: str, size: int, provenance: list[str]) -> None:
    const = lambda name, values: helper.make_tensor(name, TensorProto.INT64, [len(values)], values)
    nodes = [
        helper.make_node("Slice", ["image", "rgb_start", "rgb_end", "channel_axis"], ["rgb"]),
        helper.make_node("Slice", ["image", "rgb_end", "mask_end", "channel_axis"], ["confidence"]),
        # obj_index must reach the outputs, or ONNX Runtime may drop the input.
        helper.make_node("Cast", ["obj_index"], ["obj_float"], to=TensorProto.FLOAT),
        helper.make_node("Mul", ["obj_float", "zero"], ["obj_zero"]),
        helper.make_node("Add", ["rgb", "obj_zero"], ["nocs"]),
    ]
    initializers = [
        const("rgb_start", [0]),
        const("rgb_end", [3]),
        const("mask_end", [4]),
        const("channel_axis", [1]),
        helper.make_tensor("zero", TensorProto.FLOAT, [1], [0.0]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_posenet",
        [
            helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 4, size, size]),
            helper.make_tensor_value_info("obj_index", TensorProto.INT64, [1]),
        ],
        [
            helper.make_tensor_value_info("nocs", TensorProto.FLOAT, [1, 3, size, size]),
            helper.make_tensor_value_info("confidence", TensorProto.FLOAT, [1, 1, size, size]),
        ],
        initializers,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 9
    metadata = {
        "gs2pose.format": "pose-unet-nocs/1",
        "gs2pose.input_size": str(size),
        "gs2pose.object_ids": json.dumps([1, 5]),
        "gs2pose.rgb_mean": json.dumps([0.0, 0.0, 0.0]),
        "gs2pose.rgb_std": json.dumps([1.0, 1.0, 1.0]),
        "gs2pose.crop_scale": "1.5",
        "gs2pose.nocs_boxes_m": json.dumps({"1": [[-0.04, -0.04, -0.04], [0.04, 0.04, 0.04]]}),
    }
    if provenance:
        metadata["gs2pose.training_data"], metadata["gs2pose.training_command"] = provenance
    helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    onnx.save(model, out_path)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3:5])
