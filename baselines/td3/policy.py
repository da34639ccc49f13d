"""Policies as files: small MLPs stored as safetensors weights plus a JSON manifest.

Why not SB3's ``model.save`` zip: loading it runs ``pickle`` (arbitrary code from a file).
A soarbench policy is two files side by side:

* ``NAME.safetensors`` — the tensors only (``safetensors.torch``), float32, names ``layers.<i>.weight``
  and ``layers.<i>.bias`` of an ``nn.Sequential`` of ``Linear`` layers and activations;
* ``NAME.json`` — the manifest: what the network is (architecture, every tensor's shape), what it reads
  and writes (observation and action spec with units, torque scale k, command ranges in rad), how it was
  made (training configuration, seed, fidelity, training-curve summary, soarbench version) and the
  SHA-256 of the weights file.

Loading (:func:`load_network`) never unpickles: it reads the manifest, builds the ``nn.Module`` from the
manifest's architecture, reads the weights file's bytes, refuses them unless they are the exact bytes
the manifest names (size and SHA-256) and parse as safetensors, and only then fills the module with
``safetensors.torch.load`` (a pure parser of a JSON header + raw little-endian buffers). Every refusal
is one ``ValueError`` line naming the file and the reason: a tampered file (hash mismatch), a truncated
file, a pickle or zip archive posing as weights, a manifest that does not match the tensors.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import safetensors
import safetensors.torch
import torch
from torch import nn

import soarbench
from soarbench.command_box import PITCH_MAX, PITCH_MIN, ROLL_LIMIT, TORQUE_SCALE, action_to_command

FORMAT = "soarbench-policy"
FORMAT_VERSION = 1
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}
# "clip": clamp to [-1, 1] (nn.Hardtanh), what SB3's predict does to PPO's unsquashed Gaussian mean
OUTPUT_ACTIVATIONS = ("tanh", "clip", "none")
BOUNDED_OUTPUTS = ("tanh", "clip")
# the actors ActorPolicy flies: the deterministic policy of an SB3 algorithm as a plain MLP
ACTOR_KINDS = ("td3-actor", "sac-actor", "ppo-actor")
# a weights file name in a manifest: a plain file name next to the manifest, never a path elsewhere
_WEIGHTS_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*\.safetensors$")
_MAX_HIDDEN = 4096  # refuse absurd manifests before allocating anything


class PolicyFileError(ValueError):
    """A policy file or manifest was refused; the message is one line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


@dataclass(frozen=True)
class MLPSpec:
    """Architecture of an MLP: ``input_dim -> hidden... -> output_dim``.

    ``activation`` follows each hidden layer; ``output_activation`` ("tanh", "clip" to [-1, 1], or "none")
    the last one. SB3's TD3 actor is ``MLPSpec(2, (64, 64), 2, "relu", "tanh")`` (``create_mlp`` with
    squash_output); SAC's deterministic actor (tanh of the Gaussian's mean) ``MLPSpec(2, (256, 256), 2,
    "relu", "tanh")``; PPO's (its mean action, clipped to the action box) ``MLPSpec(2, (64, 64), 2, "tanh",
    "clip")``.
    """

    input_dim: int
    hidden: tuple[int, ...]
    output_dim: int
    activation: str = "relu"
    output_activation: str = "tanh"

    def tensor_shapes(self) -> dict[str, list[int]]:
        """Tensor name -> shape, in the layout :func:`build_mlp` produces."""
        sizes = [self.input_dim, *self.hidden, self.output_dim]
        shapes: dict[str, list[int]] = {}
        for j in range(len(sizes) - 1):
            index = 2 * j  # Linear, activation, Linear, activation, ...
            shapes[f"layers.{index}.weight"] = [sizes[j + 1], sizes[j]]
            shapes[f"layers.{index}.bias"] = [sizes[j + 1]]
        return shapes

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "mlp", "input_dim": self.input_dim, "hidden": list(self.hidden),
            "output_dim": self.output_dim, "activation": self.activation,
            "output_activation": self.output_activation, "tensors": self.tensor_shapes(),
        }

    @classmethod
    def from_dict(cls, data: Any, where: str) -> MLPSpec:
        """Parse and check a manifest's ``architecture``; a bad one raises :class:`PolicyFileError`."""
        if not isinstance(data, Mapping) or data.get("type") != "mlp":
            raise PolicyFileError(f"{where}: architecture must be an object with type 'mlp'")

        def dim(value: Any, name: str) -> int:
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= _MAX_HIDDEN:
                raise PolicyFileError(f"{where}: architecture.{name} must be an integer in "
                                      f"[1, {_MAX_HIDDEN}], got {value!r}")
            return value

        hidden = data.get("hidden")
        if not isinstance(hidden, list) or not 1 <= len(hidden) <= 8:
            raise PolicyFileError(f"{where}: architecture.hidden must be a list of 1-8 layer sizes")
        spec = cls(dim(data.get("input_dim"), "input_dim"),
                   tuple(dim(h, f"hidden[{i}]") for i, h in enumerate(hidden)),
                   dim(data.get("output_dim"), "output_dim"),
                   str(data.get("activation")), str(data.get("output_activation")))
        if spec.activation not in ACTIVATIONS:
            raise PolicyFileError(f"{where}: architecture.activation must be one of {sorted(ACTIVATIONS)}, "
                                  f"got {spec.activation!r}")
        if spec.output_activation not in OUTPUT_ACTIVATIONS:
            raise PolicyFileError(f"{where}: architecture.output_activation must be one of "
                                  f"{list(OUTPUT_ACTIVATIONS)}, got {spec.output_activation!r}")
        if "tensors" in data and data["tensors"] != spec.tensor_shapes():
            raise PolicyFileError(f"{where}: architecture.tensors disagree with its layer sizes")
        return spec


class MLP(nn.Module):
    """``Linear, act, Linear, act, ..., Linear[, tanh | clip]`` in one ``layers`` Sequential."""

    def __init__(self, spec: MLPSpec) -> None:
        super().__init__()
        sizes = [spec.input_dim, *spec.hidden, spec.output_dim]
        layers: list[nn.Module] = []
        for j in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[j], sizes[j + 1]))
            if j < len(sizes) - 2:
                layers.append(ACTIVATIONS[spec.activation]())
            elif spec.output_activation == "tanh":
                layers.append(nn.Tanh())
            elif spec.output_activation == "clip":
                layers.append(nn.Hardtanh(-1.0, 1.0))
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


def build_mlp(spec: MLPSpec) -> MLP:
    """The module for ``spec``, float32, in eval mode."""
    return MLP(spec).float().eval()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def manifest_path_for(path: str | Path) -> Path:
    """``x.json`` for ``x``, ``x.json`` or ``x.safetensors``."""
    path = Path(path)
    if path.suffix in (".json", ".safetensors"):
        return path.with_suffix(".json")
    return path.with_name(path.name + ".json")


def save_network(module: nn.Module, spec: MLPSpec, path: str | Path, kind: str,
                 manifest: Mapping[str, Any]) -> Path:
    """Write ``path``.safetensors and ``path``.json; returns the manifest path.

    Args:
        module: a module laid out as :func:`build_mlp` builds it (``layers.<i>.weight``/``bias``).
        spec: its architecture (checked against the module's tensors).
        path: the stem, or either file's name.
        kind: what the network is, e.g. "td3-actor" or "correction-k"; loading can demand a kind.
        manifest: the rest of the manifest (observation/action spec, training record, ...); JSON-ready.
    """
    manifest_path = manifest_path_for(path)
    weights_path = manifest_path.with_suffix(".safetensors")
    state = {name: tensor.detach().to(torch.float32).contiguous().clone()
             for name, tensor in module.state_dict().items()}
    shapes = {name: list(t.shape) for name, t in state.items()}
    if shapes != spec.tensor_shapes():
        raise PolicyFileError(f"{manifest_path}: module tensors {shapes} do not match the architecture")
    manifest_path.parent.mkdir(parents=True, exist_ok=True)
    # one metadata key: safetensors writes a metadata map in arbitrary order, and the file's bytes
    # (hence its SHA-256, hence the controller version) must depend on the weights alone
    safetensors.torch.save_file(state, str(weights_path), metadata={"format": f"{FORMAT}/{kind}"})
    weights_path.chmod(0o644)  # safetensors writes owner-only files; these are shipped, readable files
    data = weights_path.read_bytes()
    document = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
        "weights": weights_path.name, "weights_sha256": sha256_bytes(data), "weights_bytes": len(data),
        "architecture": spec.to_dict(),
        **{k: v for k, v in manifest.items() if k not in _RESERVED},
        "soarbench_version": soarbench.__version__,
    }
    manifest_path.write_text(json.dumps(document, indent=2, sort_keys=False, allow_nan=False) + "\n")
    return manifest_path


_RESERVED = ("format", "format_version", "kind", "weights", "weights_sha256", "weights_bytes", "architecture",
             "soarbench_version")


@dataclass(frozen=True)
class LoadedNetwork:
    """A network read from disk: the module (eval mode), its spec, its manifest and its weights hash."""

    module: nn.Module
    spec: MLPSpec
    manifest: dict[str, Any]
    sha256: str
    path: Path

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        """Rows of inputs (n, input_dim) -> rows of outputs (n, output_dim), float32 arithmetic."""
        x = torch.as_tensor(np.asarray(inputs, dtype=np.float32).reshape(-1, self.spec.input_dim))
        with torch.no_grad():
            return self.module(x).numpy().astype(np.float64)


def _sniff_archive(data: bytes) -> str | None:
    """What a byte string that is *not* safetensors looks like, if it looks like a pickle or zip."""
    if data[:1] == b"\x80" and len(data) > 1 and data[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        return "a pickle stream"
    if data[:4] == b"PK\x03\x04":
        return "a zip archive (torch.save / SB3 .zip, which unpickles on load)"
    return None


_MAX_MANIFEST_BYTES = 1_000_000  # a manifest is a few KB; a larger one is not ours


def load_network(path: str | Path, kind: str | None = None) -> LoadedNetwork:
    """Load a network saved by :func:`save_network`, refusing anything that is not exactly that.

    Args:
        path: the manifest (``.json``), the weights (``.safetensors``) or their common stem.
        kind: if given, the manifest's ``kind`` must equal it.

    Raises:
        PolicyFileError (a ValueError, one line): missing/invalid manifest, wrong format or kind, a
        weights name that is not a plain sibling file name, a truncated or oversized weights file, a
        pickle/zip posing as weights, a SHA-256 mismatch (tampered file), weights that do not parse as
        safetensors, or tensors whose names, shapes or dtype disagree with the architecture, or that
        are not finite.
    """
    manifest_path = manifest_path_for(path)
    manifest = _read_manifest(manifest_path, kind)
    spec = MLPSpec.from_dict(manifest.get("architecture"), str(manifest_path))
    weights_path = manifest_path.with_name(manifest["weights"])
    tensors, actual_hash = _read_weights(weights_path, manifest["weights_sha256"], manifest.get("weights_bytes"))
    _check_tensors(weights_path, spec, tensors)
    module = build_mlp(spec)
    module.load_state_dict(tensors, strict=True)
    return LoadedNetwork(module, spec, manifest, actual_hash, manifest_path)


def _read_manifest(manifest_path: Path, kind: str | None) -> dict[str, Any]:
    """The manifest at ``manifest_path`` as a dict, refused (:class:`PolicyFileError`) unless it is a
    bounded JSON object of this format and version (and ``kind``, if given), naming a plain sibling
    weights file and a SHA-256 of 64 lowercase hex digits."""
    if not manifest_path.is_file():
        raise PolicyFileError(f"{manifest_path}: no policy manifest here")
    if manifest_path.stat().st_size > _MAX_MANIFEST_BYTES:
        raise PolicyFileError(f"{manifest_path}: the manifest is {manifest_path.stat().st_size:,} bytes, over the"
                              f" limit of {_MAX_MANIFEST_BYTES:,}")
    try:
        manifest = json.loads(manifest_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PolicyFileError(f"{manifest_path}: the manifest is not valid JSON ({error})") from None
    except RecursionError:
        raise PolicyFileError(f"{manifest_path}: the manifest's JSON is nested too deeply") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise PolicyFileError(f"{manifest_path}: not a {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise PolicyFileError(f"{manifest_path}: format_version {manifest.get('format_version')!r} is not "
                              f"supported (this soarbench reads {FORMAT_VERSION})")
    if kind is not None and manifest.get("kind") != kind:
        raise PolicyFileError(f"{manifest_path}: holds a {manifest.get('kind')!r} network, expected {kind!r}")
    name = manifest.get("weights")
    if not isinstance(name, str) or not _WEIGHTS_NAME.match(name):
        raise PolicyFileError(f"{manifest_path}: 'weights' must be a plain .safetensors file name next to "
                              f"the manifest, got {name!r}")
    expected_hash = manifest.get("weights_sha256")
    if not (isinstance(expected_hash, str) and re.fullmatch(r"[0-9a-f]{64}", expected_hash)):
        raise PolicyFileError(f"{manifest_path}: 'weights_sha256' must be 64 lowercase hex digits")
    return manifest


def _read_weights(weights_path: Path, expected_hash: str, expected_size: object) -> tuple[dict[str, torch.Tensor], str]:
    """(the tensors of ``weights_path``, its SHA-256), read once, so the bytes hashed are the bytes parsed;
    refused unless the file is not an archive, not shorter than ``expected_size`` (when an int), has the
    SHA-256 ``expected_hash`` and parses as safetensors."""
    if not weights_path.is_file():
        raise PolicyFileError(f"{weights_path}: weights file missing")
    data = weights_path.read_bytes()
    archive = _sniff_archive(data)
    if archive is not None:
        raise PolicyFileError(f"{weights_path}: is {archive}, not safetensors; refusing to load it")
    if isinstance(expected_size, int) and len(data) < expected_size:
        raise PolicyFileError(f"{weights_path}: truncated ({len(data)} of {expected_size} bytes)")
    actual_hash = sha256_bytes(data)
    if actual_hash != expected_hash:
        raise PolicyFileError(f"{weights_path}: SHA-256 {actual_hash[:12]}... does not match the manifest's "
                              f"{expected_hash[:12]}... (file modified or replaced); refusing to load it")
    try:
        tensors = safetensors.torch.load(data)
    except (safetensors.SafetensorError, ValueError, RuntimeError, OverflowError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise PolicyFileError(f"{weights_path}: not a valid safetensors file ({first})") from None
    return tensors, actual_hash


def _check_tensors(weights_path: Path, spec: MLPSpec, tensors: dict[str, torch.Tensor]) -> None:
    """Refuse ``tensors`` unless their names and shapes are those of ``spec`` and each is finite float32."""
    expected = spec.tensor_shapes()
    found = {k: list(v.shape) for k, v in tensors.items()}
    if found != expected:
        missing = sorted(set(expected) - set(found))
        extra = sorted(set(found) - set(expected))
        wrong = sorted(k for k in set(expected) & set(found) if expected[k] != found[k])
        raise PolicyFileError(f"{weights_path}: tensors do not match the manifest's architecture "
                              f"(missing {missing}, unexpected {extra}, wrong shape {wrong})")
    for key, tensor in tensors.items():
        if tensor.dtype != torch.float32:
            raise PolicyFileError(f"{weights_path}: tensor {key} is {tensor.dtype}, expected float32")
        if not bool(torch.isfinite(tensor).all()):
            raise PolicyFileError(f"{weights_path}: tensor {key} holds NaN or inf")


# --------------------------------------------------------------------------------------------------
# the TD3 actor: observation and action spec, and the policy as a function of [tau, w]


def observation_spec(torque_scale: float = TORQUE_SCALE) -> dict[str, Any]:
    """The actor's input, as the manifest records it [P]."""
    return {
        "names": ["tau", "w"], "units": ["m/s", "m/s"], "dtype": "float32",
        "torque_scale_k": float(torque_scale),
        "definition": "tau = k (w_L - w_R), w_L/w_R the updraft at the left/right wing tip; "
                      "w the updraft at the glider (Aerospace 10(10):895 Sec. 3.1.4) [P]",
    }


def action_spec() -> dict[str, Any]:
    """The actor's output and its mapping to commands in rad (soarbench.env.action_to_command) [C]."""
    return {
        "names": ["pitch", "roll"], "network_range": [-1.0, 1.0],
        "mapping": "linear: theta_cmd = pitch_min + (a0 + 1)/2 (pitch_max - pitch_min); "
                   "phi_cmd = a1 roll_limit",
        "pitch_cmd_rad": [PITCH_MIN, PITCH_MAX], "roll_cmd_rad": [-ROLL_LIMIT, ROLL_LIMIT],
    }


def _check_spec(manifest: Mapping[str, Any], where: Path) -> float:
    """Check an actor manifest's observation/action spec against this soarbench; returns k."""
    obs = manifest.get("observation")
    if not isinstance(obs, Mapping) or obs.get("names") != ["tau", "w"]:
        raise PolicyFileError(f"{where}: observation spec must name ['tau', 'w']")
    k = obs.get("torque_scale_k")
    if not isinstance(k, int | float) or isinstance(k, bool) or not (math.isfinite(k) and k > 0):
        raise PolicyFileError(f"{where}: observation.torque_scale_k must be a positive number, got {k!r}")
    act = manifest.get("action")
    mine = action_spec()
    if not isinstance(act, Mapping):
        raise PolicyFileError(f"{where}: action must be an object (the action spec), got {type(act).__name__}")
    for key in ("pitch_cmd_rad", "roll_cmd_rad"):
        given = act.get(key)
        if not (isinstance(given, list) and len(given) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in given)):
            raise PolicyFileError(f"{where}: action.{key} must be a list of two numbers (rad), got {given!r:.60}")
    if any(not np.allclose(act[key], mine[key], rtol=0, atol=1e-12) for key in ("pitch_cmd_rad", "roll_cmd_rad")):
        raise PolicyFileError(f"{where}: action ranges differ from this soarbench's "
                              f"(pitch {mine['pitch_cmd_rad']}, roll {mine['roll_cmd_rad']} rad)")
    return float(k)


class ActorPolicy:
    """A deterministic actor loaded from file (TD3's, or SAC's / PPO's, :data:`ACTOR_KINDS`), as a function
    of the observation [tau, w].

    ``policy_map(tau, w)`` is the policy the paper draws in its Fig. 7: commands in rad for any arrays
    of tau (the agent's input, k-scaled, m/s) and w (m/s).
    """

    def __init__(self, network: LoadedNetwork) -> None:
        kind = network.manifest.get("kind")
        if network.spec.input_dim != 2 or network.spec.output_dim != 2:
            raise PolicyFileError(f"{network.path}: a {kind} maps 2 observations to 2 actions, "
                                  f"got {network.spec.input_dim} -> {network.spec.output_dim}")
        needed = ("tanh",) if kind == "td3-actor" else BOUNDED_OUTPUTS
        if network.spec.output_activation not in needed:
            raise PolicyFileError(f"{network.path}: a {kind} ends in {' or '.join(needed)} (actions in [-1, 1]),"
                                  f" got {network.spec.output_activation!r}")
        self.network = network
        self.torque_scale = _check_spec(network.manifest, network.path)
        self.sha256 = network.sha256

    @classmethod
    def load(cls, path: str | Path, kind: str | None = "td3-actor") -> ActorPolicy:
        """The actor at ``path``; its manifest's ``kind`` must be ``kind`` (one of :data:`ACTOR_KINDS`; None:
        any of them)."""
        if kind is not None and kind not in ACTOR_KINDS:
            raise ValueError(f"kind must be one of {', '.join(ACTOR_KINDS)}, got {kind!r}")
        network = load_network(path, kind=kind)
        if network.manifest.get("kind") not in ACTOR_KINDS:
            raise PolicyFileError(f"{network.path}: holds a {network.manifest.get('kind')!r} network, expected an"
                                  f" actor ({', '.join(ACTOR_KINDS)})")
        return cls(network)

    @property
    def manifest(self) -> dict[str, Any]:
        return self.network.manifest

    def actions(self, tau: Any, w: Any) -> np.ndarray:
        """Network actions in [-1, 1], shape (..., 2), for broadcastable arrays tau, w."""
        tau, w = np.broadcast_arrays(np.asarray(tau, dtype=np.float64), np.asarray(w, dtype=np.float64))
        rows = np.stack([tau.ravel(), w.ravel()], axis=1).astype(np.float32)  # float32 as the env gives
        return self.network(rows).reshape(*tau.shape, 2)

    def policy_map(self, tau: Any, w: Any) -> tuple[np.ndarray, np.ndarray]:
        """(theta_cmd, phi_cmd) in rad, arrays of the broadcast shape of ``tau`` and ``w``."""
        a = self.actions(tau, w)
        shape = a.shape[:-1]
        commands = action_to_command(a.reshape(-1, 2).T)
        return commands[0].reshape(shape), commands[1].reshape(shape)


def sequence_stats(values: Sequence[float]) -> dict[str, float]:
    """min/mean/max of a non-empty sequence, for manifests (JSON-ready floats)."""
    arr = np.asarray(values, dtype=float)
    return {"min": float(arr.min()), "mean": float(arr.mean()), "max": float(arr.max())}
