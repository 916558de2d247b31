import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from slamedu.geometry import circular_mean, wrap_angle

angles = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(angles)
def test_wrap_scalar_in_half_open_interval(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)


@given(st.lists(angles, min_size=1, max_size=20))
def test_wrap_numpy_and_torch_agree(values):
    a = np.array(values)
    w_np = wrap_angle(a)
    w_t = wrap_angle(torch.tensor(a)).numpy()
    assert np.all((w_np >= -np.pi) & (w_np < np.pi))
    assert np.all((w_t >= -np.pi) & (w_t < np.pi))
    # Equal on the circle (they may differ by 2 pi only at the seam, which they both avoid).
    assert np.allclose(np.exp(1j * w_np), np.exp(1j * w_t), atol=1e-9)


@given(st.integers(min_value=-10**6, max_value=10**6), st.sampled_from([-1.0, 1.0]))
@settings(max_examples=200)
def test_wrap_at_odd_multiples_of_pi(k, sign):
    """+-pi and large odd multiples all land on -pi (the interval is half-open)."""
    a = (2 * k + 1) * math.pi * sign
    for w in (wrap_angle(a), float(wrap_angle(np.array([a]))[0]), float(wrap_angle(torch.tensor([a], dtype=torch.float64))[0])):
        assert -math.pi <= w < math.pi
        assert math.isclose(math.cos(w), -1.0, abs_tol=1e-6)


def test_wrap_exact_values():
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(np.nextafter(math.pi, 0)) < math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert np.all(wrap_angle(np.array([math.pi, -math.pi, 0.0])) == np.array([-math.pi, -math.pi, 0.0]))
    assert torch.equal(wrap_angle(torch.tensor([math.pi], dtype=torch.float64)), torch.tensor([-math.pi], dtype=torch.float64))


def test_wrap_float32_tensor_stays_in_float32_interval():
    w = wrap_angle(torch.tensor([math.pi, -math.pi, 1e5], dtype=torch.float32))
    pi32 = torch.tensor(math.pi, dtype=torch.float32)
    assert w.dtype == torch.float32
    assert torch.all((w >= -pi32) & (w < pi32))


def test_wrap_gradient_is_one():
    a = torch.tensor([0.3, 4.0, -7.0], requires_grad=True)
    wrap_angle(a).sum().backward()
    assert torch.allclose(a.grad, torch.ones(3))


def test_circular_mean_across_the_seam():
    assert abs(abs(circular_mean([3.1, -3.1])) - math.pi) < 1e-12
    assert circular_mean([0.1, 0.3], weights=[3, 1]) == pytest.approx(math.atan2(3 * math.sin(0.1) + math.sin(0.3),
                                                                                3 * math.cos(0.1) + math.cos(0.3)))
