import itertools

import pytest
import torch

from lerobot_baat.tokenizer.fsq import FSQ


def test_labels_in_range_and_coords_match_labels():
    fsq = FSQ((8, 5, 5, 5))
    z = torch.randn(64, 16, 4) * 3
    z_q, labels = fsq(z)
    assert labels.dtype == torch.int64 and labels.shape == z.shape
    for m, k in enumerate(fsq.levels):
        assert labels[..., m].min() >= 0 and labels[..., m].max() < k
    assert torch.equal(fsq.labels_to_coords(labels), z_q)
    assert z_q.min() >= -1 and z_q.max() <= 1


def test_every_label_reachable_and_round_trip_exact():
    fsq = FSQ((8, 5, 5, 5))
    grid = torch.tensor(list(itertools.product(*[range(k) for k in fsq.levels])))  # (1000, 4)
    coords = fsq.labels_to_coords(grid)
    assert torch.equal(fsq.coords_to_labels(coords), grid)
    # Quantizing a coordinate's pre-image gives back the label: every code is reachable.
    pre = torch.atanh(((coords * fsq._half_width + fsq._offset) / fsq._half_l).clamp(-0.999999, 0.999999)) - fsq._shift
    _, labels = fsq(pre)
    assert torch.equal(labels, grid)


def test_r_increasing_and_zero_maps_to_zero():
    fsq = FSQ((8, 5, 5, 5))
    for m, k in enumerate(fsq.levels):
        lab = torch.zeros(k, 4, dtype=torch.long)
        lab[:, m] = torch.arange(k)
        r = fsq.labels_to_coords(lab)[:, m]
        assert torch.all(r[1:] > r[:-1])
    z_q, _ = fsq(torch.zeros(1, 4))
    assert torch.equal(z_q, torch.zeros(1, 4))
    # The even level count has an asymmetric grid: no +1 (pitfall from the notes).
    assert fsq.labels_to_coords(torch.tensor([[7, 4, 4, 4]]))[0, 0].item() == 0.75


def test_straight_through_gradient_and_low_precision():
    fsq = FSQ((8, 5, 5, 5))
    z = torch.zeros(3, 4, requires_grad=True)
    z_q, _ = fsq(z)
    z_q.sum().backward()
    assert torch.all(z.grad > 0.5)
    z_bf = (torch.randn(256, 4) * 4).bfloat16()
    _, labels = fsq(z_bf)
    assert labels.max(dim=0).values.lt(torch.tensor(fsq.levels)).all() and labels.min() >= 0


def test_bad_inputs():
    fsq = FSQ((8, 5, 5, 5))
    with pytest.raises(ValueError, match="last dim M=4"):
        fsq(torch.zeros(2, 3))
    with pytest.raises(ValueError, match=r"factor m=1: expected values in \[0, 5\)"):
        fsq.labels_to_coords(torch.tensor([[0, 5, 0, 0]]))
    with pytest.raises(ValueError, match="levels"):
        FSQ((8, 1))
