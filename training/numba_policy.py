"""An exported ``policy.onnx`` as one compiled call: the flight loop's third runtime (``--runtime numba``).

At batch 1 a NumPy evaluation of the graph is a dozen ufunc calls of about a microsecond each, more than the
arithmetic of a 256 x 256 network; :class:`NumbaPolicy` reads the same file's weights (as
:class:`training.numpy_policy.NumpyPolicy` does) and runs the whole graph in one compiled function
(:func:`mlp_forward`). It takes the graphs :func:`training.export.build_graph` writes for MLP actors: the
optional VecNormalize step (float64, then float32), Gemm layers with Tanh or Relu between them, SAC's
tanh squashing and rescaling, and the env's clip; any other graph is refused (the NumPy runtime evaluates
those). The network runs in float32, tanh by a rational approximation (:func:`fast_tanh`, as ONNX Runtime's
kernels also do), and its sums in another order than ONNX Runtime's, so the actions agree to float32
rounding, not bit for bit (``tests/test_export.py``: within 1e-5). A merged ensemble
(``training.imitation.ensemble``: block-diagonal hidden layers) is recognised and run member by member
(:func:`split_members`), so that N members of width h cost N times one, not the (N h)^2 of its dense layers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.jit import kernel
from training.export import UsageError

__all__ = ["NumbaPolicy", "mlp_forward", "split_members", "ACTIVATIONS"]

#: activation codes of mlp_forward's hidden layers
ACTIVATIONS = {"Tanh": 1, "Relu": 2}
_NORMALIZE = ["Cast", "Sub", "Div", "Clip", "Cast"]
_SQUASH = ["Tanh", "Add", "Mul", "Mul", "Add"]


#: Eigen's rational approximation of tanh on [-7.905, 7.905] (``generic_fast_tanh_float``; ONNX Runtime's MLAS uses
#: one of the same form): numerator coefficients of x, x^3, ..., x^13 and denominator ones of 1, x^2, ..., x^6
_TANH_P = (4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
           -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16)
_TANH_Q = (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06)


@kernel(inline=True)
def fast_tanh(v: np.float32) -> np.float32:
    """tanh in float32 without a libm call (so that a layer's loop vectorizes): within 3.5e-7 of the exact
    tanh everywhere (``tests/test_export.py``), ONNX Runtime's own is within 3.3e-7."""
    f = np.float32
    x = min(max(v, f(-7.90531110763549805)), f(7.90531110763549805))
    x2 = x * x
    p = x2 * f(_TANH_P[6]) + f(_TANH_P[5])
    p = p * x2 + f(_TANH_P[4])
    p = p * x2 + f(_TANH_P[3])
    p = p * x2 + f(_TANH_P[2])
    p = p * x2 + f(_TANH_P[1])
    p = p * x2 + f(_TANH_P[0])
    q = x2 * f(_TANH_Q[3]) + f(_TANH_Q[2])
    q = q * x2 + f(_TANH_Q[1])
    q = q * x2 + f(_TANH_Q[0])
    return x if abs(x) < f(0.0004) else p * x / q


#: layout of mlp_forward's integer argument: the flags, then the layer widths (n_obs, hidden..., n_act)
I_ACT, I_NORM, I_SQUASH, I_SIZES = 0, 1, 2, 3


@kernel
def mlp_forward(obs: NDArray[np.float32], weights: NDArray[np.float32], biases: NDArray[np.float32],
                ints: NDArray[np.int64], norm: NDArray[np.float64], ends: NDArray[np.float32],
                bufs: NDArray[np.float32], out: NDArray[np.float32]) -> None:
    """Observations (batch, n_obs) to actions (out, (batch, n_act)), row by row, as the exported graph computes.

    ``weights[k, l, :n_in, :n_out]`` is member k's layer l's W (x @ W), ``biases[k, l, :n_out]`` its bias,
    zero-padded to the widest layer (4-D rather than one flat array: with the row's stride known
    LLVM vectorizes the inner loop, 10x faster at 256 x 256). The members' outputs are summed before the squash
    and the clip: a merged ensemble (:func:`split_members`) runs as its members, N times one member's work
    rather than the N^2 of its dense merged layers; a plain network is one member. ``ints``: the hidden layers'
    activation (:data:`ACTIVATIONS`), whether to normalize and to squash, then a member's widths (:data:`I_SIZES`
    on); ``norm``: VecNormalize's mean and std (n_obs each) and its clip range (2); ``ends`` (4, n_act): the
    squash's low and span, the clip's bounds; ``bufs`` (4, widest): scratch (two layers', the normalized
    observation, the members' sum). Few arguments, because each costs the call about 0.15 µs to unbox.
    """
    do_norm, squash = ints[I_NORM] != 0, ints[I_SQUASH] != 0
    n_layers = ints.shape[0] - I_SIZES - 1
    n_obs, n_act = ints[I_SIZES], ints[I_SIZES + n_layers]
    clip_lo, clip_hi = norm[2 * n_obs], norm[2 * n_obs + 1]
    inp, acc = bufs[2], bufs[3]
    for row in range(obs.shape[0]):
        for i in range(n_obs):
            if do_norm:  # VecNormalize: float64 arithmetic on the float32 observation, clipped, then float32
                v = (np.float64(obs[row, i]) - norm[i]) / norm[n_obs + i]
                inp[i] = np.float32(min(max(v, clip_lo), clip_hi))
            else:
                inp[i] = obs[row, i]
        for j in range(n_act):
            acc[j] = np.float32(0.0)
        for member in range(weights.shape[0]):
            cur, nxt = bufs[0], bufs[1]
            for i in range(n_obs):
                cur[i] = inp[i]
            _member_forward(weights[member], biases[member], ints, cur, nxt)
            out_buf = cur if n_layers % 2 == 0 else nxt
            for j in range(n_act):
                acc[j] += out_buf[j]
        for j in range(n_act):
            a = acc[j]
            if squash:  # SB3's unscale_action: low + 0.5 (tanh(u) + 1) (high - low), in its float32 order
                a = (fast_tanh(a) + np.float32(1.0)) * np.float32(0.5) * ends[1, j] + ends[0, j]
            out[row, j] = min(max(a, ends[2, j]), ends[3, j])


@kernel(inline=True)
def _member_forward(weights: NDArray[np.float32], biases: NDArray[np.float32], ints: NDArray[np.int64],
                    cur: NDArray[np.float32], nxt: NDArray[np.float32]) -> None:
    """One member's layers on ``cur`` (its input); the output ends in ``cur`` for an even number of layers,
    in ``nxt`` for an odd one (the buffers swap each layer)."""
    act = ints[I_ACT]
    n_layers = ints.shape[0] - I_SIZES - 1
    for layer in range(n_layers):
        n, m = ints[I_SIZES + layer], ints[I_SIZES + layer + 1]
        for j in range(m):
            nxt[j] = biases[layer, j]
        # four rows of W at a time, vectorized over j: one load and store of nxt per four products (the
        # loop is bound by memory operations, not arithmetic); left to right, the sums keep the row-by-row order
        n4 = n - n % 8
        for i in range(0, n4, 8):
            x0, x1, x2, x3 = cur[i], cur[i + 1], cur[i + 2], cur[i + 3]
            x4, x5, x6, x7 = cur[i + 4], cur[i + 5], cur[i + 6], cur[i + 7]
            for j in range(m):
                nxt[j] = (nxt[j] + x0 * weights[layer, i, j] + x1 * weights[layer, i + 1, j]
                          + x2 * weights[layer, i + 2, j] + x3 * weights[layer, i + 3, j]
                          + x4 * weights[layer, i + 4, j] + x5 * weights[layer, i + 5, j]
                          + x6 * weights[layer, i + 6, j] + x7 * weights[layer, i + 7, j])
        for i in range(n4, n):
            xi = cur[i]
            for j in range(m):
                nxt[j] += xi * weights[layer, i, j]
        if layer < n_layers - 1:
            for j in range(m):
                nxt[j] = fast_tanh(nxt[j]) if act == 1 else max(nxt[j], np.float32(0.0))
        cur, nxt = nxt, cur


def split_members(layers: list[tuple[NDArray[Any], NDArray[Any]]]) -> list[list[tuple[NDArray[Any], NDArray[Any]]]]:
    """A merged ensemble's layers ((W (n_in, n_out), b) each, as ``training.imitation.ensemble`` writes them: the
    first layer's columns side by side, the hidden layers block-diagonal, the output layer averaging) as its
    members' layers, whose outputs sum to the merged one (the output bias shared out); any other network as
    itself, one member. The most blocks whose off-diagonal entries are all exactly zero are taken."""
    if len(layers) < 3:
        return [layers]
    width = layers[0][0].shape[1]
    middle = [w for w, _ in layers[1:-1]]
    if any(w.shape != (width, width) for w in middle) or layers[-1][0].shape[0] != width:
        return [layers]
    for blocks in (b for b in range(width // 8, 1, -1) if width % b == 0):
        h = width // blocks
        inside = np.kron(np.eye(blocks, dtype=bool), np.ones((h, h), dtype=bool))
        if all(not np.any(w[~inside]) for w in middle):
            out = []
            for k in range(blocks):
                cut = slice(k * h, (k + 1) * h)
                first = (layers[0][0][:, cut], layers[0][1][cut])
                hidden = [(w[cut, cut], b[cut]) for w, b in layers[1:-1]]
                last = (layers[-1][0][cut, :], layers[-1][1] / np.float32(blocks))
                out.append([first, *hidden, last])
            return out
    return [layers]


class NumbaPolicy:
    """``policy.onnx`` of an MLP actor as one compiled call: ``policy(obs)`` maps float32 observations
    (batch, n_obs) to actions (batch, n_act), one row at a time."""

    def __init__(self, path: Path) -> None:
        from training.numpy_policy import read_graph

        consts, nodes, self.n_obs = read_graph(path)
        kinds = [n.op_type for n in nodes]
        ops = list(kinds)
        if not nodes:
            raise UsageError(f"{path}: an empty graph")
        refuse = UsageError(f"{path}: the graph is not an MLP actor as python -m training.export writes it "
                            f"({kinds}); fly it with --runtime numpy or onnx")
        norm = ops[:5] == _NORMALIZE
        mean = std = np.zeros(self.n_obs)
        clip = (-np.inf, np.inf)
        if norm:
            mean = consts[nodes[1].input[1]].astype(np.float64).ravel()
            std = consts[nodes[2].input[1]].astype(np.float64).ravel()
            clip = (float(consts[nodes[3].input[1]]), float(consts[nodes[3].input[2]]))
            nodes, ops = nodes[5:], ops[5:]
        if ops[-2:] != ["Max", "Min"]:
            raise refuse
        a_lo, a_hi = consts[nodes[-2].input[1]], consts[nodes[-1].input[1]]
        nodes, ops = nodes[:-2], ops[:-2]
        squash = ops[-5:] == _SQUASH
        self.n_act = a_lo.size
        low, span = np.zeros(self.n_act, np.float32), np.ones(self.n_act, np.float32)
        if squash:
            sq = nodes[-5:]
            if not (np.all(consts[sq[1].input[1]] == 1.0) and np.all(consts[sq[2].input[1]] == 0.5)):
                raise refuse
            span, low = consts[sq[3].input[1]], consts[sq[4].input[1]]
            nodes, ops = nodes[:-5], ops[:-5]
        gemms, acts = nodes[0::2], {n.op_type for n in nodes[1::2]}
        if (any(n.op_type != "Gemm" for n in gemms) or len(nodes) % 2 != 1 or len(acts) > 1
                or not acts <= set(ACTIVATIONS)
                or any(a.name in ("transA", "alpha", "beta") for n in gemms for a in n.attribute)):
            raise refuse
        from onnx import helper

        layers, sizes = [], [self.n_obs]
        for g in gemms:
            attrs = {a.name: helper.get_attribute_value(a) for a in g.attribute}
            w = consts[g.input[1]]
            w = w.T if attrs.get("transB", 0) else w  # (n_in, n_out)
            if w.shape[0] != sizes[-1]:
                raise refuse
            layers.append((w, consts[g.input[2]].ravel()))
            sizes.append(w.shape[1])
        members = split_members(layers)
        sizes = [self.n_obs, *(w.shape[1] for w, _ in members[0])]
        self.members = len(members)
        width = max(sizes)
        self.weights = np.zeros((len(members), len(layers), width, width), np.float32)
        self.biases = np.zeros((len(members), len(layers), width), np.float32)
        for k, member in enumerate(members):
            for la, (w, b) in enumerate(member):
                self.weights[k, la, :w.shape[0], :w.shape[1]] = w
                self.biases[k, la, :b.size] = b
        # mlp_forward's packed arguments (see its docstring)
        act = ACTIVATIONS[acts.pop()] if acts else 1
        self._ints = np.array([act, int(norm), int(squash), *sizes], dtype=np.int64)
        self._norm = np.concatenate([mean, std, np.array(clip, dtype=np.float64)])
        self._ends = np.stack([np.ravel(v) for v in (low, span, a_lo, a_hi)]).astype(np.float32)
        self._bufs = np.zeros((4, width), np.float32)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        if obs.dtype != np.float32 or obs.ndim != 2 or obs.shape[1] != self.n_obs:
            raise ValueError(f"obs must be float32 of shape (batch, {self.n_obs}), got {obs.dtype} {obs.shape}")
        out = np.empty((obs.shape[0], self.n_act), dtype=np.float32)
        mlp_forward(obs, self.weights, self.biases, self._ints, self._norm, self._ends, self._bufs, out)
        return out
