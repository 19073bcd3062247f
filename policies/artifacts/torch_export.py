"""D3QL networks exported for other runtimes: TorchScript and ONNX.

Both exports take the paper's raw state and give the Q-value of every speed level:

    input  `state`:    float32 (n, 3), rows (cell c, location l, energy e), e ≥ 1
    output `q_values`: float32 (n, A); the speed level to fly is the argmax of a row

The input scaling to [−1, 1] (`policies.learn.d3ql.normalised_inputs`) is part of the exported graph,
so the runtime needs nothing but the file. The greedy actions of an export equal the artifact's
table on every decision state (checked by the tests). For a companion without torch or ONNX
runtime, the table export (`policies.artifacts.table_policy`) flies the same policy with numpy alone.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from policies.artifacts.artifact import ArtifactError, PolicyArtifact
from policies.learn.d3ql import DuelingQNetwork, network_from_weights
from policies.world.scenario import Scenario


class RawStateQ(nn.Module):
    """(c, l, e) as they are → Q-values, with the network's input scaling built in."""

    scale: torch.Tensor

    def __init__(self, network: DuelingQNetwork, scenario: Scenario) -> None:
        super().__init__()
        self.network = network
        scale = [2.0 / max(scenario.N - 1, 1), 2.0 / max(scenario.L - 1, 1), 2.0 / scenario.E]
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        q: torch.Tensor = self.network(state * self.scale - 1.0)
        return q


def exported_module(artifact: PolicyArtifact) -> RawStateQ:
    """The artifact's network wrapped for export; refuses artifacts without network weights."""
    if not artifact.weights:
        raise ArtifactError(
            f"{artifact.path}: algorithm {artifact.algorithm!r} has no network weights to export; "
            "use --format table"
        )
    assert artifact.scenario is not None
    try:
        network = network_from_weights(artifact.weights, artifact.scenario.A)
    except (KeyError, RuntimeError) as exc:
        raise ArtifactError(f"{artifact.path}: the weights are not a D3QL network ({exc})") from None
    return RawStateQ(network, artifact.scenario).eval()


def example_states(scenario: Scenario) -> torch.Tensor:
    return torch.tensor([[0.0, 0.0, float(scenario.E)], [scenario.N - 1.0, scenario.L - 1.0, 1.0]])


def write_torchscript(artifact: PolicyArtifact, out: str | Path) -> Path:
    """A TorchScript file (`torch.jit.load(path)(state) -> q_values`)."""
    module = exported_module(artifact)
    assert artifact.scenario is not None
    with torch.no_grad():
        traced = torch.jit.trace(module, (example_states(artifact.scenario),))  # type: ignore[no-untyped-call]
    path = Path(out)
    traced.save(str(path))
    return path


def write_onnx(artifact: PolicyArtifact, out: str | Path) -> Path:
    """An ONNX model with input `state` (n, 3) and output `q_values` (n, A), n free."""
    try:
        import onnx  # noqa: F401 (torch's exporter needs it; say so plainly when it is missing)
    except ImportError:
        raise ArtifactError(
            "ONNX export needs the 'onnx' and 'onnxscript' packages: "
            "pip install -e '.[dev]' (or pip install onnx onnxscript)"
        ) from None
    module = exported_module(artifact)
    assert artifact.scenario is not None
    path = Path(out)
    batch = torch.export.Dim("batch", min=1)
    torch.onnx.export(
        module,
        (example_states(artifact.scenario),),
        str(path),
        input_names=["state"],
        output_names=["q_values"],
        dynamic_shapes=({0: batch},),
        dynamo=True,
        external_data=False,  # one self-contained file: the weights are a few kilobytes
        verbose=False,
    )
    return path
