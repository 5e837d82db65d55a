"""Writing a detector graph as an ONNX file with the model contract's inputs, outputs and
metadata (:mod:`robotapp.perception.detection.model_meta`): used by the exporter of a
trained network and by the untrained reference model."""

from __future__ import annotations

from pathlib import Path

import onnx
from onnx import TensorProto, helper

from robotapp.common.classes import CLASSES

#: The opset every detector graph is written in.
OPSET = 17


def save_detector(
    nodes: list[onnx.NodeProto],
    inits: list[TensorProto],
    name: str,
    input_size: tuple[int, int],
    props: dict[str, str],
    producer: str,
    path: str | Path,
) -> Path:
    """Wrap ``nodes`` (reading ``image`` and ``rois``, writing ``scores`` and
    ``deltas``) in a graph with the contract's inputs and outputs
    (:mod:`robotapp.perception.detection.model_meta`), opset 17, IR 8 (so older runtimes load
    it), metadata ``props``; check it (``onnx.checker``, full) and write it to
    ``path`` atomically. Returns the path."""
    h, w = input_size
    n_cls = len(CLASSES)
    graph = helper.make_graph(
        nodes,
        name,
        inputs=[
            helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, h, w]),
            helper.make_tensor_value_info("rois", TensorProto.FLOAT, ["R", 5]),
        ],
        outputs=[
            helper.make_tensor_value_info("scores", TensorProto.FLOAT, ["R", n_cls]),
            helper.make_tensor_value_info("deltas", TensorProto.FLOAT, ["R", 4 * n_cls]),
        ],
        initializer=inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name=producer
    )
    model.ir_version = 8  # opset 17 needs IR >= 8; keeps older runtimes able to load it
    helper.set_model_props(model, props)
    onnx.checker.check_model(model, full_check=True)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    onnx.save(model, str(tmp))
    tmp.replace(out)
    return out
