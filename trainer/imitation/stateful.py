"""Stateful export of a windowed LSTM policy: one cell step per sample, the same function.

A windowed policy runs its 2-layer LSTM from zero state over the last L rows every sample, so a
sample costs L cell steps per layer.  When the LSTM's row j depends on window rows only up to j
(the policy's ``lstm_rows``; true of ``lstm`` and ``lstmsnn_inc``, not of ``lstmsnn`` whose rows
are relative to the present sample), the same numbers come from L *staggered* states:

    slot i (i = 0..L-1) holds the LSTM state after the rows of the last i samples, from zero.
    Each sample: every slot takes one cell step on the new row (one batched step of L slots);
    slot L-1 has now read exactly the window's L rows, so its h is the windowed model's h;
    then the slots shift by one and slot 0 restarts from zero.

The state (h and c of both layers, side by side: one tensor [1, L, 2 H1 + 2 H2]) is an input
and an output of the ONNX graph, declared in the manifest's ``onnx.state``; the runtime carries
it between samples, resets it with the history and keeps stepping it in fallback
(docs/manifest.md, "Stateful models").  The first window after a reset is the first row
repeated (a plant at rest); ``prime_steps = L - 1`` runs on it put the slots where that padding
puts the windowed model.

The graph is written node by node (about 25 nodes, against ~50 in the exported windowed graph,
where onnxruntime's per-node cost dominates a model this small): the feature differences are one
MatMul with a +-1 matrix (exact: it rounds as the subtraction does), and every other operation is
the windowed graph's own, in its order, so the two forms round alike.

So the stateful graph computes the windowed policy's output for every input sequence, over any
horizon, up to float32 rounding; ``export_stateful`` checks that on a trajectory of consecutive
windows before writing the manifest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec
from neuroctl.trainer.export import INPUT_NAME, OPSET, OUTPUT_NAME, build_manifest, write_model, write_sidecar
from torch import nn

STATE_IN, STATE_OUT = "state", "state_next"


def supports_stateful(policy: nn.Module) -> bool:
    return all(hasattr(policy, a) for a in ("lstm_rows", "stateful_parts", "lstm_steps", "lstm1", "lstm2"))


def _lstm_weights(lstm: nn.LSTM) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """torch (gates i, f, g, o) -> ONNX LSTM W, R, B (gates i, o, f, c)."""
    def reorder(w: torch.Tensor) -> np.ndarray:
        i, f, g, o = w.detach().chunk(4, 0)
        return torch.cat([i, o, f, g], 0).numpy().astype(np.float32)

    w, r = reorder(lstm.weight_ih_l0)[None], reorder(lstm.weight_hh_l0)[None]
    if lstm.bias:
        b = np.concatenate([reorder(lstm.bias_ih_l0[:, None])[:, 0], reorder(lstm.bias_hh_l0[:, None])[:, 0]])
        return w, r, b[None]
    return w, r, None


class _Graph:
    """A few helpers to write an ONNX graph node by node."""

    def __init__(self) -> None:
        self.inits: list = []
        self.nodes: list = []

    def const(self, name: str, value, dtype=np.float32) -> str:
        from onnx import numpy_helper

        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def op(self, op: str, ins: list[str], out: str | list[str], **attrs) -> str:
        from onnx import helper

        outs = [out] if isinstance(out, str) else out
        self.nodes.append(helper.make_node(op, ins, outs, **attrs))
        return outs[0]


def build_graph(policy: nn.Module, features: FeatureSpec):
    """The stateful ONNX model of ``policy`` (see the module docstring); returns (model, state shape).

    Every arithmetic step is the windowed graph's, in the same order and precision (a difference
    of two window entries is a MatMul with a +-1 matrix, which rounds exactly as the Sub does), so
    the two forms agree to the last bit or nearly; only the LSTM sees its rows one at a time.
    """
    import onnx
    from onnx import TensorProto, helper

    policy = policy.to("cpu").eval()
    p = policy.stateful_parts()
    w_, width = features.window, features.width
    dim = w_ * width
    s = int(policy.lstm_steps)
    h1, h2 = policy.lstm1.hidden_size, policy.lstm2.hidden_size
    n_state = 2 * h1 + 2 * h2
    n_feat = p["row_width"]
    g = _Graph()
    x = g.op("Reshape", [INPUT_NAME, g.const("flat_shape", [1, dim], np.int64)], "x_flat")
    z = g.op("MatMul", [x, g.const("rows_select", p["rows_select"])], "z_raw") if p.get("rows_select") is not None \
        else x
    if p.get("rows_offset") is not None:
        z = g.op("Sub", [z, g.const("rows_offset", p["rows_offset"])], "z_centred")
    z = g.op("Div", [z, g.const("rows_scale", p["rows_scale"])], "z")          # all L rows, flattened
    row = g.op("Slice", [z, g.const("row_start", [(s - 1) * n_feat], np.int64),
                         g.const("row_end", [s * n_feat], np.int64), g.const("row_axis", [1], np.int64)], "row")
    rows = g.op("Expand", [row, g.const("slots_shape", [1, s, n_feat], np.int64)], "rows")
    st = [f"{n}_in" for n in ("h1", "c1", "h2", "c2")]
    g.op("Split", [STATE_IN, g.const("state_split", [h1, h1, h2, h2], np.int64)], st, axis=2)
    layer_in, outs = rows, []
    for k, (lstm, hid) in enumerate(((policy.lstm1, h1), (policy.lstm2, h2)), start=1):
        w, r, b = _lstm_weights(lstm)
        ins = [layer_in, g.const(f"W{k}", w), g.const(f"R{k}", r), g.const(f"B{k}", b) if b is not None else "", "",
               st[2 * k - 2], st[2 * k - 1]]
        g.op("LSTM", ins, ["", f"h{k}_next", f"c{k}_next"], hidden_size=hid)
        layer_in = f"h{k}_next"   # [1, S, H]: the next layer's one-step input sequence
        outs += [f"h{k}_next", f"c{k}_next"]
    head = g.op("Gather", [layer_in, g.const("last_slot", s - 1, np.int64)], "h_last", axis=1)
    if p.get("nn"):
        a = g.op("Div", [g.op("MatMul", [x, g.const("now_select", p["now_select"])], "now_raw"),
                         g.const("now_scale", p["now_scale"])], "now")
        for i, w in enumerate(p["nn"], start=1):
            a = g.op("Tanh", [g.op("MatMul", [a, g.const(f"nn_w{i}", w)], f"nn_a{i}")], f"nn_z{i}")
        head = g.op("Concat", [head, a], "branches", axis=1)
    if p.get("head_bias") is not None:
        act = g.op("Gemm", [head, g.const("head_w", p["head"]), g.const("head_b", p["head_bias"])], "act_head")
    else:
        act = g.op("MatMul", [head, g.const("head_w", p["head"])], "act_head")
    if p.get("linear") is not None:
        act = g.op("Add", [act, g.op("MatMul", [z, g.const("linear_w", p["linear"])], "act_linear")], "act_sum")
    offset = p.get("out_offset")
    act = g.op("Mul", [act, g.const("out_scale", p["out_scale"])], "act_scaled" if offset is not None else OUTPUT_NAME)
    if offset is not None:
        g.op("Add", [act, g.const("out_offset", offset)], OUTPUT_NAME)
    both = g.op("Concat", outs, "state_all", axis=2)
    kept = g.op("Slice", [both, g.const("sl_start", [0], np.int64), g.const("sl_end", [s - 1], np.int64),
                          g.const("sl_axis", [1], np.int64)], "state_kept")
    g.op("Concat", [g.const("zero_slot", np.zeros((1, 1, n_state))), kept], STATE_OUT, axis=1)

    graph = helper.make_graph(
        g.nodes, "stateful_policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, [1, w_, width]),
         helper.make_tensor_value_info(STATE_IN, TensorProto.FLOAT, [1, s, n_state])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, [1, features.n_u]),
         helper.make_tensor_value_info(STATE_OUT, TensorProto.FLOAT, [1, s, n_state])],
        g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="neuroctl")
    onnx.checker.check_model(model)
    return model, [1, s, n_state]


def run_stateful_onnx(path: Path, windows: np.ndarray, prime_steps: int, shape) -> np.ndarray:
    """onnxruntime, sample by sample over consecutive windows (N, W, width), as the runtime runs it."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    state = np.zeros(shape, np.float32)
    got = []
    for k, w in enumerate(windows.astype(np.float32)):
        for _ in range(prime_steps + 1 if k == 0 else 1):
            act, state = sess.run([OUTPUT_NAME, STATE_OUT], {INPUT_NAME: w[None], STATE_IN: state})
        got.append(act[0])
    return np.array(got)


def export_stateful(policy: nn.Module, out: str | Path, *, windows: np.ndarray, tolerance: float = 1e-5,
                    **manifest_fields) -> Path:
    """Write the stateful ONNX of ``policy`` and its manifest; return the manifest path.

    ``windows`` are consecutive windows of one trajectory (N, W, width), as ``windows_from_log``
    makes them: the windowed policy (torch) and the stateful graph (onnxruntime, sample by sample,
    primed) must agree on every one of them.  ``manifest_fields`` are ``build_manifest``'s.
    """
    if not supports_stateful(policy):
        raise ValueError(f"{type(policy).__name__} has no per-row LSTM input (lstm_rows): no stateful form")
    out = Path(out)
    features: FeatureSpec = manifest_fields["features"]
    model, shape = build_graph(policy, features)
    prime = int(policy.lstm_steps) - 1
    state = {"tensors": [{"input": STATE_IN, "output": STATE_OUT, "shape": shape}], "prime_steps": prime}
    manifest = build_manifest(out, state=state, **manifest_fields)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_model(out, model.SerializeToString(), manifest)
    got = run_stateful_onnx(out, windows, prime, shape)
    with torch.no_grad():
        want = policy(torch.as_tensor(windows, dtype=torch.float32)).numpy()
    err = float(np.max(np.abs(got - want) / (1.0 + np.abs(want))))
    if not err <= tolerance:
        out.unlink()
        raise RuntimeError(f"stateful export of {out.name} disagrees with the windowed policy: {err:.3g} > {tolerance}")
    return write_sidecar(out, manifest)
