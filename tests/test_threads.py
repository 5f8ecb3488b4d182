from fipwc_cli.threads import auto_threads, configure_threads
from fipwc_cli.validate import compose


def test_auto_threads_splits_cores_between_parallel_jobs():
    assert auto_threads(None, cores=8) == 8
    assert auto_threads({"n_jobs": 2}, cores=8) == 4
    assert auto_threads({"n_jobs": 16}, cores=8) == 1
    assert auto_threads({"n_jobs": -1}, cores=8) == 1
    assert auto_threads({"cpus_per_task": 3}, cores=64) == 3


def test_configure_threads_sets_torch_and_numba():
    import numba
    import torch

    before = torch.get_num_threads(), numba.get_num_threads()
    try:
        assert configure_threads(compose(["threads=1"])) == 1
        assert torch.get_num_threads() == 1 and numba.get_num_threads() == 1
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
