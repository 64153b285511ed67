import torch
from baat_testing import tiny_tokenizer_config

from lerobot_baat.tokenizer.alignment import alignment_loss, matching_sequences, select_alignment_pairs


def test_alignment_loss_value_on_hand_made_pair():
    z_q = torch.zeros(3, 2, 2)
    z_q[1] = torch.tensor([[0.5, -0.5], [1.0, 0.0]])
    z_q[2] = torch.tensor([[0.5, -0.5], [0.0, 0.0]])
    pairs = torch.tensor([[0, 1], [1, 2]])
    # pair (0,1): 0.25+0.25+1 = 1.5 ; pair (1,2): 1.0 ; mean over |P| L M = (1.5 + 1.0) / (2*2*2)
    assert torch.isclose(alignment_loss(z_q, pairs), torch.tensor(2.5 / 8))
    assert alignment_loss(z_q, torch.zeros(0, 2, dtype=torch.long)).item() == 0.0


def test_alignment_gradient_pulls_pair_together():
    z = torch.tensor([[[0.0]], [[1.0]]], requires_grad=True)
    alignment_loss(z, torch.tensor([[0, 1]])).backward()
    assert z.grad[0, 0, 0] < 0 < z.grad[1, 0, 0]


def test_matching_sequences_increments_and_floor():
    a = torch.zeros(2, 5, 3)
    a[0, :, 0] = torch.arange(5.0)
    tau = matching_sequences(a, dims=[0, 1], increments=True, normalization="chunk_rms", eps=0.05)
    assert tau.shape == (2, 4, 2)
    # constant increments of 1 in dim 0 -> rms sqrt(1/2) -> normalized sqrt(2)
    assert torch.allclose(tau[0, :, 0], torch.full((4,), 2 ** 0.5))
    assert torch.all(tau[1] == 0)  # a still chunk is not blown up


def test_select_pairs_skips_padded_chunks_and_same_episode():
    cfg = tiny_tokenizer_config(action_dim=2, num_pairs=10)
    a = torch.randn(6, 8, 2)
    a[1] = a[0] + 1e-3  # same episode as 0: would otherwise be the best pair
    a[3] = a[2] + 1e-3  # but chunk 3 is padded
    valid = torch.ones(6, 8, dtype=torch.bool)
    valid[3, -2:] = False
    groups = torch.tensor([0, 0, 1, 2, 3, 4])
    pairs = select_alignment_pairs(a, valid, groups, cfg)
    assert len(pairs) > 0
    assert not ((pairs == 3).any())
    assert all(groups[i] != groups[j] for i, j in pairs.tolist())
    assert torch.all(pairs[:, 0] < pairs[:, 1])
