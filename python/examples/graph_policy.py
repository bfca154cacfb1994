"""A graph policy in PyTorch Geometric over ganglion's joint graph, in a few lines.

    python python/examples/graph_policy.py

env.unwrapped.graph gives the nodes (type, actuator, slice of the flat observation) and the
edges; this builds a PyG `Data` per observation batch and a small message-passing policy
whose per-joint outputs are the action means. Needs torch and torch_geometric.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch_geometric.nn import GCNConv

import ganglion

env = ganglion.make("pr2")
g = env.unwrapped.graph
nodes = g["nodes"]
width = max(n["obs_slice"][1] - n["obs_slice"][0] for n in nodes)
# Both directions of every body edge.
edge_index = torch.tensor([[a for a, b in g["edges"]] + [b for a, b in g["edges"]],
                           [b for a, b in g["edges"]] + [a for a, b in g["edges"]]])
actuated = [i for i, n in enumerate(nodes) if n["actuator"] is not None]
order = torch.tensor([nodes[i]["actuator"] for i in actuated]).argsort()


def node_features(obs: np.ndarray) -> torch.Tensor:
    """(nodes, width): each node's observation slice, zero-padded to one width."""
    x = torch.zeros(len(nodes), width)
    for i, n in enumerate(nodes):
        s, e = n["obs_slice"]
        x[i, : e - s] = torch.as_tensor(obs[s:e])
    return x


class GraphPolicy(nn.Module):
    def __init__(self, k: int = 32):
        super().__init__()
        self.enc = nn.Linear(width, k)
        self.conv1, self.conv2 = GCNConv(k, k), GCNConv(k, k)
        self.head = nn.Linear(k, 1)  # one action mean per actuated joint node

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.tanh(self.enc(x))
        h = torch.tanh(self.conv1(h, edge_index))
        h = torch.tanh(self.conv2(h, edge_index))
        return self.head(h[actuated]).squeeze(-1)[order]


policy = GraphPolicy()
obs, _ = env.reset(seed=0)
for _ in range(5):
    with torch.no_grad():
        action = policy(node_features(obs)).numpy()
    obs, reward, *_ = env.step(action)
print(f"{len(nodes)} nodes, {len(g['edges'])} edges, action {action.round(3)}, reward {reward:.3f}")
