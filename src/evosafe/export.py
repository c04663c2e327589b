"""Export the deterministic policy as a self-contained ONNX graph.

The graph computes, for a batch of raw observations ``obs`` (float32, ``[batch, obs_dim]``):

    x = clip((obs - mean) / std, -obs_clip, obs_clip)      # the agent's observation normaliser
    a = f_theta(x)                                          # the action-mean MLP
    action = clip(a, low, high)                             # what the environment would apply

It is built node by node from the weights (Sub, Div, Clip, Gemm, Tanh/Relu), so a robot's
controller runs it with onnxruntime alone: no evosafe, no torch. On TurtleBot3Nav the two actions
map to ``v = (action[0] + 1) / 2 * 0.22`` m/s and ``w = action[1] * 2.84`` rad/s.
"""

from __future__ import annotations

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from torch import nn

from .checkpoint import atomic_write_bytes


def policy_graph(agent, low: np.ndarray, high: np.ndarray) -> onnx.ModelProto:
    obs_dim = agent.actor[0].in_features
    inits, nodes = [], []

    def const(name, value):
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))
        return name

    x = "obs"
    if agent.obs_norm.enabled:
        nodes.append(helper.make_node("Sub", [x, const("obs_mean", agent.obs_norm.mean.numpy())], ["centred"]))
        nodes.append(helper.make_node("Div", ["centred", const("obs_std", agent.obs_norm.std().numpy())], ["scaled"]))
        c = agent.obs_norm.clip
        nodes.append(helper.make_node("Clip", ["scaled", const("clip_lo", -c), const("clip_hi", c)], ["normalized"]))
        x = "normalized"
    for i, layer in enumerate(agent.actor):
        out = f"h{i}"
        if isinstance(layer, nn.Linear):
            w = const(f"W{i}", layer.weight.detach().numpy())
            b = const(f"b{i}", layer.bias.detach().numpy())
            nodes.append(helper.make_node("Gemm", [x, w, b], [out], transB=1))
        elif isinstance(layer, nn.Tanh):
            nodes.append(helper.make_node("Tanh", [x], [out]))
        elif isinstance(layer, nn.ReLU):
            nodes.append(helper.make_node("Relu", [x], [out]))
        else:  # pragma: no cover - the agent only builds these layers
            raise TypeError(f"cannot export layer {layer}")
        x = out
    nodes.append(helper.make_node("Max", [x, const("act_low", low)], ["above_low"]))
    nodes.append(helper.make_node("Min", ["above_low", const("act_high", high)], ["action"]))
    act_dim = agent.actor[-1].out_features
    graph = helper.make_graph(
        nodes, "evosafe_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", act_dim])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="evosafe")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def export_onnx(agent, low, high, path: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    atomic_write_bytes(path, policy_graph(agent, low, high).SerializeToString())
