import pytest


@pytest.fixture(params=[False, True], ids=["growing", "exact"])
def exact(request):
    """Both table kinds: growing (no exact state protocol) and exact."""
    return request.param
