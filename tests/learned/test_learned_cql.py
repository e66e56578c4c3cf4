"""CQL loss pieces on hand-checkable cases, and the regularizer's effect on OOD actions."""
import math

import numpy as np
import pytest
import torch

from learned.cql import cql_regularizer, logsumexp_discrete, logsumexp_sampled, td_target


def test_logsumexp_discrete_hand_case():
    q = torch.tensor([[0.0, 0.0], [1.0, 3.0]])
    out = logsumexp_discrete(q)
    assert out[0].item() == pytest.approx(math.log(2.0))
    assert out[1].item() == pytest.approx(math.log(math.e + math.e ** 3))


def test_logsumexp_sampled_constant_q_is_log_volume():
    # Q ≡ c over a box of volume 4 sampled uniformly: log ∫ exp(c) da = c + log 4
    q = torch.full((3, 10), 2.5)
    out = logsumexp_sampled(q, -math.log(4.0))
    assert torch.allclose(out, torch.full((3,), 2.5 + math.log(4.0)))


def test_regularizer_zero_when_single_action_equals_data():
    q_all = torch.tensor([[1.5], [-2.0]])
    lse = logsumexp_discrete(q_all)
    assert cql_regularizer(lse, q_all[:, 0]).item() == pytest.approx(0.0, abs=1e-7)


def test_regularizer_hand_case():
    q_all = torch.tensor([[0.0, math.log(3.0)]])  # lse = log(1 + 3) = log 4
    lse = logsumexp_discrete(q_all)
    assert cql_regularizer(lse, torch.tensor([0.0])).item() == pytest.approx(math.log(4.0))


def test_td_target_hand_case():
    r = torch.tensor([1.0, -1.0])
    done = torch.tensor([0.0, 1.0])
    qn = torch.tensor([[2.0, 4.0], [10.0, 10.0]])
    y = td_target(r, done, qn, 0.5)
    assert y.tolist() == pytest.approx([1.0 + 0.5 * 4.0, -1.0])


def _toy_fit(alpha: float, seed: int = 0) -> tuple[float, float]:
    """One state, actions in [-1, 1]; the data only has a ≈ 0 with reward 0. Return (Q(data), Q(ood))."""
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(1, 32), torch.nn.ReLU(), torch.nn.Linear(32, 1))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(seed)
    for _ in range(150):
        a = torch.randn(32, 1, generator=g) * 0.05
        q = net(a).squeeze(1)
        loss = ((q - 0.0) ** 2).mean()
        if alpha > 0:
            u = torch.rand(32, 8, 1, generator=g) * 2 - 1
            qs = net(u).squeeze(2)
            loss = loss + alpha * cql_regularizer(logsumexp_sampled(qs, -math.log(2.0)), q)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        q_data = net(torch.zeros(1, 1)).item()
        q_ood = net(torch.tensor([[-0.9], [0.9]])).mean().item()
    return q_data, q_ood


def test_regularizer_lowers_ood_q_vs_plain_td():
    _, ood_plain = _toy_fit(alpha=0.0)
    q_data, ood_cql = _toy_fit(alpha=1.0)
    assert ood_cql < ood_plain - 0.2
    assert ood_cql < q_data
