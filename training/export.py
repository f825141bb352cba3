"""Export a trained agent as a network file and its interface: ``python -m training.export AGENT --out DIR``.

Writes, into ``DIR`` (``AGENT`` is a shipped name such as ``ppo`` or ``hmax1/residual_ppo``, a run
folder, or ``all``: every shipped agent, each into ``DIR/<name>``):

* ``policy.onnx``: one graph from the raw observation to the action ``env.step`` takes. Input ``obs``
  float32 ``[batch, n_obs]``, output ``action`` float32 ``[batch, 2]``. Folded in: the saved
  ``VecNormalize`` statistics (``clip((obs - mean) / sqrt(var + eps), +-clip_obs)``, computed in
  float64 and cast to float32 exactly as SB3 does, so the network sees the same input bit for bit),
  the deterministic actor (PPO: the Gaussian mean; SAC: the tanh-squashed mean, then SB3's
  rescaling to the action bounds) and the env's clipping to [-1, 1].
* ``interface.json``: what the file expects and returns (observation fields in order with their
  scaling and units, the action's meaning in the env's action mode, the control period, the env id
  and keywords, the card's commit, the file's sha256) and, for residual agents, the analytic part,
  which stays **outside** the network: the env takes
  ``clip(a_analytic + s(obs) * a_network, -1, 1)`` (:mod:`training.residual`).
* ``interface.md``: the same as a short Markdown page.
* for a gated pair (:mod:`training.imitation.gated`): ``policy.onnx`` is the slew network and
  ``capture.onnx`` the capture network (each with its own statistics folded in); ``interface.json``'s
  ``gate`` says how to pick one per step from the observation's error vector.

Nothing is pickled. The graph is built from the SB3 policy's weights with ``onnx.helper`` rather
than traced by ``torch.onnx.export``: torch's TorchScript exporter is deprecated and its
torch.export-based one needs onnxscript, while the actors are plain MLPs whose graph is a dozen
nodes. Needs the ``export`` extra (``pip install -e '.[export]'``); checks the exported file
against the SB3 agent with ONNX Runtime before it returns.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from training.loading import HOLD_KEYWORDS, WRAPPER_KEYWORDS

__all__ = ["SCHEMA", "OPSET", "UsageError", "require", "shipped_agents", "interface_for", "build_graph",
           "export_agent", "main"]

#: interface.json's schema; bump on an incompatible change
SCHEMA = "ssap-policy-interface/1"
#: ONNX opset of the graph (ONNX Runtime has run opset 17 since 1.14)
OPSET = 17
INPUT, OUTPUT = "obs", "action"
EXTRA_HINT = "pip install -e '.[export]'"

# Units of the physical quantity behind each observation field (the entry is that quantity times its
# layout scaling); a field without one here fails the export, so a new layout entry cannot ship unstated.
_UNITS = {
    "c_ib": "1 (direction cosines)", "rates": "rad/s", "wheel_momentum": "N m s", "sensor_axis": "1 (unit vector)",
    "target": "1 (unit vector)", "momentum_direction": "1 (unit vector)", "attitude_error": "rad",
    "pointing_error": "rad", "inertia": "kg m^2", "residual_momentum": "N m s", "max_torque": "N m",
    "error_vector": "rad", "rates_fine": "rad/s", "wheel_momentum_offset": "N m s",
    "rate_estimate": "rad/s", "last_command": "1 (the action)",
}


class UsageError(ValueError):
    """A bad command-line value: ``main`` prints it as one ``error:`` line and exits 2."""


def require(module: str) -> Any:
    """Import ``module`` of the ``export`` extra, or say which install provides it."""
    try:
        return import_module(module)
    except ImportError as e:
        raise ImportError(f"{module} is not installed: it comes with the export extra ({EXTRA_HINT})") from e


def shipped_agents() -> list[str]:
    """Names of the shipped agents (folders of training/agents with a card.json, one level down too)."""
    from training.loading import AGENTS_DIR, shipped_folders

    return sorted(str(p.relative_to(AGENTS_DIR)) for p in shipped_folders())


# ----------------------------------------------------------------------------- the interface


#: how training episodes ended, not what the policy sees or does: the interface's env is the task's (success at
#: the first step end inside the criterion, as in the comparison); interface.json lists them apart
TRAINING_ONLY = HOLD_KEYWORDS


def _scenario_kwargs(card: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in (card.get("env_kwargs") or {}).items()
            if k not in (*WRAPPER_KEYWORDS, *TRAINING_ONLY)}


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """``gym.make`` of the env an interface names (truncated at its time limit, as in training)."""
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the ids)

    return gym.make(env_id, **env_kwargs)


def _observation_fields(scenario: Any) -> list[dict[str, Any]]:
    from ssap_env.layout import PRECISION_ANGLE_FLOOR, PRECISION_MOMENTUM_FLOOR, PRECISION_RATE_FLOOR

    sc = scenario.observation_scales
    h = sc.max_wheel_momentum
    # SI value of one unit of the entry, for the linearly scaled fields (symlog ones give x0 and x_max instead)
    scale: dict[str, Any] = {"rates": sc.w_scale, "wheel_momentum": h, "attitude_error": math.pi,
                             "pointing_error": math.pi, "inertia": list(sc.inertia), "residual_momentum": h,
                             "max_torque": sc.max_torque}
    symlog = {"error_vector": (PRECISION_ANGLE_FLOOR, math.pi), "rates_fine": (PRECISION_RATE_FLOOR, sc.w_scale),
              "wheel_momentum_offset": (PRECISION_MOMENTUM_FLOOR, 2.2 * h),
              "rate_estimate": (PRECISION_RATE_FLOOR, sc.w_scale)}
    layout = scenario.observation_layout
    fields = []
    for f in layout.fields:
        if f.name not in _UNITS:
            raise KeyError(f"observation field {f.name!r} has no unit in training.export._UNITS")
        start = layout.offsets[f.name]
        entry: dict[str, Any] = {"name": f.name, "index": [start, start + f.size - 1], "size": f.size,
                                 "unit": _UNITS[f.name], "scaling": f.scaling, "low": f.low, "high": f.high,
                                 "description": f.doc}
        if f.name in symlog:
            x0, x_max = symlog[f.name]
            entry["symlog"] = {"x0": x0, "x_max": x_max}
            entry["si_per_unit"] = None
        else:
            entry["si_per_unit"] = scale.get(f.name, 1.0)
        fields.append(entry)
    return fields


def _action(scenario: Any, env: Any) -> dict[str, Any]:
    p = scenario.params
    mode = scenario.action_mode
    low, high = env.action_space.low.tolist(), env.action_space.high.tolist()
    per_mode = {
        "momentum": ("commanded wheel momentum: h_cmd,{i} = a_{i} h_max, tracked by the wheel servo "
                     "dh/dt = (h_cmd - h)/tau_h", "N m s", p.max_wheel_momentum),
        "torque": ("motor torque: g_{i} = a_{i} g_max, held for the control period", "N m", p.max_torque),
        "increment": ("change of the wheel momentum: h_cmd,{i} = clip(h_{i} + a_{i}^3 g_max (2 tau_h + dt), +-h_max), "
                      "h_{i} the wheel's momentum when the command is issued, then tracked as in momentum mode",
                      "N m s", p.max_torque * (2 * p.wheel_time_constant + scenario.control_period)),
    }
    c = scenario.increment_linear
    if c:  # the env keyword increment_linear: a linear share under the cube (ssap_env.increment_shape)
        shaped = per_mode["increment"][0].replace("a_{i}^3", f"((1 - {c:g}) a_{{i}}^3 + {c:g} a_{{i}})")
        per_mode["increment"] = (shaped, *per_mode["increment"][1:])
    meaning, unit, si = per_mode[mode]
    return {
        "size": 2, "dtype": "float32", "low": low, "high": high, "mode": mode, "increment_linear": c,
        "meaning": meaning.format(i="i"),
        "clipping": "the env clips to [low, high]; the graph's output is already clipped",
        "components": [{"index": i, "wheel": f"e{i + 1}", "meaning": meaning.format(i=i + 1), "unit": unit,
                        "si_per_unit": si} for i in range(2)],
        "limits": {"max_torque_Nm": p.max_torque, "max_wheel_momentum_Nms": p.max_wheel_momentum,
                   "wheel_time_constant_s": p.wheel_time_constant},
    }


def interface_for(card: dict[str, Any], name: str) -> dict[str, Any]:
    """interface.json's content for an agent's card, without the network section (pure Python, no ONNX)."""
    from training.residual import DEFAULT_RESIDUAL_SCALE

    env_id = card.get("env_id", "UnderactuatedPointing-v0")
    env_kwargs = _scenario_kwargs(card)
    env = make_env(env_id, env_kwargs)
    scenario = env.unwrapped.scenario
    layout = scenario.observation_layout
    residual = None
    if card.get("residual"):
        rk = card.get("residual_kwargs") or {}
        scale, gate = float(rk.get("residual_scale", DEFAULT_RESIDUAL_SCALE)), float(rk.get("gate_deg", 0.0))
        residual = {
            "analytic": "baselines.policies.analytic.AnalyticPolicy(UnderactuatedPointingEnv(**env_kwargs)) on the "
                        "raw observation: the paper's law, outside the network",
            "env_action": "clip(a_analytic + s * clip(a_network, -1, 1), -1, 1)",
            "residual_scale": scale, "gate_deg": gate,
            "s": ("residual_scale * clip(theta_deg / gate_deg - 1, 0, 1), theta_deg = 180 * obs[attitude_error], "
                  "and 0 for the rest of the episode once theta_deg < gate_deg (a latch reset at each episode start)"
                  if gate > 0 else "residual_scale"),
            "how": "training.flight.OnnxController adds it as training.loading.Agent.predict does "
                   "(training.residual.residual_action and update_latch)",
        }
    gate_section: dict[str, Any] | None = None
    if card.get("policy") == "gated":
        from ssap_env.layout import PRECISION_ANGLE_FLOOR

        field = next(f for f in _observation_fields(scenario) if f["name"] == "error_vector")
        d = float(card["capture_deg"])
        gate_section = {
            "capture_deg": d, "capture_rad": math.radians(d), "field": "error_vector", "index": field["index"],
            "theta": f"theta = |x| (rad), x_k = {PRECISION_ANGLE_FLOOR:g} * expm1(|y_k| * log1p(pi / "
                     f"{PRECISION_ANGLE_FLOOR:g})) for y = obs[{field['index'][0]}:{field['index'][1] + 1}] (the "
                     "error vector to the nearer rest attitude, decoded from its symlog scaling)",
            "env_action": "capture.onnx(obs) if theta < capture_rad else policy.onnx(obs)",
            "how": "training.flight.OnnxController evaluates the gate, then one network, as "
                   "training.imitation.gated.GatedAgent.predict does; no state",
            "inner": None,
        }
        if card.get("inner_deg") is not None:  # a third network inside the capture's own gate (gated --inner)
            d2 = float(card["inner_deg"])
            gate_section["inner"] = {"capture_deg": d2, "capture_rad": math.radians(d2)}
            gate_section["env_action"] = ("hold.onnx(obs) if theta < inner.capture_rad else capture.onnx(obs) if "
                                          "theta < capture_rad else policy.onnx(obs)")
    return {
        "schema": SCHEMA,
        "agent": name,
        "algo": str(card.get("algo", "")).lower(),
        "card_commit": card.get("git_commit"),
        "card_command": card.get("command"),
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "training_only_env_kwargs": {k: v for k, v in (card.get("env_kwargs") or {}).items() if k in TRAINING_ONLY},
        "control_period_s": scenario.control_period,
        "time_limit_s": env.unwrapped.time_limit,
        "max_episode_steps": env.unwrapped.max_episode_steps,
        "observation": {"layout": scenario.observation, "size": layout.size, "dtype": "float32",
                        "fields": _observation_fields(scenario)},
        "action": _action(scenario, env),
        "residual": residual,
        "gate": gate_section,
    }


# ----------------------------------------------------------------------------- the graph

_ACTIVATIONS = {"Tanh": "Tanh", "ReLU": "Relu", "Sigmoid": "Sigmoid", "ELU": "Elu", "LeakyReLU": "LeakyRelu"}


def _mlp_layers(model: Any) -> tuple[list[Any], Any, bool]:
    """(hidden layers in order, the mean head, squashed) of a PPO or SAC actor."""
    import torch

    policy = model.policy
    if hasattr(policy, "actor"):  # SAC
        actor = policy.actor
        if getattr(actor, "use_sde", False):
            raise NotImplementedError("SAC with gSDE is not exported")
        extractor, body, head, squash = actor.features_extractor, list(actor.latent_pi), actor.mu, True
    else:  # PPO (ActorCriticPolicy)
        if getattr(policy, "squash_output", False):
            raise NotImplementedError("PPO with a squashed output is not exported")
        extractor, body, head, squash = (policy.pi_features_extractor, list(policy.mlp_extractor.policy_net),
                                         policy.action_net, False)
    if type(extractor).__name__ != "FlattenExtractor":
        raise NotImplementedError(f"features extractor {type(extractor).__name__} is not exported")
    for layer in body:
        if not isinstance(layer, torch.nn.Linear) and type(layer).__name__ not in _ACTIVATIONS:
            raise NotImplementedError(f"layer {type(layer).__name__} is not exported")
    return body, head, squash


def build_graph(model: Any, vec_normalize: Any, n_obs: int, low: NDArray[Any], high: NDArray[Any]) -> Any:
    """The ONNX model ``obs -> action`` of an SB3 PPO/SAC model (see the module doc)."""
    onnx = require("onnx")
    from onnx import TensorProto, helper, numpy_helper

    nodes: list[Any] = []
    inits: list[Any] = []

    def const(name: str, value: Any, dtype: Any = np.float32) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def node(op: str, inputs: list[str], out: str, **attrs: Any) -> str:
        nodes.append(helper.make_node(op, inputs, [out], name=out, **attrs))
        return out

    x = INPUT
    if vec_normalize is not None and getattr(vec_normalize, "norm_obs", True):
        rms = vec_normalize.obs_rms
        # as VecNormalize._normalize_obs: float64 arithmetic on the float32 observation, then cast to float32
        x = node("Cast", [x], "obs_f64", to=TensorProto.DOUBLE)
        x = node("Sub", [x, const("obs_mean", rms.mean, np.float64)], "obs_centered")
        x = node("Div", [x, const("obs_std", np.sqrt(rms.var + vec_normalize.epsilon), np.float64)], "obs_scaled")
        clip = float(vec_normalize.clip_obs)
        x = node("Clip", [x, const("obs_clip_low", -clip, np.float64), const("obs_clip_high", clip, np.float64)],
                 "obs_clipped")
        x = node("Cast", [x], "obs_normalized", to=TensorProto.FLOAT)
    body, head, squash = _mlp_layers(model)
    k = 0
    for layer in [*body, head]:
        kind = type(layer).__name__
        if kind == "Linear":
            w = layer.weight.detach().cpu().numpy().astype(np.float32)
            b = layer.bias.detach().cpu().numpy().astype(np.float32)
            x = node("Gemm", [x, const(f"w{k}", w), const(f"b{k}", b)], f"linear{k}", transB=1)
            k += 1
        else:
            attrs: dict[str, Any] = {}
            if kind == "ELU":
                attrs["alpha"] = float(layer.alpha)
            if kind == "LeakyReLU":
                attrs["alpha"] = float(layer.negative_slope)
            x = node(_ACTIVATIONS[kind], [x], f"act{k}", **attrs)
    low32, high32 = np.asarray(low, np.float32), np.asarray(high, np.float32)
    if squash:
        # SB3's unscale_action, low + (0.5 * (a + 1) * (high - low)), in its float32 order of operations
        x = node("Tanh", [x], "squashed")
        x = node("Add", [x, const("one", 1.0)], "shifted")
        x = node("Mul", [x, const("half", 0.5)], "halved")
        x = node("Mul", [x, const("span", high32 - low32)], "spanned")
        x = node("Add", [x, const("low", low32)], "rescaled")
    # the env's clipping per component (Max/Min broadcast a bound per wheel; opset 17's Clip takes scalars)
    x = node("Max", [x, const("action_low", low32)], "clipped_low")
    node("Min", [x, const("action_high", high32)], OUTPUT)
    n_act = int(low32.size)
    graph = helper.make_graph(
        nodes, "ssap_policy",
        [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, ["batch", n_obs])],
        [helper.make_tensor_value_info(OUTPUT, TensorProto.FLOAT, ["batch", n_act])], inits)
    onnx_model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="ssap",
                                   producer_version="training.export")
    onnx_model.ir_version = 8  # what ONNX Runtime >= 1.14 reads
    onnx.checker.check_model(onnx_model, full_check=True)
    return onnx_model


# ----------------------------------------------------------------------------- export and check


def network_actions(agent: Any, obs: NDArray[np.float32]) -> NDArray[np.float32]:
    """What the SB3 path computes for the network part (the full action of a pure agent)."""
    model_obs = obs if agent.vec_normalize is None else agent.vec_normalize.normalize_obs(obs)
    actions, _ = agent.model.predict(model_obs, deterministic=True)
    return np.asarray(actions, dtype=np.float32)


def session(path: Path) -> Any:
    """An ONNX Runtime session on one thread (one core), sequential execution."""
    ort = require("onnxruntime")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_observations(agent: Any, n: int, seed: int) -> NDArray[np.float32]:
    """``n`` observations the agent itself meets in closed loop (from training.flight's recorder)."""
    from training.flight import record_observations

    return record_observations(agent, n, seed)


def export_agent(name_or_path: str, out: Path, check_observations: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Write policy.onnx, interface.json and interface.md of one agent into ``out``; returns the interface.

    ``check_observations`` closed-loop observations of the SB3 agent are run through the file with
    ONNX Runtime; the largest |difference| of the network's action is recorded (``network.check``)
    and an export beyond 1e-5 fails.
    """
    from training.loading import AGENTS_DIR, load_agent

    onnx = require("onnx")
    require("onnxruntime")
    t0 = time.perf_counter()
    agent: Any = load_agent(name_or_path)  # an SB3 Agent or a GatedAgent
    folder = Path(agent.folder) if agent.folder is not None else Path(name_or_path)
    try:
        name = str(folder.resolve().relative_to(AGENTS_DIR.resolve()))
    except ValueError:
        name = folder.name
    interface = interface_for(agent.card, name)
    env = make_env(interface["env_id"], interface["env_kwargs"])
    gated = interface["gate"] is not None  # two networks and a gate (training.imitation.gated)
    nested = gated and interface["gate"]["inner"] is not None  # and a third inside the inner gate (--inner)
    if gated and hasattr(agent.capture, "model") == nested:
        raise UsageError(f"{name}: its card and its capture part disagree on the inner gate (inner_deg "
                         f"{agent.card.get('inner_deg')!r}); refit it with python -m training.imitation.gated")
    if nested and not (hasattr(agent.capture.slew, "model") and hasattr(agent.capture.capture, "model")):
        raise UsageError(f"{name}: the export takes at most three networks and two gates")
    parts = [("policy.onnx", agent.slew if gated else agent)]
    if gated:
        parts += ([("capture.onnx", agent.capture.slew), ("hold.onnx", agent.capture.capture)] if nested
                  else [("capture.onnx", agent.capture)])
    out.mkdir(parents=True, exist_ok=True)
    for file, part in parts:
        onnx.save_model(build_graph(part.model, part.vec_normalize, interface["observation"]["size"],
                                    env.action_space.low, env.action_space.high), str(out / file))
    obs = _check_observations(agent, check_observations, seed) if check_observations > 0 else None
    worst = math.nan
    if obs is not None:
        runs = {file: session(out / file) for file, _ in parts}
        got = runs["policy.onnx"].run([OUTPUT], {INPUT: obs})[0]
        if gated:  # the action the pair gives: the capture network's inside the gate (the hold's inside the inner)
            inside = agent.inside(obs)
            if inside.any():
                got[inside] = runs["capture.onnx"].run([OUTPUT], {INPUT: obs[inside]})[0]
            if nested:
                held = agent.capture.inside(obs) & inside
                if held.any():
                    got[held] = runs["hold.onnx"].run([OUTPUT], {INPUT: obs[held]})[0]
        theirs = agent.predict(obs)[0] if gated else network_actions(agent, obs)
        worst = float(np.max(np.abs(got - theirs)))
        if not worst <= 1e-5:
            raise AssertionError(f"{name}: ONNX Runtime's actions differ from the SB3 agent's by {worst:.3g} > 1e-5")
    check = {"observations": check_observations, "seed": seed, "max_abs_diff_vs_sb3": worst,
             "what": "closed-loop observations of the SB3 agent; SB3 model.predict(deterministic=True) on "
                     "VecNormalize.normalize_obs against ONNX Runtime on the raw observation"
                     + (" (the pair's action: each network where the gate hands it the state)" if gated else "")}
    sections = [_network_section(part, out / file, interface, check) for file, part in parts]
    interface["network"] = sections[0]
    if gated:
        interface["network"]["output_is"] = "the env action outside the gate (the slew network)"
        interface["gate"]["network"] = {**sections[1], "output_is": "the env action inside the gate (the capture "
                                                                    "network)"}
        if nested:
            interface["gate"]["inner"]["network"] = {**sections[2], "output_is": "the env action inside the inner "
                                                                                 "gate (the hold network)"}
    interface["export_s"] = round(time.perf_counter() - t0, 2)
    import onnxruntime

    interface["versions"] = {"onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                             **{k: v for k, v in (agent.card.get("versions") or {}).items()
                                if k in ("stable_baselines3", "torch")}}
    (out / "interface.json").write_text(json.dumps(interface, indent=2) + "\n")
    (out / "interface.md").write_text(interface_markdown(interface))
    return interface


def _network_section(part: Any, path: Path, interface: dict[str, Any], check: dict[str, Any]) -> dict[str, Any]:
    """interface.json's description of one exported network file."""
    vn = part.vec_normalize
    return {
        "file": path.name, "sha256": _sha256(path), "opset": OPSET,
        "input": {"name": INPUT, "shape": ["batch", interface["observation"]["size"]], "dtype": "float32"},
        "output": {"name": OUTPUT, "shape": ["batch", 2], "dtype": "float32"},
        "folded": [
            *(["observation normalization clip((obs - mean) / sqrt(var + eps), +-clip_obs), in float64 as SB3's "
               "VecNormalize, then float32"] if vn is not None else []),
            "deterministic actor: " + ("tanh-squashed Gaussian mean, rescaled to the action bounds"
                                       if interface["algo"] == "sac" else "Gaussian mean"),
            "action clipping to the env's bounds",
        ],
        "normalization": None if vn is None else {
            "mean": np.asarray(vn.obs_rms.mean).tolist(), "std": np.sqrt(vn.obs_rms.var + vn.epsilon).tolist(),
            "clip": float(vn.clip_obs)},
        "output_is": "the env action" if interface["residual"] is None else
                     "the residual correction a_network (add the analytic part: see residual)",
        "check": check,
    }


def interface_markdown(i: dict[str, Any]) -> str:
    """A Markdown summary of an interface (beside interface.json, and in the model cards)."""
    from baselines.reporting import markdown_table

    def si(f: dict[str, Any]) -> str:
        if f.get("symlog"):
            return f"symlog, x0 = {f['symlog']['x0']:g}, x_max = {f['symlog']['x_max']:.4g}"
        v = f["si_per_unit"]
        return ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else f"{v:.4g}"

    rows = [[f"{f['index'][0]}" if f["size"] == 1 else f"{f['index'][0]}-{f['index'][1]}", f"`{f['name']}`",
             f["description"], f["unit"], f"{f['scaling']} ({si(f)})", f"[{f['low']:g}, {f['high']:g}]"]
            for f in i["observation"]["fields"]]
    a = i["action"]
    lines = [f"# `{i['agent']}`: interface of policy.onnx", "",
             f"Env `{i['env_id']}` with keywords `{json.dumps(i['env_kwargs'])}`; one call per control period of "
             f"{i['control_period_s']:g} s, episodes truncated after {i['time_limit_s']:g} s "
             f"({i['max_episode_steps']} steps).", ""]
    if "network" in i:
        n = i["network"]
        lines += [f"Input `{n['input']['name']}` float32 {n['input']['shape']}, the raw observation; output "
                  f"`{n['output']['name']}` float32 {n['output']['shape']}, {n['output_is']}. Folded in: "
                  + "; ".join(n["folded"]) + f". ONNX opset {n['opset']}, sha256 `{n['sha256']}`.", ""]
    lines += [f"Observation ({i['observation']['layout']} layout, {i['observation']['size']} float32):", "",
              markdown_table(["index", "field", "quantity", "unit", "scaling (SI per unit here)", "bound"], rows), "",
              f"Action ({a['mode']} mode, float32 in [{min(a['low']):g}, {max(a['high']):g}], a_i for wheel e_i, "
              f"i = 1, 2): {a['meaning']} ({a['components'][0]['si_per_unit']:.4g} {a['components'][0]['unit']} per "
              "unit).", ""]
    g = i.get("gate")
    if g is not None:
        sha = g.get("network", {}).get("sha256")
        lines += [("**Gated networks**: three, `policy.onnx` (the slew), `hold.onnx` (inside the inner gate) and "
                   if g.get("inner") else "**Gated pair**: two networks, `policy.onnx` (the slew) and ")
                  + "`capture.onnx` (the capture"
                  + (f", sha256 `{sha}`" if sha else "") + f"; same input and output); the env takes "
                  f"`{g['env_action']}`, {g['theta']}, capture_deg = {g['capture_deg']:g}. One network call per "
                  "step; no state.", ""]
    if i["residual"] is not None:
        r = i["residual"]
        lines += [f"**Residual agent**: the network gives a correction; the env takes `{r['env_action']}` with "
                  f"`a_analytic` from {r['analytic']}, and s = {r['s']} (residual_scale {r['residual_scale']:g}, "
                  f"gate {r['gate_deg']:g} deg).", ""]
    return "\n".join(lines)


def _resolve_names(agents: list[str]) -> list[str]:
    names = shipped_agents()
    if agents == ["all"]:
        return names
    for a in agents:
        if a not in names and not (Path(a) / "card.json").is_file():
            raise UsageError(f"AGENT: {a!r} is neither a shipped agent nor a run folder with a card.json "
                             f"(allowed: all, {', '.join(names)}, or a folder)")
    return agents


def run(argv: list[str] | None = None) -> int:
    """The command without the error handling of :func:`main`."""
    parser = argparse.ArgumentParser(prog="python -m training.export", description=__doc__.splitlines()[0])
    parser.add_argument("agents", nargs="+", metavar="AGENT",
                        help="shipped agent name, run folder, or 'all' (every shipped agent, into OUT/<name>)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--check-observations", type=int, default=1000, metavar="N",
                        help="closed-loop observations checked against the SB3 agent (default 1000; 0: none)")
    args = parser.parse_args(argv)
    agents = _resolve_names(args.agents)
    if args.check_observations < 0:
        raise UsageError(f"--check-observations must be an integer >= 0, got {args.check_observations}")
    many = len(agents) > 1 or args.agents == ["all"]
    for a in agents:
        out = args.out / a if many else args.out
        i = export_agent(a, out, args.check_observations)
        checked = (f"max |action - SB3| {i['network']['check']['max_abs_diff_vs_sb3']:.2g} over "
                   f"{args.check_observations} observations" if args.check_observations else "not checked")
        print(f"{i['agent']}: {out}/policy.onnx in {i['export_s']:.1f} s, {checked}")
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        return run(argv)
    except (UsageError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
