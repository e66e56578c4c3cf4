"""Q networks: CNN encoder over the map stack + goal vector, twin heads (layer 3).

Hidden layers use ReLU, outputs are linear (paper). Each twin has its own
encoder so the two estimates are independent (the min over them is the
conservative value).
"""
from __future__ import annotations

import torch
from torch import nn

from learned.spec import ActionSpace, CQLConfig, ObservationSpec

__all__ = ["QNetwork", "TwinQ", "build_inputs"]


def build_inputs(maps: torch.Tensor, goal_r: torch.Tensor, spec: ObservationSpec,
                 map_mean: torch.Tensor, map_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Network inputs from stored frames.

    Args:
        maps: ``(B, C, n, n)`` stored channels (float16/32).
        goal_r: ``(B, 2)`` goal in the robot frame, m.
        map_mean, map_std: ``(C,)`` per-channel normalization statistics.
    Returns:
        ``(B, C[+1], n, n)`` CNN input (goal map appended when ``spec.goal_channel``),
        ``(B, 3)`` vector ``(g_x, g_y, |g|) / goal_scale_m``.
    """
    x = (maps.float() - map_mean.view(1, -1, 1, 1)) / map_std.view(1, -1, 1, 1)
    if spec.goal_channel:
        n, r = spec.crop_cells, spec.crop_resolution_m
        c = (torch.arange(n, dtype=torch.float32) + 0.5 - 0.5 * n) * r
        u = c.view(1, n, 1)
        w = c.view(1, 1, n)
        d = torch.sqrt((u - goal_r[:, 0].view(-1, 1, 1)) ** 2 + (w - goal_r[:, 1].view(-1, 1, 1)) ** 2)
        d = d / d.flatten(1).amax(1).clamp_min(1e-9).view(-1, 1, 1)
        x = torch.cat([x, d.unsqueeze(1)], dim=1)
    dist = torch.linalg.vector_norm(goal_r, dim=1, keepdim=True)
    vec = torch.cat([goal_r, dist], dim=1) / spec.goal_scale_m
    return x, vec


class QNetwork(nn.Module):
    """One Q estimate. ``encode`` once per state, then ``q`` for any number of actions."""

    def __init__(self, spec: ObservationSpec, cfg: CQLConfig):
        super().__init__()
        self.mode = cfg.action_mode
        layers: list[nn.Module] = []
        cin = spec.n_cnn_channels
        size = spec.crop_cells
        for k, cout in enumerate(cfg.conv_channels):
            layers += [nn.Conv2d(cin, cout, kernel_size=5 if k == 0 else 3, stride=2,
                                 padding=2 if k == 0 else 1), nn.ReLU()]
            cin = cout
            size = (size + 1) // 2
        self.conv = nn.Sequential(*layers, nn.Flatten())
        self.fc = nn.Sequential(nn.Linear(cin * size * size + spec.n_vector, cfg.hidden), nn.ReLU())
        n_out = cfg.action_space.n_v * cfg.action_space.n_omega
        if self.mode == "continuous":
            self.head = nn.Sequential(nn.Linear(cfg.hidden + 2, cfg.hidden), nn.ReLU(),
                                      nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, 1))
        else:
            self.head = nn.Sequential(nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, n_out))

    def encode(self, x: torch.Tensor, vec: torch.Tensor) -> torch.Tensor:
        """``(B, hidden)`` state features."""
        return self.fc(torch.cat([self.conv(x), vec], dim=1))

    def q(self, z: torch.Tensor, a_norm: torch.Tensor | None = None, a_index: torch.Tensor | None = None) -> torch.Tensor:
        """Q values ``(B, N)`` for actions ``a_norm`` ``(B, N, 2)`` in [-1, 1]² (continuous)
        or grid indices ``a_index`` ``(B, N)`` (discrete)."""
        if self.mode == "continuous":
            B, N, _ = a_norm.shape
            zz = z.unsqueeze(1).expand(B, N, z.shape[1])
            return self.head(torch.cat([zz, a_norm], dim=2)).squeeze(2)
        return torch.gather(self.head(z), 1, a_index)

    def q_all(self, z: torch.Tensor) -> torch.Tensor:
        """Discrete mode: ``(B, K)`` Q of every grid action."""
        return self.head(z)


class TwinQ(nn.Module):
    """Two independent :class:`QNetwork` s."""

    def __init__(self, spec: ObservationSpec, cfg: CQLConfig):
        super().__init__()
        self.q1 = QNetwork(spec, cfg)
        self.q2 = QNetwork(spec, cfg)

    def nets(self) -> tuple[QNetwork, QNetwork]:
        return self.q1, self.q2
