"""The disk cache of computed designs (quadsim.cache): the stored array is the computed one, bit for bit; a bad or
unwritable cache only means computing again; the observer's pole placement goes through it."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from quadsim.agents.pi_observer import default_poles, design_pi_observer
from quadsim.cache import cache_dir, cached_array
from quadsim.control.augmented import augment
from quadsim.physics.linear_model import linear_model


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADSIM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _counted(value: np.ndarray):
    calls = []

    def compute():
        calls.append(1)
        return value.copy()

    return compute, calls


def test_the_second_call_reads_the_first_ones_bits(cache) -> None:
    value = np.random.default_rng(0).normal(size=(4, 12)) * 1e-300  # subnormal-adjacent bits survive the file
    compute, calls = _counted(value)
    inputs = (np.eye(3), np.arange(4.0))
    first = cached_array("test-kind", inputs, compute, shape=(4, 12), versions=("lib 1",))
    second = cached_array("test-kind", inputs, compute, shape=(4, 12), versions=("lib 1",))
    assert len(calls) == 1 and np.array_equal(first, value) and np.array_equal(second, value)
    assert cache_dir() == cache and len(list((cache / "test-kind").glob("*.npy"))) == 1
    nudged = np.arange(4.0)
    nudged[3] += 1e-12
    cached_array("test-kind", (np.eye(3), nudged), compute, shape=(4, 12), versions=("lib 1",))
    cached_array("test-kind", inputs, compute, shape=(4, 12), versions=("lib 2",))
    assert len(calls) == 3  # other inputs, another library version: computed again


@pytest.mark.parametrize("bad", [b"not an npy file", b"", b'\x93NUMPY\x01\x00\x10\x00{"descr": <f8 }  \n'])
def test_a_corrupt_file_is_computed_again_and_replaced(cache, bad) -> None:
    value = np.ones((2, 3))
    compute, calls = _counted(value)
    cached_array("k", (np.zeros(2),), compute, shape=(2, 3))
    (path,) = (cache / "k").glob("*.npy")
    path.write_bytes(bad)
    assert np.array_equal(cached_array("k", (np.zeros(2),), compute, shape=(2, 3)), value) and len(calls) == 2
    assert np.array_equal(np.load(path), value)


def test_a_stored_array_of_another_shape_or_with_nan_is_not_used(cache) -> None:
    compute, calls = _counted(np.ones((2, 3)))
    cached_array("k", (np.zeros(2),), compute, shape=(2, 3))
    (path,) = (cache / "k").glob("*.npy")
    for wrong in (np.ones((3, 2)), np.full((2, 3), np.nan)):
        np.save(path, wrong)
        assert np.array_equal(cached_array("k", (np.zeros(2),), compute, shape=(2, 3)), np.ones((2, 3)))
    assert len(calls) == 3


def test_an_unwritable_cache_computes_every_time(tmp_path, monkeypatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("QUADSIM_CACHE_DIR", str(blocker / "cache"))  # below a file: no folder can be made there
    compute, calls = _counted(np.ones(3))
    for _ in range(2):
        assert np.array_equal(cached_array("k", (np.zeros(1),), compute, shape=(3,)), np.ones(3))
    assert len(calls) == 2


def test_the_observer_placement_is_python_controls_from_an_empty_and_from_a_filled_cache(cache) -> None:
    """The paper's four-channel design: L from an empty cache, from the stored file, and python-control's place
    on the same matrices, all the same bits."""
    system = augment(linear_model(), actuator_channels=["T", "tau_phi", "tau_theta", "tau_psi"])
    empty = design_pi_observer(system)
    assert list((cache / "observer-place").glob("*.npy"))
    filled = design_pi_observer(system)
    a_bar, c_bar = system.A_bar, system.C_bar
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # YT's "Convergence was not reached" on this decoupled system
        direct = np.asarray(control.place(a_bar.T, c_bar.T, default_poles(a_bar.shape[0]))).T
    assert np.array_equal(empty.L_bar, direct) and np.array_equal(filled.L_bar, direct)
