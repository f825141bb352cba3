"""An exported ``policy.onnx`` evaluated with NumPy: the flight loop's second runtime (``--runtime numpy``).

:class:`NumpyPolicy` reads the graph :func:`training.export.build_graph` writes (the weights from the
file's initializers, no pickle, no torch) and runs its nodes in order with NumPy ufuncs into buffers
allocated once per batch size, so a batch-1 call allocates only its returned action. It implements the
operators that builder emits (Cast, Sub, Div, Add, Mul, Clip, Gemm, Tanh, Relu, Sigmoid, Elu, LeakyRelu,
Max, Min, in ONNX's broadcasting) and refuses any other. The arithmetic is ONNX's own: the observation
normalization in float64, the network in float32; sums inside a matrix product may round differently
from ONNX Runtime's kernels (``tests/test_export.py`` holds the two within 1e-5 on closed-loop
observations). :func:`one_blas_thread` keeps NumPy's BLAS on one thread, as the ONNX session is.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from training.export import INPUT, OUTPUT, UsageError, require

__all__ = ["NumpyPolicy", "one_blas_thread", "read_graph", "OPERATORS"]

Op = Callable[[], object]
#: the ONNX operators NumpyPolicy evaluates (those training.export.build_graph writes)
OPERATORS = ("Cast", "Sub", "Div", "Add", "Mul", "Clip", "Gemm", "Tanh", "Relu", "Sigmoid", "Elu", "LeakyRelu",
             "Max", "Min")
_BINARY = {"Sub": np.subtract, "Div": np.divide, "Add": np.add, "Mul": np.multiply, "Max": np.maximum,
           "Min": np.minimum}


def read_graph(path: Path) -> tuple[dict[str, NDArray[Any]], list[Any], int]:
    """(initializers by name, nodes in order, n_obs) of ``path``; operators outside :data:`OPERATORS` refused."""
    onnx = require("onnx")
    from onnx import numpy_helper

    graph = onnx.load(str(path)).graph
    unknown = sorted({n.op_type for n in graph.node} - set(OPERATORS))
    if unknown:
        raise UsageError(f"{path}: operators {unknown} are not evaluated by the NumPy runtime (it evaluates "
                         f"{list(OPERATORS)}, what python -m training.export writes)")
    consts = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    return consts, list(graph.node), int(graph.input[0].type.tensor_type.shape.dim[1].dim_value)


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """NumPy's BLAS on one thread inside the block (OpenBLAS threads a 256 x 256 product otherwise)."""
    threadpoolctl = require("threadpoolctl")
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        yield


class NumpyPolicy:
    """``policy.onnx`` as NumPy: ``policy(obs)`` maps float32 observations (batch, n_obs) to actions (batch, 2)."""

    def __init__(self, path: Path) -> None:
        self.consts, self.nodes, self.n_obs = read_graph(path)
        self._batch = -1
        self._ops: list[Op] = []
        self._buffers: dict[str, NDArray[Any]] = {}

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        if obs.dtype != np.float32 or obs.ndim != 2 or obs.shape[1] != self.n_obs:
            raise ValueError(f"obs must be float32 of shape (batch, {self.n_obs}), got {obs.dtype} {obs.shape}")
        if obs.shape[0] != self._batch:
            self._compile(obs.shape[0])
        # batch 1 runs on vectors (the batch axis dropped): matrix-vector products, the fastest NumPy has
        np.copyto(self._buffers[INPUT], obs[0] if self._batch == 1 else obs)
        for op in self._ops:
            op()
        out = self._buffers[OUTPUT]
        return out[None].copy() if self._batch == 1 else out.copy()

    # ------------------------------------------------------------------ building the ops for one batch size
    def _compile(self, batch: int) -> None:
        from onnx import TensorProto, helper

        lead = () if batch == 1 else (batch,)
        buf: dict[str, NDArray[Any]] = {INPUT: np.empty((*lead, self.n_obs), dtype=np.float32)}
        ops: list[Op] = []
        # a Cast to float64 that feeds a binary op is folded into it: the ufunc casts its float32 operand exactly
        fold = {n.output[0]: n.input[0] for n in self.nodes if n.op_type == "Cast"
                and helper.get_attribute_value(n.attribute[0]) == TensorProto.DOUBLE
                and all(m.op_type in _BINARY for m in self.nodes if n.output[0] in m.input)}

        def value(name: str) -> NDArray[Any]:
            return buf[name] if name in buf else self.consts[name]

        for node in self.nodes:
            attrs = {a.name: helper.get_attribute_value(a) for a in node.attribute}
            args = [value(fold.get(n, n)) for n in node.input]
            kind = node.op_type
            if node.output[0] in fold:
                continue
            if kind == "Cast":
                dtype = helper.tensor_dtype_to_np_dtype(attrs["to"])
                if attrs["to"] not in (TensorProto.FLOAT, TensorProto.DOUBLE):
                    raise UsageError(f"Cast to {dtype} is not evaluated by the NumPy runtime")
                out = np.empty(args[0].shape, dtype=dtype)
                ops.append(_cast(args[0], out))
            elif kind == "Gemm":
                if attrs.get("transA", 0) or attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0:
                    raise UsageError(f"Gemm {node.name} with transA, alpha or beta is not evaluated")
                w = args[1].T if attrs.get("transB", 0) else args[1]
                w = np.ascontiguousarray(w)  # (in, out): x @ w is one row-major product
                out = np.empty((*lead, w.shape[1]), dtype=np.result_type(args[0], w))
                ops.append(_gemm(args[0], w, args[2] if len(args) > 2 else None, out))
            elif kind in _BINARY:
                dtype = np.result_type(*(np.float64 if n in fold else a.dtype for n, a in zip(node.input, args,
                                                                                             strict=True)))
                out = np.empty(np.broadcast_shapes(args[0].shape, args[1].shape), dtype=dtype)
                ops.append(_binary(_BINARY[kind], args[0], args[1], out))
            elif kind == "Clip":
                out = np.empty(args[0].shape, dtype=args[0].dtype)
                ops.append(_clip(args[0], args[1] if len(args) > 1 else None, args[2] if len(args) > 2 else None,
                                 out))
            else:  # an activation
                out = np.empty(args[0].shape, dtype=args[0].dtype)
                ops.append(_activation(kind, float(attrs.get("alpha", 0.0)), args[0], out))
            buf[node.output[0]] = out
        self._ops, self._buffers, self._batch = ops, buf, batch


def _cast(x: NDArray[Any], out: NDArray[Any]) -> Op:
    return lambda: np.copyto(out, x, casting="unsafe")


def _gemm(x: NDArray[Any], w: NDArray[Any], b: NDArray[Any] | None, out: NDArray[Any]) -> Op:
    if b is None:
        return lambda: np.dot(x, w, out=out)

    def op() -> None:
        np.dot(x, w, out=out)
        np.add(out, b, out=out)
    return op


def _binary(f: np.ufunc, a: NDArray[Any], b: NDArray[Any], out: NDArray[Any]) -> Op:
    return lambda: f(a, b, out=out)


def _clip(x: NDArray[Any], lo: NDArray[Any] | None, hi: NDArray[Any] | None, out: NDArray[Any]) -> Op:
    if lo is not None and hi is not None:
        def both() -> None:
            np.maximum(x, lo, out=out)
            np.minimum(out, hi, out=out)
        return both

    def op() -> None:
        np.copyto(out, x)
        if lo is not None:
            np.maximum(out, lo, out=out)
        if hi is not None:
            np.minimum(out, hi, out=out)
    return op


def _activation(kind: str, alpha: float, x: NDArray[Any], out: NDArray[Any]) -> Op:
    if kind == "Tanh":
        return lambda: np.tanh(x, out=out)
    if kind == "Relu":
        return lambda: np.maximum(x, 0, out=out)
    if kind == "Sigmoid":
        def sigmoid() -> None:
            np.negative(x, out=out)
            np.exp(out, out=out)
            np.add(out, 1, out=out)
            np.reciprocal(out, out=out)
        return sigmoid
    if kind == "Elu":
        return lambda: np.copyto(out, np.where(x > 0, x, alpha * np.expm1(np.minimum(x, 0))))
    if kind == "LeakyRelu":
        return lambda: np.copyto(out, np.where(x > 0, x, alpha * x))
    raise UsageError(f"operator {kind} is not evaluated by the NumPy runtime")
